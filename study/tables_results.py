"""The results of the paper's tasks, from the committed runs: the verdict table, the table of every
configuration, the curiosity signal and the level-0 collapses, their figures, and the values the
results page's prose cites.

What is compared is declared once, in :data:`TASKS` and :data:`ROWS`: a row names a task, the folder
of ``study/experiments/`` whose ``<task>.toml`` plans its configuration (env, budget, normaliser,
inputs), the eta, and the paper's claim for it. Its runs are the committed runs under
``study/runs/<folder>/<task>/`` (and the task's other folders) whose config matches that file and
that reached the file's budget or stopped early (converged), cut at the budget. A configuration
whose runs have not been committed yet has no row in the verdict table; one with fewer runs than its
file plans says so ("2 of 5").
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chac.tools.results import (
    Arm,
    Run,
    VerdictRow,
    at_budget,
    difference_cell,
    find_runs,
    power_cell,
    signed,
    verdict_table,
)
from chac.tools.stats import (
    POWER_GRID,
    Interval,
    bootstrap_coverage,
    iqm,
    iqm_interval,
    seed_pair_range_coverage,
    verdict_words,
)
from chac.tools.sweep import load_sweep_file

STUDY = Path(__file__).resolve().parent
RUNS = STUDY / "runs"
EXPERIMENTS = STUDY / "experiments"


@dataclass(frozen=True)
class Within:
    """The paper's figure is a number or a range: reproduced where our interval overlaps it."""

    low: float
    high: float
    text: str


@dataclass(frozen=True)
class Above:
    """The paper's CHAC beats HAC: reproduced where the seeds decide the difference (on ``metric``:
    ``final`` or ``auc``, the mean over epochs, for a claim about speed) in its favour."""

    text: str
    metric: str = "final"


Claim = Within | Above


@dataclass(frozen=True)
class Task:
    stem: str
    """The file stem under study/experiments/<folder>/, and its runs' folder under study/runs/<folder>/."""
    name: str
    hac: Within | None
    """The paper's HAC figure (None: the paper gives none, "baseline")."""
    also: tuple[str, ...] = ()
    """Other folders under study/runs/ that hold runs of its reproduction's configurations."""


TASKS = [
    Task("ant_reacher", "Ant reacher", Within(0.9, 0.9, "~0.9")),
    Task("ant_four_rooms", "Ant four rooms", Within(0.4, 0.5, "0.4-0.5"), also=("curiosity/ant",)),
    Task("fetch_reacher", "Fetch reacher", Within(0.0, 0.12, "<= 0.12")),
    Task("ur5_reacher", "UR5 reacher", None),
    Task("causal_dependency", "Causal dependency", Within(0.0, 0.12, "<= 0.12")),
    Task("arm_reacher", "CoppeliaSim reacher (MuJoCo twin)", None),
]
TASK = {t.stem: t for t in TASKS}


@dataclass(frozen=True)
class Row:
    """One row of the verdict table: a configuration against its baseline (HAC, the reproduction's
    eta 1, unless it names another) on a task."""

    task: str
    folder: str
    """The folder of study/experiments/ (and of study/runs/) with its ``<task>.toml``."""
    eta: float
    paper: Claim | None
    """The paper's figure for this configuration (None: not the paper's)."""
    baseline: tuple[str, float] = ("reproduction", 1.0)
    """The (folder, eta) of the configuration it is set against."""


ROWS = [
    # The first row of a task is its headline (README): the paper's eta with the paper's normaliser.
    Row("ant_reacher", "reproduction", 0.5, Within(0.9, 0.9, "~0.9")),
    Row("ant_four_rooms", "reproduction", 0.5, Within(0.65, 0.8, "0.65-0.8")),
    Row("ant_four_rooms", "original_curiosity", 0.5, Within(0.65, 0.8, "0.65-0.8")),
    Row("fetch_reacher", "reproduction", 0.25, Above("~2x HAC")),
    Row("ur5_reacher", "reproduction", 0.5, Above("reaches HAC's success up to 1.67x sooner", metric="auc")),
    Row("causal_dependency", "reproduction", 0.75, Within(0.3, 0.4, "0.3-0.4")),
    Row("arm_reacher", "reproduction", 0.25, Above("~1.5x HAC")),
    Row("arm_reacher", "curiosity_control", 0.25, None),
]

CONTROL_ROWS = [
    # Curiosity or reward rescaling? CHAC at the paper's normaliser against the control that keeps
    # its reward rescaling without a curiosity signal (r_c = -1), at the same eta and seeds.
    Row("arm_reacher", "reproduction", 0.25, None, baseline=("curiosity_control", 0.25)),
]

FOLDERS = ("reproduction", "input_norm", "original_curiosity", "curiosity_control")
"""The folders of study/experiments/ whose files plan a configuration of the paper's tasks, in the
order of the table of every configuration."""


@functools.cache
def _runs_in(folders: tuple[Path, ...]) -> tuple[Run, ...]:
    present = [f for f in folders if f.is_dir()]
    return tuple(find_runs(present)) if present else ()


@functools.cache
def experiment(folder: str, stem: str) -> tuple[dict, dict]:
    """(options, grid) of study/experiments/<folder>/<stem>.toml."""
    return load_sweep_file(EXPERIMENTS / folder / f"{stem}.toml")


def has_experiment(folder: str, stem: str) -> bool:
    return (EXPERIMENTS / folder / f"{stem}.toml").is_file()


@dataclass
class Configuration:
    task: Task
    folder: str
    eta: float
    label: str
    done: list[Run]
    """Runs that reached the budget (or converged before it), cut at it, by seed."""
    short: list[Run]
    """Runs short of the budget (still running when committed)."""
    epochs: int
    planned: int

    def arm(self) -> Arm:
        arm = Arm.of(self.label, self.done, self.epochs)
        arm.planned = self.planned
        return arm


def label(options: dict, eta: float) -> str:
    """A configuration's name from its file's options: HAC or CHAC's eta, then what is not the paper's."""
    name = "HAC (eta 1)" if eta == 1.0 else f"CHAC eta {eta:g}"
    norm = options.get("curiosity_norm", "history")
    if eta != 1.0 and norm != "history":
        name += f", {norm}" + {"frozen": " (the original code's)", "constant": " (control: r_c = -1)"}.get(
            norm, ""
        )
    if options.get("input_norm", "none") != "none":
        name += ", inputs scaled (chac's, not the paper's)"
    return name


@functools.cache
def configuration(stem: str, folder: str, eta: float) -> Configuration:
    task = TASK[stem]
    options, grid = experiment(folder, stem)
    folders = [RUNS / folder / stem, *(RUNS / f for f in (task.also if folder == "reproduction" else ()))]
    matching = []
    for run in _runs_in(tuple(folders)):
        c = run.config
        same = c.get("env") == options["env"] and float(c.get("eta", 0.5)) == eta
        same = same and c.get("curiosity_norm", "history") == options.get("curiosity_norm", "history")
        same = same and int(c.get("train_episodes", 0)) == int(options["train_episodes"])
        same = same and c.get("input_norm", "none") == options.get("input_norm", "none")
        if same:
            matching.append(run)
    epochs = int(options["epochs"])
    done, short = at_budget(matching, epochs)
    return Configuration(task, folder, eta, label(options, eta), done, short, epochs, len(grid["seeds"]))


def hac(stem: str) -> Configuration:
    return configuration(stem, "reproduction", 1.0)


def all_configurations() -> list[Configuration]:
    """Every configuration that a file of :data:`FOLDERS` plans for a task, task by task."""
    out = []
    for task in TASKS:
        for folder in FOLDERS:
            if has_experiment(folder, task.stem):
                out += [
                    configuration(task.stem, folder, float(eta))
                    for eta in experiment(folder, task.stem)[1]["eta"]
                ]
    return out


# --- the verdict -----------------------------------------------------------------------------------


def _within(claim: Within, values: list[float]) -> str:
    i = iqm_interval(values)
    return "reproduced" if i.low <= claim.high and claim.low <= i.high else "not reproduced"


def _above(claim: Above, row: VerdictRow) -> str:
    sign = row.final.interval.sign if claim.metric == "final" else row.auc_interval.sign
    return {1: "reproduced", -1: "not reproduced", 0: "not shown"}[sign]


def paper_note(row: Row, verdict: VerdictRow) -> str:
    """Whether the paper's figures are reproduced: HAC's and this configuration's."""
    parts = []
    task = TASK[row.task]
    if task.hac is not None:
        parts.append(f"HAC {task.hac.text}: {_within(task.hac, verdict.baseline.finals)}")
    if isinstance(row.paper, Within):
        parts.append(f"CHAC {row.paper.text}: {_within(row.paper, verdict.treatment.finals)}")
    elif isinstance(row.paper, Above):
        parts.append(f"CHAC {row.paper.text}: {_above(row.paper, verdict)}")
    else:
        return "; ".join(["not a configuration of the paper's", *parts]).replace("HAC ", "paper's HAC ", 1)
    return "paper's " + "; ".join(parts)


def _compared(rows: list[Row]) -> tuple[tuple[Row, VerdictRow], ...]:
    """Each of ``rows`` whose runs (and its baseline's) have been committed."""
    out = []
    for row in rows:
        if not has_experiment(row.folder, row.task) or not has_experiment(row.baseline[0], row.task):
            continue
        base = configuration(row.task, row.baseline[0], row.baseline[1])
        other = configuration(row.task, row.folder, row.eta)
        if not base.done or not other.done:
            continue
        v = VerdictRow(TASK[row.task].name, base.arm(), other.arm())
        if row.baseline == ("reproduction", 1.0):
            v.note = paper_note(row, v)
        out.append((row, v))
    return tuple(out)


@functools.cache
def verdict_rows() -> tuple[tuple[Row, VerdictRow], ...]:
    """Each row of :data:`ROWS` whose runs (and HAC's) have been committed."""
    return _compared(ROWS)


def verdict() -> str:
    return verdict_table([v for _, v in verdict_rows()])


def control() -> str:
    """CHAC against its curiosity-free control (:data:`CONTROL_ROWS`)."""
    return verdict_table([v for _, v in _compared(CONTROL_ROWS)], baseline="control")


def headline() -> str:
    """One row per task (its first declared row): HAC, CHAC, their difference and the verdict."""
    lines = [
        "| task | HAC: final test success (IQM) | CHAC: final test success (IQM) | CHAC − HAC "
        "| seeds to decide (80% power) | verdict |",
        "|---|---|---|---|---|---|",
    ]
    seen = set()
    for row, v in verdict_rows():
        if row.task in seen:
            continue
        seen.add(row.task)
        b, t = v.baseline, v.treatment
        c = v.final
        lines.append(
            f"| {v.task} | {iqm(b.finals):.2f} ({b.seeds_cell()} seeds) "
            f"| {t.label}: {iqm(t.finals):.2f} ({t.seeds_cell()} seeds) "
            f"| {difference_cell(c.difference, c.interval)} | {power_cell(v)} | {c.verdict} |"
        )
    return "\n".join(lines)


# --- every configuration ---------------------------------------------------------------------------


def cores(run: Run) -> int:
    """The cores a run kept busy: its torch threads, or its levels updating side by side on
    ``update_threads`` threads (0, the timed choice, is counted as one thread per level: the
    most it can use)."""
    threads = int(run.config.get("threads", 1))
    levels = int(run.config.get("levels", 2))
    update_threads = int(run.config.get("update_threads", 1)) or levels
    return max(threads, min(update_threads, levels))


def core_hours(runs: list[Run]) -> float:
    return sum(r.rows[-1]["wall_time"] * cores(r) for r in runs) / 3600


def interval_cell(values: list[float]) -> str:
    """``0.35 (95% CI 0.08 to 0.64)``; under 5 seeds ``0.53 (range 0.00 to 0.92)``."""
    if len(values) == 1:
        return f"{values[0]:.2f} (one seed)"
    i: Interval = iqm_interval(values)
    kind = "95% CI" if i.kind == "ci" else "range"
    return f"{iqm(values):.2f} ({kind} {i.low:.2f} to {i.high:.2f})"


def configurations() -> str:
    lines = [
        "| task | configuration | seeds | training episodes per run (mean) | env steps per run (mean) "
        "| core-hours | final test success (IQM) | mean test success over epochs (IQM) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    short = []
    for c in all_configurations():
        if not c.done:
            lines.append(f"| {c.task.name} | {c.label} | none yet (of {c.planned}) | | | | | |")
        else:
            arm = c.arm()
            seeds = ", ".join(str(s) for s in arm.seeds)
            if len(c.done) < c.planned:
                seeds += f" ({len(c.done)} of {c.planned})"
            episodes = np.mean([r.rows[-1]["episodes"] for r in c.done])
            steps = np.mean([r.rows[-1]["env_steps"] for r in c.done])
            lines.append(
                f"| {c.task.name} | {c.label} | {seeds} | {episodes:,.0f} | {steps:,.0f} "
                f"| {core_hours(c.done):.1f} | {interval_cell(arm.finals)} | {interval_cell(arm.aucs)} |"
            )
        for r in c.short:
            last = r.rows[-1]
            short.append(
                f"{c.task.name}, {c.label}, seed {r.config.get('seed')}: {int(last['episodes']):,} episodes"
            )
    if short:
        lines += ["", "Runs short of the budget (not in the table): " + "; ".join(short) + "."]
    return "\n".join(lines)


# --- the curiosity signal and the level-0 collapses ------------------------------------------------


def _levels(run: Run) -> int:
    return int(run.config.get("levels", 2))


def _rc(runs: list[Run], level: int, column: str) -> list[float]:
    """A per-epoch r_c column of a level over the runs' epochs 2 on (epoch 1: before most updates)."""
    name = f"level{level}/curiosity_{column}"
    values = [row.get(name, math.nan) for r in runs for row in r.rows[1:]]
    return [v for v in values if math.isfinite(v)]


def curiosity() -> str:
    """Per CHAC configuration with runs: per level, the largest per-epoch 90th percentile of r_c
    (how close to -1 nine transitions in ten stay), its mean per-epoch spread, and the share of
    transitions with r_c > 0 (recorded by runs made since the column exists)."""
    lines = [
        "| task | configuration | runs | largest per-epoch p90 of r_c (from epoch 2) "
        "| mean per-epoch std of r_c | transitions with r_c > 0 |",
        "|---|---|---|---|---|---|",
    ]
    for c in all_configurations():
        if c.eta == 1.0 or not c.done:
            continue
        levels = _levels(c.done[0])
        p90, std, positive = [], [], []
        for i in range(levels):
            if values := _rc(c.done, i, "p90"):
                p90.append(f"L{i} {max(values):.3f}")
                std.append(f"L{i} {np.mean(_rc(c.done, i, 'std')):.4f}")
            if share := _rc(c.done, i, "positive"):
                positive.append(f"L{i} {100 * np.mean(share):.3f}%")
        lines.append(
            f"| {c.task.name} | {c.label} | {len(c.done)} | {', '.join(p90) or 'not recorded'} "
            f"| {', '.join(std) or 'not recorded'} | {', '.join(positive) or 'not recorded'} |"
        )
    return "\n".join(lines)


def _epoch_mean(rows: list[dict], level: int, column: str) -> float:
    values = [row.get(f"level{level}/curiosity_{column}", math.nan) for row in rows]
    values = [v for v in values if math.isfinite(v)]
    return float(np.mean(values)) if values else math.nan


def frozen_over_training() -> str:
    """The original code's normaliser over training, per epoch and level, as the mean over the
    committed `frozen` runs: the share of sampled transitions with r_c > 0 (errors beyond the frozen
    range), the 90th percentile and the largest r_c."""
    runs = [r for c in all_configurations() if c.eta != 1.0 and "frozen" in c.label for r in c.done]
    header = "| epoch | runs | transitions with r_c > 0 | p90 of r_c | largest r_c |\n|---|---|---|---|---|"
    if not runs:
        return header + "\n| no run committed yet | | | | |"
    levels = range(_levels(runs[0]))

    def cells(rows: list[dict], column: str, fmt: str, scale: float = 1.0, unit: str = "") -> str:
        out = []
        for i in levels:
            m = _epoch_mean(rows, i, column) * scale
            out.append(f"L{i} -" if math.isnan(m) else f"L{i} {m:{fmt}}{unit}")
        return ", ".join(out)

    lines = [header]
    for epoch in range(1, max(len(r.rows) for r in runs) + 1):
        rows = [r.rows[epoch - 1] for r in runs if len(r.rows) >= epoch]
        lines.append(
            f"| {epoch} | {len(rows)} | {cells(rows, 'positive', '.3f', 100, '%')} "
            f"| {cells(rows, 'p90', '.3f')} | {cells(rows, 'max', '.2f')} |"
        )
    return "\n".join(lines)


LEARNED, LOST = 0.5, 0.05
"""Level 0 collapsed in a run when, after an epoch in which it reached at least LEARNED of its test
subgoals, an epoch came in which it reached at most LOST of them."""


def collapsed(run: Run) -> tuple[bool, bool]:
    """(level 0 collapsed at some epoch, and was still collapsed in the last epoch)."""
    values = [v for v in run.column("level0/subgoal_success") if math.isfinite(v)]
    learned = False
    ever = False
    for v in values:
        learned = learned or v >= LEARNED
        ever = ever or (learned and v <= LOST)
    return ever, bool(values) and ever and values[-1] <= LOST


def collapse() -> str:
    """Per task with runs of both inputs: how many runs' level 0 collapsed, raw inputs against scaled."""
    lines = [
        "| task | inputs | runs | level 0 collapsed at some epoch | still collapsed at the end |",
        "|---|---|---|---|---|",
    ]
    for task in TASKS:
        if not has_experiment("input_norm", task.stem):
            continue
        for folder, inputs in (("reproduction", "raw (the paper's)"), ("input_norm", "scaled")):
            runs = [
                r
                for eta in experiment(folder, task.stem)[1]["eta"]
                for r in configuration(task.stem, folder, float(eta)).done
            ]
            if not runs:
                continue
            marks = [collapsed(r) for r in runs]
            lines.append(
                f"| {task.name} | {inputs} | {len(runs)} | {sum(m[0] for m in marks)} "
                f"| {sum(m[1] for m in marks)} |"
            )
    return "\n".join(lines)


# --- values for the prose --------------------------------------------------------------------------


def _tasks_with(verdict_word: str) -> str:
    names = [
        v.task
        for row, v in verdict_rows()
        if v.final.verdict == verdict_word and row.folder == "reproduction"
    ]
    return ", ".join(names) if names else "none"


def _undecided() -> str:
    """How many tasks' first reproduction row (the headline's) is not decided, of how many."""
    first = {}
    for row, v in verdict_rows():
        if row.folder == "reproduction":
            first.setdefault(row.task, v.final.verdict)
    return f"{sum(v.startswith('not decided') for v in first.values())} of the {len(first)}"


def _control_verdicts() -> dict[str, str]:
    """The arm twin's control against HAC and CHAC against the control, as the tables decide them."""
    against_hac = [v.final.verdict for row, v in verdict_rows() if row.folder == "curiosity_control"]
    against_control = [v.final.verdict for _, v in _compared(CONTROL_ROWS)]
    return {
        "control_vs_hac": ", ".join(against_hac) or "not run",
        "chac_vs_control": ", ".join(against_control) or "not run",
        **_control_lead(),
    }


def _control_task_rows() -> tuple[VerdictRow, VerdictRow] | None:
    """CHAC against HAC and the control against HAC on the one task that has a control."""
    rows = verdict_rows()
    pairs = [
        (chac, control)
        for control_row, control in rows
        if control_row.folder == "curiosity_control"
        for row, chac in rows
        if row.folder == "reproduction" and row.task == control_row.task
    ]
    return pairs[0] if len(pairs) == 1 else None


def _control_lead() -> dict[str, str]:
    """How the control's lead over HAC compares with CHAC's, point estimates (equal when they differ
    by less than half the last digit shown), and both over the whole run (the AUC)."""
    pair = _control_task_rows()
    if pair is None:
        return {
            "control_lead": "not run",
            "control_matches": "not compared with",
            "control_vs_hac_auc": "not run",
            "chac_vs_hac_auc": "not run",
        }
    chac, control = pair
    auc = {
        "control_vs_hac_auc": verdict_words(control.auc_interval, control.final.fewest_seeds),
        "chac_vs_hac_auc": verdict_words(chac.auc_interval, chac.final.fewest_seeds),
    }
    chac_lead, control_lead = chac.final.difference, control.final.difference
    if abs(control_lead - chac_lead) < 0.005:
        return {
            "control_lead": f"as large ({signed(chac_lead)} each)",
            "control_matches": "matched by",
            **auc,
        }
    larger = control_lead > chac_lead
    both = f"({signed(control_lead)} against {signed(chac_lead)})"
    return {
        "control_lead": f"{'larger' if larger else 'smaller'} {both}",
        "control_matches": "exceeded by" if larger else "larger than that of",
        **auc,
    }


def values() -> dict[str, str]:
    rows = verdict_rows()
    hac_claims = [
        (TASK[row.task], v)
        for row, v in rows
        if row.folder == "reproduction" and TASK[row.task].hac is not None
    ]
    hac_claims = list({t.stem: (t, v) for t, v in hac_claims}.values())
    hac_ok = sum(_within(t.hac, v.baseline.finals) == "reproduced" for t, v in hac_claims)
    needed = [v.final.seeds_needed for row, v in rows if row.folder == "reproduction"]
    finite = [n for n in needed if n is not None]
    power = f"{min(finite)}" if finite else ""
    power += f" to over {POWER_GRID[-1]}" if None in needed else f" to {max(finite)}"
    history = [c for c in all_configurations() if c.folder == "reproduction" and c.eta != 1.0]
    p90 = [v for c in history if c.done for i in range(_levels(c.done[0])) for v in _rc(c.done, i, "p90")]
    seeds = [len(c.done) for c in all_configurations() if c.folder == "reproduction" and c.done]
    hours = sum(core_hours(c.done) for c in all_configurations() if c.done)
    options, _ = experiment("reproduction", "ant_four_rooms")
    return {
        "hac_reproduced": f"{hac_ok} of {len(hac_claims)}",
        "chac_better": _tasks_with("better"),
        "chac_worse": _tasks_with("worse"),
        "chac_undecided": _undecided(),
        "power_range": power,
        "power_cap": str(POWER_GRID[-1]),
        "rc_p90_history": f"{max(p90):.2f}",
        "seeds_range": f"{min(seeds)} to {max(seeds)}" if min(seeds) != max(seeds) else str(min(seeds)),
        "core_hours": f"{hours:.0f}",
        "budget": f"{int(options['epochs'])} epochs of {int(options['train_episodes'])} training episodes "
        f"({int(options['epochs']) * int(options['train_episodes']):,}) and {int(options['test_episodes'])} "
        "test episodes per epoch",
        "coverage_3": f"{100 * bootstrap_coverage(3):.0f}%",
        "coverage_5": f"{100 * bootstrap_coverage(5):.0f}%",
        "pair_coverage_3": f"{100 * seed_pair_range_coverage(3, 3):.0f}%",
        **_control_verdicts(),
        **_original_curiosity(),
    }


def _original_curiosity() -> dict[str, str]:
    """The verdict of the original code's normaliser on Ant four rooms and the seeds it would need."""
    found = [v for row, v in verdict_rows() if row.folder == "original_curiosity"]
    if len(found) != 1:
        return {"frozen_verdict": "not run", "frozen_power": "not run"}
    (v,) = found
    needed = v.final.seeds_needed
    return {
        "frozen_verdict": v.final.verdict,
        "frozen_power": f"about {needed}" if needed is not None else f"over {POWER_GRID[-1]}",
    }


# --- figures ---------------------------------------------------------------------------------------


def figures(out_dir: Path) -> list[Path]:
    """One learning-curve figure per task with runs (``chac plot``'s), and a summary figure of the
    final test success of every configuration with its interval."""
    import matplotlib.pyplot as plt

    from chac.tools.plotting import plot_curves, save

    written, summary = [], []
    for task in TASKS:
        groups = {c.label: c.done for c in all_configurations() if c.task is task and c.done}
        if not groups:
            (out_dir / f"results_{task.stem}.png").unlink(missing_ok=True)  # a stale figure of no runs
            continue
        fig = plot_curves(groups, title=f"{task.name}: test success over seeds")
        written.append(save(fig, out_dir / f"results_{task.stem}.png"))
        for name, runs in groups.items():
            finals = [r.rows[-1]["test/success"] for r in runs]
            summary.append(
                (f"{task.name}\n{name}", iqm(finals), iqm_interval(finals), len(runs), name.startswith("HAC"))
            )
    if summary:
        fig, ax = plt.subplots(figsize=(6.4, 0.45 * len(summary) + 1.2), dpi=120)
        ys = list(range(len(summary)))[::-1]
        for y, (_, centre, i, n, is_hac) in zip(ys, summary, strict=True):
            ax.errorbar(
                centre,
                y,
                xerr=[[centre - i.low], [i.high - centre]],
                fmt="o" if i.kind == "ci" else "s",
                capsize=3,
                color="tab:blue" if is_hac else "tab:orange",
            )
            ax.text(1.03, y, f"{n} seed{'s' if n > 1 else ''}", va="center", fontsize="x-small")
        ax.set_yticks(ys, [name for name, *_ in summary], fontsize="x-small")
        ax.set_xlim(-0.02, 1.02)
        ax.set_xlabel(
            "final test success, IQM over seeds; bars: 95% CI from 5 seeds (circles),\n"
            "the seeds' range below (squares)",
            fontsize="small",
        )
        ax.grid(alpha=0.3, axis="x")
        fig.tight_layout()
        written.append(save(fig, out_dir / "results_summary.png"))
    return written


def clear_caches() -> None:
    """Forget what was read (for tests that point :data:`RUNS` elsewhere)."""
    for cached in (_runs_in, experiment, configuration, verdict_rows):
        cached.cache_clear()


TABLES = {
    "verdict": verdict,
    "control": control,
    "headline": headline,
    "configurations": configurations,
    "curiosity": curiosity,
    "collapse": collapse,
    "frozen_over_training": frozen_over_training,
}

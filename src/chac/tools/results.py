"""Finding finished or running runs on disk and grouping them by configuration (for plot/report)."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import math
import os
import stat
import sys
import tomllib
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from chac.config import TrainConfig, coerce
from chac.errors import ConfigError
from chac.tools.stats import POWER_GRID, Comparison, Interval, compare, difference_interval, iqm
from chac.training.run_dir import read_finished
from chac.userfiles import read_text

IGNORED_KEYS = {
    "seed",
    "run_dir",
    "runs_dir",
    "quiet",
    "verbose",
    "device",
    "threads",
    "update_threads",
    "exp_name",
    "epochs",
}
"""Config keys that do not make a configuration different (seeds are averaged over)."""


HAC_LABEL = "HAC (eta 1)"
"""The label of HAC's runs (eta 1) where eta tells the configurations apart."""


@dataclass
class Run:
    path: Path
    config: dict[str, Any]
    rows: list[dict[str, float]]
    unfinished: str | None = None
    """Why the run is unfinished (``3 of 20 epochs``), where :func:`find_runs` was asked to keep and
    mark such runs; None otherwise."""

    def column(self, name: str) -> list[float]:
        return [row.get(name, math.nan) for row in self.rows]

    @property
    def stopped_early(self) -> bool:
        """Whether the run ended by the early stop (as its finished.json records).

        Its policy had converged, so a curve over epochs may carry its last value on; a run that is
        merely shorter (still running, or stopped) has no value past its last epoch.
        """
        finished = read_finished(self.path)
        return bool(finished and finished.get("early_stop"))


def unfinished_reason(run: Run) -> str | None:
    """Why ``run`` is not finished, or None: it has no valid finished.json (still running, killed,
    stopped), or fewer epochs than its config.toml's ``epochs`` without having stopped early."""
    finished = read_finished(run.path)
    epochs = run.config.get("epochs")
    planned = epochs if isinstance(epochs, int) and not isinstance(epochs, bool) else None
    done = len(run.rows)
    of = f"{done} of {planned} epochs" if planned is not None else f"{done} epochs"
    if finished is None:  # its epochs may all be there: killed before finished.json, or it was edited
        complete = planned is not None and done >= planned
        return f"{of}, no valid finished.json, unfinished" if complete else f"{of}, unfinished"
    if planned is not None and done < planned and not finished.get("early_stop"):
        return f"{of}, unfinished"
    return None


def read_progress(path: Path) -> list[dict[str, float]]:
    text = read_text(path, "progress file")  # a regular file of sane size, or one line
    try:
        with io.StringIO(text, newline="") as f:
            rows = []
            reader = csv.DictReader(f)
            for row in reader:
                if None in row:  # csv's key for the values beyond the header's columns
                    raise ValueError(f"line {reader.line_num} has more values than the header has columns")
                rows.append({k: (float(v) if v not in ("", None) else math.nan) for k, v in row.items()})
            return rows
    except (OSError, ValueError, csv.Error) as e:
        raise ConfigError(f"cannot read {path}: {e}") from None


def is_run_dir(path: Path) -> bool:
    """A chac run directory holds both its config.toml and its progress.csv."""
    return (path / "progress.csv").is_file() and (path / "config.toml").is_file()


SYSTEM_DIRS = ("/proc", "/sys", "/dev")
"""Never walked into (``chac report /``): their entries come and go, and none holds a run."""


def run_dirs_below(root: Path) -> list[Path]:
    """Every run directory at or below ``root``, sorted. The walk skips :data:`SYSTEM_DIRS` (and any
    file system of theirs mounted elsewhere), enters each directory once however many links lead
    to it (a symlink loop ends there), and passes over entries that vanish or cannot be read."""
    system = set()
    for name in SYSTEM_DIRS:
        with contextlib.suppress(OSError):
            system.add(os.stat(name).st_dev)
    found, seen, stack = [], set(), [str(root)]
    while stack:
        top = stack.pop()
        try:
            info = os.stat(top)  # through a link: a linked directory is walked, once
            if not stat.S_ISDIR(info.st_mode):
                continue
            key = (info.st_dev, info.st_ino)
            if key in seen or info.st_dev in system or os.path.realpath(top) in SYSTEM_DIRS:
                continue
            seen.add(key)
            with os.scandir(top) as entries:
                names = [e.name for e in entries]
        except (OSError, ValueError):  # vanished, unreadable, a name the OS refuses
            continue
        if "progress.csv" in names and is_run_dir(Path(top)):
            found.append(Path(top))
        stack += [os.path.join(top, name) for name in sorted(names, reverse=True)]
    return sorted(found)


def load_run(run_dir: Path) -> Run:
    try:
        config = tomllib.loads(read_text(run_dir / "config.toml", "run config")).get("train", {})
    except (ConfigError, ValueError, RecursionError):  # unreadable, not a regular file, not TOML
        config = {}
    if not isinstance(config, dict):  # e.g. `train = 5`: not a run's config
        config = {}
    if config:
        # An option added after the run was made (input_norm, say) takes its default, which is what
        # chac did before the option existed: otherwise older runs would form a group of their own.
        config = {**TrainConfig().to_dict(), **config}
    return Run(run_dir, config, read_progress(run_dir / "progress.csv"))


RATE_COLUMNS = ("train/success", "test/success")
"""Columns that are fractions: a value outside [0, 1] (or inf) is no run's."""


def problem(run: Run) -> str | None:
    """Why ``run`` cannot be a chac run's record (None: it can): a config.toml that is not a run's,
    a success rate outside [0, 1], inf, or epochs that are not whole numbers rising row by row."""
    if not run.config:
        return "its config.toml is not a chac run's (unreadable, not TOML, or no [train] table)"
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    try:
        values = {k: coerce(k, v, "config.toml") for k, v in run.config.items() if k in known}
        dataclasses.replace(TrainConfig(), **values).validate()
    except (ConfigError, TypeError, ValueError) as e:
        return f"its config.toml holds no valid configuration ({str(e).splitlines()[0][:120]})"
    previous = 0.0
    for row in run.rows:
        epoch = row.get("epoch", math.nan)
        if not math.isfinite(epoch):
            return f"an epoch number of its progress.csv is {epoch}"
        # chac writes epochs 1, 2, ... once each (a resume rewrites the file from its checkpoint):
        # a repeated or backward epoch is a file someone joined or edited, whose "final" is a guess.
        if epoch != int(epoch) or epoch <= previous:
            return f"its progress.csv has epoch {epoch:g} after epoch {previous:g} (epochs must rise)"
        previous = epoch
        for name in RATE_COLUMNS + tuple(k for k in row if k.endswith("/subgoal_success")):
            value = row.get(name, math.nan)
            if math.isinf(value) or not (math.isnan(value) or 0.0 <= value <= 1.0):
                return f"{name} of epoch {epoch:g} is {value:g}, not a fraction in [0, 1]"
    return None


Unfinished = Literal["keep", "mark", "leave out"]


def find_runs(paths: list[str | Path], unfinished: Unfinished = "keep") -> list[Run]:
    """Every run directory (one holding progress.csv) given or found below the given paths.

    A directory that cannot be a run's record (:func:`problem`) is skipped with one line on stderr
    naming it and why; none left is an error. An unfinished run (:func:`unfinished_reason`) is, by
    ``unfinished``: kept without a word ("keep": the caller judges runs by a budget of its own, as
    the study does), kept and marked with one line each ("mark"), or left out with one line each
    ("leave out": what ``chac report`` and ``chac plot`` do unless given --include-unfinished)."""
    runs: list[Run] = []
    seen: set[str] = set()
    for p in map(Path, paths):
        if not p.exists():
            raise ConfigError(f"no such run or sweep directory: {p}")
        found = [p] if is_run_dir(p) else run_dirs_below(p)
        if not found:
            raise ConfigError(f"no runs (progress.csv) in {p}")
        # A directory named twice (``report X X``, a sweep and one of its runs) is one run, no warning.
        fresh = [d for d in found if os.path.realpath(d) not in seen]
        seen.update(os.path.realpath(d) for d in fresh)
        for d in fresh:
            try:
                runs.append(load_run(d))
            except ConfigError:
                if (d / "progress.csv").exists():
                    raise
                print(f"chac: skipping {d}: its progress.csv was removed while it was read", file=sys.stderr)
    runs = [r for r in runs if r.rows]
    kept = []
    for run in runs:
        why = problem(run)
        if why is None:
            kept.append(run)
        else:
            print(f"chac: skipping {run.path}: {why}", file=sys.stderr)
    if runs and not kept:
        raise ConfigError("no run left to show: every run directory given was skipped (see above)")
    runs = kept
    if not runs:
        raise ConfigError("the runs have no finished epoch yet")
    if unfinished != "keep":
        runs = _judge_unfinished(runs, unfinished == "mark")
    return _once_each(runs)


def _judge_unfinished(runs: list[Run], keep: bool) -> list[Run]:
    """The runs with their unfinished ones marked (``keep``) or left out, one line on stderr each."""
    out = []
    for run in runs:
        why = unfinished_reason(run)
        if why is None:
            out.append(run)
        elif keep:
            run.unfinished = why
            out.append(run)
            print(f"chac: counting {run.path} at its last epoch: {why}", file=sys.stderr)
        else:
            print(f"chac: leaving out {run.path}: {why} (--include-unfinished counts it)", file=sys.stderr)
    if not out:
        raise ConfigError(
            f"no finished run to show: the {len(runs)} run(s) found are unfinished (see above); "
            "--include-unfinished counts them at their last epoch"
        )
    return out


def _identity(run: Run) -> str:
    """What makes two run directories the same run: the env, the configuration and the seed."""
    keep = {k: v for k, v in run.config.items() if k in ("seed", "epochs") or k not in IGNORED_KEYS}
    keep.pop("epochs", None)
    return repr(sorted(keep.items()))


def _once_each(runs: list[Run]) -> list[Run]:
    """Runs found twice (e.g. a local and a Ray sweep of the same grid) counted once, with a warning;
    the copy with the most epochs is kept."""
    chosen: dict[str, Run] = {}
    for run in runs:
        key = _identity(run)
        other = chosen.get(key)
        if other is None:
            chosen[key] = run
            continue
        keep, drop = (run, other) if len(run.rows) > len(other.rows) else (other, run)
        chosen[key] = keep
        print(
            f"chac: warning: {drop.path} is the same run as {keep.path} (env, config and seed); counted once",
            file=sys.stderr,
        )
    return [r for r in runs if chosen[_identity(r)] is r]


def group_runs(runs: list[Run], by: str | None = None) -> dict[str, list[Run]]:
    """Runs grouped by configuration, with a label that names what differs: eta as ``HAC (eta 1)``
    or ``CHAC (eta 0.5)``, first, any other key as ``key=value`` (``CHAC (eta 0.5),
    curiosity_norm=window``). HAC comes first, then CHAC by falling eta, then the other keys' values.

    ``by`` names one config key to group on; by default every key that differs between runs
    (seeds and bookkeeping keys aside) is part of the label.
    """
    if by is not None:
        keys = [by]
        if any(by not in r.config for r in runs):
            raise ConfigError(f"--group-by {by!r}: not a setting of every run")
    else:
        all_keys = sorted({k for r in runs for k in r.config} - IGNORED_KEYS)
        keys = [k for k in all_keys if len({repr(r.config.get(k)) for r in runs}) > 1]
    keys.sort(key=lambda k: k != "eta")  # eta first: the paper's question
    groups: dict[str, list[Run]] = defaultdict(list)
    places: dict[str, tuple] = {}
    for r in runs:
        if keys:
            label = ", ".join(_label_part(k, r.config.get(k)) for k in keys)
            places[label] = tuple(_value_key(k, r.config.get(k)) for k in keys)
        else:
            label = str(r.config.get("env", r.path.name))
            places[label] = ()
        groups[label].append(r)
    # Runs by seed: a bootstrap interval over them is then the same whatever order the paths came in.
    order = lambda r: (_seed_key(r.config.get("seed")), str(r.path))  # noqa: E731
    labels = sorted(groups, key=lambda label: (places[label], label))
    return {label: sorted(groups[label], key=order) for label in labels}


def _label_part(key: str, value: Any) -> str:
    if key == "eta" and _is_number(value):
        return HAC_LABEL if float(value) == 1.0 else f"CHAC (eta {float(value):g})"
    return f"{key}={_fmt(value)}"


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _value_key(key: str, value: Any) -> tuple:
    """Where a value sorts: numbers by size (eta falling, so HAC first), then anything else by text."""
    if _is_number(value):
        return (0, -float(value) if key == "eta" else float(value), "")
    return (1, 0.0, _fmt(value))


def _seed_key(seed: Any) -> tuple[int, str]:
    return (0, f"{seed:020d}") if isinstance(seed, int) and seed >= 0 else (1, repr(seed))


def _fmt(value: Any) -> str:
    if isinstance(value, list):
        return ",".join(map(str, value))
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def curve(run: Run, epochs: int, metric: str = "test/success") -> list[float]:
    """``metric`` per epoch up to ``epochs``: a run that ended by the early stop had converged, so
    its last value is carried over the rest; a run that is merely shorter gives what it has."""
    values = [row.get(metric, math.nan) for row in run.rows[:epochs]]
    if values and len(values) < epochs and run.stopped_early:
        values += [values[-1]] * (epochs - len(values))
    return values


def at_budget(runs: list[Run], epochs: int) -> tuple[list[Run], list[Run]]:
    """The runs that reached ``epochs`` epochs or stopped early (converged), each cut at ``epochs``,
    and those that did not (still running, or stopped short), by seed."""
    done, short = [], []
    for run in runs:
        if len(run.rows) >= epochs or run.stopped_early:
            done.append(dataclasses.replace(run, rows=run.rows[:epochs]))
        else:
            short.append(run)
    order = lambda r: (_seed_key(r.config.get("seed")), str(r.path))  # noqa: E731
    return sorted(done, key=order), sorted(short, key=order)


@dataclass
class Arm:
    """One configuration's runs in a comparison: each run's final value and its mean over the epochs
    (the area under its curve), by seed."""

    label: str
    seeds: list[Any]
    finals: list[float]
    aucs: list[float]
    planned: int | None = None
    """Seeds the configuration's experiment file plans, where fewer have finished."""

    @classmethod
    def of(cls, label: str, runs: list[Run], epochs: int, metric: str = "test/success") -> Arm:
        finals = [r.rows[-1].get(metric, math.nan) for r in runs]
        aucs = [float(sum(c) / len(c)) for c in (curve(r, epochs, metric) for r in runs)]
        return cls(label, [r.config.get("seed") for r in runs], finals, aucs)

    def seeds_cell(self) -> str:
        n = len(self.finals)
        return f"{n} of {self.planned}" if self.planned is not None and n < self.planned else str(n)


@dataclass
class VerdictRow:
    """A treatment configuration against its baseline (CHAC's against HAC's) on one task."""

    task: str
    baseline: Arm
    treatment: Arm
    note: str = ""
    """Said after the verdict (the study adds whether the paper's numbers are reproduced)."""
    final: Comparison = field(init=False)
    """The final values compared (the verdict's)."""
    auc_difference: float = field(init=False)
    auc_interval: Interval = field(init=False)

    def __post_init__(self) -> None:
        self.final = compare(self.treatment.finals, self.baseline.finals)
        self.auc_difference = iqm(self.treatment.aucs) - iqm(self.baseline.aucs)
        self.auc_interval = difference_interval(self.treatment.aucs, self.baseline.aucs)


def signed(value: float) -> str:
    """``+0.30``, ``-0.05``, and ``0.00`` for a difference that rounds to zero."""
    return f"{value:+.2f}".replace("+0.00", "0.00").replace("-0.00", "0.00")


def _bound(value: float) -> str:
    """An interval's bound: two decimals, or three where two would print a nonzero bound as 0.00,
    so that an interval that excludes 0 (a decided verdict) never reads as one that touches it."""
    if value != 0 and round(value, 2) == 0:
        return f"{value:+.3f}"
    return signed(value)


def difference_cell(difference: float, interval: Interval) -> str:
    """``+0.27, 95% CI -0.23 to +0.57``, or the range over pairs of seeds under 5 seeds."""
    kind = "95% CI" if interval.kind == "ci" else "seed pairs"
    return f"{signed(difference)}, {kind} {_bound(interval.low)} to {_bound(interval.high)}"


def power_cell(row: VerdictRow) -> str:
    """The seeds per configuration that would decide the sign of the row's final difference with
    80% power: a number, ``>200`` past the grid, ``-`` where a side has one run."""
    if min(len(row.baseline.finals), len(row.treatment.finals)) < 2:
        return "-"  # one run resamples to itself: nothing to simulate from
    seeds = row.final.seeds_needed
    return str(seeds) if seeds is not None else f">{POWER_GRID[-1]}"


def verdict_table(rows: list[VerdictRow], baseline: str = "HAC", treatment: str = "CHAC") -> str:
    """The one-glance comparison as a Markdown table, one row per treatment configuration."""
    b, t = baseline, treatment
    lines = [
        f"| task | configuration | seeds ({b}, {t}) | {b} final: mean, IQM | {b} AUC | {t} final: mean, IQM "
        f"| {t} AUC | {t} − {b}, final (IQM) | {t} − {b}, AUC (IQM) | P({t} run > {b} run) "
        "| seeds for 80% power | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        arms = []
        for arm in (row.baseline, row.treatment):
            finals = f"{sum(arm.finals) / len(arm.finals):.2f}, {iqm(arm.finals):.2f}"
            arms.append((finals, f"{iqm(arm.aucs):.2f}"))
        c = row.final
        power = power_cell(row)
        verdict = c.verdict + (f"; {row.note}" if row.note else "")
        lines.append(
            f"| {row.task} | {row.treatment.label} "
            f"| {row.baseline.seeds_cell()}, {row.treatment.seeds_cell()} "
            f"| {arms[0][0]} | {arms[0][1]} | {arms[1][0]} | {arms[1][1]} "
            f"| {difference_cell(c.difference, c.interval)} "
            f"| {difference_cell(row.auc_difference, row.auc_interval)} "
            f"| {c.p_improvement:.2f} | {power} | {verdict} |"
        )
    return "\n".join(lines)

"""The ``chac`` command line: train, eval, plot, report and sweep.

``chac train``'s options are generated from the fields of :class:`chac.config.TrainConfig` (their
docstrings are the help texts). Every mistake of the user's gets one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import errno
import math
import os
import re
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any, NoReturn

from chac.config import FIELD_TYPES, ConfigError, Floats, TrainConfig, coerce, field_docs, load_config_file
from chac.errors import EnvFault, NonFiniteError, RunFault, SweepInterrupted, TrainingInterrupted
from chac.training.checkpoint import CheckpointError
from chac.training.devices import available_cores
from chac.training.stop_signals import dump_stacks_on_sigusr1, outlive_the_terminal, stop_signals_interrupt

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line on stderr and exits with status 2.

    Options are never abbreviated (``allow_abbrev=False``): a mistyped option is an error with a
    "did you mean", not silently another option (``--time 5`` for ``--time-scales``), and a script's
    abbreviation cannot change meaning when an option is added."""

    subcommands: dict[str, _Parser]
    """The top parser's: each command's parser (it names the options a mistyped one may mean)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        choice = re.search(r"invalid choice: '(.*?)' \(choose from (.*)\)$", message)
        if choice:  # chac trian, --checkpoint bset
            close = difflib.get_close_matches(choice.group(1), re.findall(r"'(.*?)'", choice.group(2)), n=1)
            if close:
                given = choice.group(1)
                message = f"{message[: choice.start()]}invalid choice: {given!r} (did you mean {close[0]!r}?)"
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def unrecognized(self, extras: list[str]) -> NoReturn:
        """One line for the arguments nothing took, each mistyped option with the closest of this
        parser's (``--etta 0.5``: ``--etta (did you mean --eta?)``; its value is the option's)."""
        known = [o for action in self._actions for o in action.option_strings if o.startswith("--")]
        options = [e for e in extras if e.startswith("-") and e != "-" and not _is_number(e)]
        named = []
        for option in options or extras:
            given = option.split("=", 1)[0]
            close = difflib.get_close_matches(given, known, n=1) if given.startswith("-") else []
            named.append(f"{given} (did you mean {close[0]}?)" if close else given)
        self.error(f"unrecognized arguments: {', '.join(named) if options else ' '.join(named)}")


def _is_number(text: str) -> bool:
    """Whether an argument is a number (``-0.5``, the value of a mistyped option), not an option."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def _format_default(value: Any) -> str:
    if isinstance(value, tuple):
        value = ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value)
    if value == "":
        return "(empty)"
    return str(value)


def add_train_options(
    parser: argparse.ArgumentParser, skip: tuple[str, ...] = (), env: str = TrainConfig.env
) -> None:
    """One --option per TrainConfig field (values are parsed and checked later, by coerce); the
    defaults shown are those ``env`` runs with: its preset's where it has one."""
    from chac.envs.presets import preset_for

    preset = preset_for(env)
    parser.add_argument(
        "--config",
        metavar="FILE",
        default=argparse.SUPPRESS,
        help="TOML file whose keys are these options' names (e.g. eta = 0.5, time_scales = [10, 10])",
    )
    docs = field_docs()
    defaults = TrainConfig()
    for f in fields(TrainConfig):
        if f.name in skip:
            continue
        flag = "--" + f.name.replace("_", "-")
        doc = docs.get(f.name, "")
        if f.name == "curiosity_norm":
            from chac.algorithm.curiosity import NORMALISERS

            doc += ": " + "; ".join(f"{n} ({c.description})" for n, c in NORMALISERS.items())
        if FIELD_TYPES[f.name] is bool:
            parser.add_argument(
                flag, dest=f.name, action="store_const", const=True, default=argparse.SUPPRESS, help=doc
            )
        else:
            kind = FIELD_TYPES[f.name]
            metavar = {tuple: "N,N,...", Floats: "X,X,..."}.get(kind, f.name.upper())
            default = _format_default(preset.get(f.name, getattr(defaults, f.name)))
            if f.name in preset and preset[f.name] != getattr(defaults, f.name):
                default += f", {env}'s preset"
            parser.add_argument(
                flag,
                dest=f.name,
                metavar=metavar,
                default=argparse.SUPPRESS,
                help=f"{doc} [default: {default}]",
            )


UNFINISHED_HELP = (
    "count unfinished runs (no finished.json, or fewer epochs than planned without an early stop) "
    "at their last epoch, marked [default: leave them out, one line each]"
)


def build_parser(env: str = TrainConfig.env) -> argparse.ArgumentParser:
    """The ``chac`` parser; ``env``: the env whose preset ``train --help`` and ``sweep --help``
    show as the defaults."""
    parser = _Parser(
        prog="chac",
        description="Curious Hierarchical Actor-Critic (CHAC) and HAC for goal-conditioned RL.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    train = sub.add_parser(
        "train",
        help="train a hierarchy on an environment",
        description=(
            "Train CHAC (or HAC with --eta 1). Values come from, later winning: chac's defaults (the "
            "paper's settings), the environment's preset, --config, these options. The defaults "
            f"shown are those {env} runs with (chac train --env ID --help: ID's)."
        ),
    )
    train.add_argument(
        "--resume",
        metavar="RUN_DIR",
        default=argparse.SUPPRESS,
        help="continue the run in RUN_DIR from its latest checkpoint (only --epochs, "
        "--quiet and --verbose may be given with it)",
    )
    train.add_argument(
        "--show-config",
        action="store_true",
        default=argparse.SUPPRESS,
        help="print the configuration these options resolve to (defaults, preset, file, command "
        "line, each value with where it came from) and exit without training",
    )
    add_train_options(train, env=env)

    ev = sub.add_parser(
        "eval",
        help="evaluate a saved policy greedily",
        description="Greedy evaluation of a run's best or latest policy.",
    )
    ev.add_argument("run_dir", metavar="RUN_DIR")
    ev.add_argument(
        "--episodes", type=int, default=None, help="episodes to run [default: the run's test episodes]"
    )
    ev.add_argument(
        "--checkpoint", default="best", choices=["best", "latest"], help="which policy [default: best]"
    )
    ev.add_argument(
        "--seed",
        type=int,
        default=None,
        help="seed of the evaluation episodes [default: the run's seed, which replays "
        "the episodes that epoch was tested on]",
    )
    ev.add_argument(
        "--video",
        metavar="OUT",
        default=None,
        help="record the episodes to OUT (.mp4 or .gif) with goal and subgoal markers",
    )
    ev.add_argument("--device", default="cpu", help="torch device [default: cpu]")
    ev.add_argument(
        "--fps",
        type=int,
        default=25,
        help="frames per second of the video, 1 to 240 (a GIF: to 50) [default: 25]",
    )

    plot = sub.add_parser(
        "plot",
        help="plot success curves over seeds",
        description="Learning curves: mean +- std over seeds, one per configuration.",
    )
    plot.add_argument("paths", nargs="+", metavar="RUN_DIR_OR_SWEEP")
    plot.add_argument("--out", required=True, help="output image (.png, .pdf, .svg)")
    plot.add_argument(
        "--x",
        choices=["epochs", "steps"],
        default="epochs",
        help="x axis: epochs or env steps [default: epochs]",
    )
    plot.add_argument(
        "--metric", default="test/success", help="a progress.csv column [default: test/success]"
    )
    plot.add_argument(
        "--group-by", default=None, help="config key to group runs by [default: every key that differs]"
    )
    plot.add_argument("--title", default=None, help="figure title")
    plot.add_argument("--include-unfinished", action="store_true", help=UNFINISHED_HELP)

    report = sub.add_parser(
        "report",
        help="table of final success per configuration",
        description="Final test success per configuration: mean, sample std, "
        "interquartile mean and its 95% bootstrap interval.",
    )
    report.add_argument("paths", nargs="+", metavar="RUN_DIR_OR_SWEEP")
    report.add_argument("--metric", default="test/success", help="a progress.csv column")
    report.add_argument("--group-by", default=None, help="config key to group runs by")
    report.add_argument("--include-unfinished", action="store_true", help=UNFINISHED_HELP)
    report.add_argument(
        "--baseline",
        default=None,
        metavar="CONFIGURATION",
        help="compare every other configuration with this one (a label of the table): the difference "
        "of the IQMs and its 95%% bootstrap interval [default: HAC (eta 1), where the runs hold it]",
    )
    report.add_argument(
        "--verdict",
        action="store_true",
        help="print instead the one-glance table (Markdown) of every configuration against the baseline: "
        "mean and IQM of the final value, the mean over epochs (AUC), the IQM difference with its "
        "interval (the 95%% percentile bootstrap from 5 seeds each, the range over pairs of seeds below), "
        "P(run beats a baseline run), the seeds an 80%% chance to decide the sign would need, the verdict",
    )

    sweep = sub.add_parser(
        "sweep",
        help="run a grid of eta x seeds",
        description=(
            "Run every (eta, seed) of the grid, one training per core (or on Ray). "
            "Running it again skips finished runs and resumes interrupted ones."
        ),
    )
    sweep.add_argument(
        "--eta", default=None, help="eta values [default: the config file's [sweep] eta, or 1,0.75,0.5,0.25]"
    )
    sweep.add_argument(
        "--seeds",
        default=None,
        help="seeds, e.g. 0-6 or 0,3,5 [default: the config file's [sweep] seeds, or 0-6]",
    )
    sweep.add_argument(
        "--sweep-dir",
        default=None,
        help="where the runs go [default: the config file's [sweep] sweep_dir, or sweeps/{env}__{time}]",
    )
    sweep.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="local: processes on this machine; ray: Ray Tune [default: local]",
    )
    sweep.add_argument(
        "--workers",
        type=int,
        default=available_cores(),
        help="runs at a time (local), CPUs for local Ray [default: the cores this process may use]",
    )
    sweep.add_argument(
        "--ray-address", default=None, help="address of a running Ray cluster [default: start Ray locally]"
    )
    sweep.add_argument(
        "--quiet",
        action="store_true",
        help="print no line when a run starts or finishes an epoch (each run's train.log has them all)",
    )
    per_run = ("eta", "seed", "run_dir", "runs_dir", "quiet", "threads", "update_threads")
    add_train_options(sweep, skip=per_run, env=env)
    parser.subcommands = sub.choices
    return parser


def _help_env(argv: Sequence[str]) -> str:
    """The env of ``chac train|sweep --env ID --help``, whose preset the help shows (checked: an
    unknown id is one line), else the default env."""
    args = list(argv)
    command = next((a for a in args if not a.startswith("-")), None)
    rest = args[args.index(command) + 1 :] if command else []
    if command not in ("train", "sweep") or not {"-h", "--help"} & set(rest):
        return TrainConfig.env
    env = TrainConfig.env
    for i, arg in enumerate(rest):
        if arg == "--env" and i + 1 < len(rest):
            env = rest[i + 1]
        elif arg.startswith("--env="):
            env = arg.removeprefix("--env=")
    if env != TrainConfig.env:
        from chac.envs import UnknownEnvError, check_env_id

        try:
            check_env_id(env)
        except UnknownEnvError as e:
            _Parser(prog=f"chac {command}").error(f"--env: {e}")
    return env


def _train_values(given: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    file_values = load_config_file(given["config"]) if "config" in given else {}
    cli_values = {n: coerce(n, v, "command line") for n, v in given.items() if n in FIELD_TYPES}
    return file_values, cli_values


def _train(args: argparse.Namespace) -> int:
    from chac.config import resolve
    from chac.training.trainer import Trainer

    given = vars(args)
    if "resume" in given:
        extra = sorted(n for n in given if n in FIELD_TYPES and n not in ("epochs", "quiet", "verbose"))
        extra += [n for n in ("config", "show_config") if n in given]  # the run's config.toml shows it
        if extra:
            names = ", ".join("--" + n.replace("_", "-") for n in extra)
            raise ConfigError(f"--resume continues a run with its own config; drop {names}")
        epochs = coerce("epochs", given["epochs"], "command line") if "epochs" in given else None
        trainer = Trainer.resume(given["resume"], epochs=epochs)
        if "quiet" in given:
            trainer.config.quiet = True
        if "verbose" in given:
            trainer.config.verbose = True
        if trainer.restarted:
            print(
                f"chac train: {given['resume']} has no checkpoint (stopped before its first one): "
                "starting it again from scratch with its config.toml",
                flush=True,
            )
        else:
            print(
                f"chac train: resuming {trainer.run_dir} after epoch {trainer.epoch} "
                f"(of {trainer.config.epochs})",
                flush=True,
            )
    else:
        file_values, cli_values = _train_values(given)
        config, origin = resolve(file_values, cli_values)
        if "show_config" in given:
            for name in config.to_dict():
                print(f"{name} = {_format_default(getattr(config, name))}  # {origin[name]}")
            return 0
        trainer = Trainer(config)
        config = trainer.config
        preset = [f"{n}={_format_default(getattr(config, n))}" for n, o in origin.items() if o == "preset"]
        print(
            f"chac train: env {config.env}, eta {config.eta:g}, {config.levels} levels, "
            f"time scales {_format_default(config.time_scales)}, seed {config.seed}, "
            f"device {trainer.device}",
            flush=True,
        )
        if preset:
            print(f"preset of {config.env}: {', '.join(preset)}", flush=True)
    history = trainer.train()
    print(f"run directory: {trainer.run_dir}", flush=True)
    if history:
        last = history[-1]
        print(
            f"done: {int(last['epoch'])} epochs, {int(last['episodes'])} episodes, "
            f"final test success {last['test/success']:.2f}",
            flush=True,
        )
    if trainer.stop_requested:
        # The handler said it would stop with a checkpoint; say why it did not need to.
        print("chac train: finished before the stop: it came during the final epoch's tests", file=sys.stderr)
    return 0


def _eval(args: argparse.Namespace) -> int:
    from chac.tools.evaluate import evaluate

    result = evaluate(
        args.run_dir,
        which=args.checkpoint,
        episodes=args.episodes,
        seed=args.seed,
        video=args.video,
        device=args.device,
        fps=args.fps,
    )
    print(
        f"{args.checkpoint} policy (epoch {result.epoch}): success rate {result.success_rate:.3f} "
        f"over {result.episodes} episodes (recorded in training: {result.recorded_test_success:.3f})"
    )
    if result.video:
        print(f"video: {result.video}")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from chac.tools import plotting
    from chac.tools.results import find_runs, group_runs

    groups = group_runs(find_runs(args.paths, _unfinished(args)), args.group_by)
    if any(args.metric not in r.rows[0] for rs in groups.values() for r in rs):
        raise ConfigError(f"--metric {args.metric!r} is not a column of every run's progress.csv")
    out = Path(args.out)
    if out.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise ConfigError(f"--out must end in .png, .pdf or .svg, got {out.name}")
    try:
        path = plotting.save(plotting.plot_curves(groups, args.metric, args.x, args.title), out)
    except OSError as e:
        raise ConfigError(f"cannot write {out}: {e.strerror or e}") from None
    except ValueError as e:  # matplotlib's mathtext: a title, label or metric such as '$\frac$'
        if "$" not in f"{args.title or ''}{''.join(groups)}{args.metric}":
            raise
        lines = [line.strip() for line in str(e).splitlines() if line.strip()]
        reason = lines[-1] if lines else type(e).__name__
        raise ConfigError(
            f"cannot draw {out}: a '$...$' in --title, a label or --metric is not valid mathtext "
            f"({reason[:160]}); "
            "write a literal $ as \\$"
        ) from None
    print(f"{path}: {len(groups)} configuration(s), {sum(len(g) for g in groups.values())} run(s)")
    return 0


def _or_dash(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:.3f}"


def _report(args: argparse.Namespace) -> int:
    from chac.tools.results import find_runs, group_runs
    from chac.tools.stats import summarise

    groups = group_runs(find_runs(args.paths, _unfinished(args)), args.group_by)
    if any(args.metric not in r.rows[0] for rs in groups.values() for r in rs):
        raise ConfigError(f"--metric {args.metric!r} is not a column of every run's progress.csv")
    for run in (r for rs in groups.values() for r in rs):
        if math.isnan(run.rows[-1].get(args.metric, math.nan)):  # a row cut short or edited by hand
            raise ConfigError(
                f"{run.path / 'progress.csv'}: its last row has no {args.metric} value "
                "(the field is empty, or the row is cut short)"
            )
    if args.verdict:
        print(_verdict(groups, args.metric, args.baseline))
        return 0
    width = max(len("configuration"), *(len(k) for k in groups))
    # std: the sample std (n - 1 in the denominator), blank for a single run.
    print(f"{'configuration':<{width}}  runs  mean   std(s) IQM    95% CI (IQM)")
    for label, runs in groups.items():
        finals = [r.rows[-1].get(args.metric, float("nan")) for r in runs]
        s = summarise(finals)
        few = " *" if s.n < 5 else ""
        marked = sum(r.unfinished is not None for r in runs)  # --include-unfinished
        late = f" ({marked} unfinished, at their last epoch)" if marked else ""
        print(
            f"{label:<{width}}  {s.n:4d}  {s.mean:.3f}  {_or_dash(s.std):5s}  {s.iqm:.3f}  "
            f"[{s.ci_low:.3f}, {s.ci_high:.3f}]{few}{late}"
        )
    if any(len(runs) < 5 for runs in groups.values()):
        print("* fewer than 5 runs: a bootstrap CI from so few is unreliable")
    _print_differences(groups, args.metric, args.baseline)
    return 0


def _unfinished(args: argparse.Namespace) -> Any:
    """How report and plot treat unfinished runs: left out, or with --include-unfinished marked."""
    return "mark" if args.include_unfinished else "leave out"


def _baseline_label(groups: dict[str, list[Any]], baseline: str | None, any_hac: bool = False) -> str | None:
    """The configuration the others are compared with: ``--baseline``, else HAC (eta 1) where the
    runs hold it (with ``any_hac``, also the one configuration whose runs are all eta 1 where the
    label names other keys too, such as ``HAC (eta 1), curiosity_norm=history``)."""
    from chac.tools.results import HAC_LABEL

    if baseline is None:
        if HAC_LABEL in groups:
            return HAC_LABEL
        hac = [k for k, runs in groups.items() if all(float(r.config.get("eta", 0.5)) == 1.0 for r in runs)]
        return hac[0] if any_hac and len(hac) == 1 else None
    if baseline not in groups:
        labels = ", ".join(groups)
        raise ConfigError(f"--baseline {baseline!r} is not a configuration of the table ({labels})")
    return baseline


def _verdict(groups: dict[str, list[Any]], metric: str, baseline: str | None) -> str:
    from chac.tools.results import Arm, VerdictRow, verdict_table

    label = _baseline_label(groups, baseline, any_hac=True)
    if label is None:
        raise ConfigError(
            "--verdict needs a baseline: the runs hold no HAC (eta 1); name one with --baseline"
        )
    if len(groups) < 2:
        raise ConfigError(f"--verdict needs a configuration besides the baseline {label!r}")
    # The common budget: the most epochs any run has (an early-stopped run's last value carried on).
    epochs = max(len(r.rows) for runs in groups.values() for r in runs)
    base = Arm.of(label, groups[label], epochs, metric)
    envs = {str(r.config.get("env", "")) for runs in groups.values() for r in runs}
    rows = []
    for other, runs in groups.items():
        if other == label:
            continue
        task = ", ".join(sorted({str(r.config.get("env", "")) for r in runs}))
        rows.append(VerdictRow(task, base, Arm.of(other, runs, epochs, metric)))
    hac = all(float(r.config.get("eta", 0.5)) == 1.0 for r in groups[label])
    names = ("HAC", "CHAC") if hac else ("baseline", "other")
    table = verdict_table(rows, *names)
    where = f" on {envs.pop()}" if len(envs) == 1 else ""
    return f"{metric}{where}: each configuration against {label}, {epochs} epochs\n\n{table}"


def _print_differences(groups: dict[str, list[Any]], metric: str, baseline: str | None) -> None:
    """Each configuration's IQM minus the baseline's, with the bootstrap interval of that difference
    (each configuration's runs resampled on their own): whether the seeds decide its sign."""
    from chac.tools.stats import difference_ci, iqm

    baseline = _baseline_label(groups, baseline)
    if baseline is None:
        return
    others = [label for label in groups if label != baseline]
    if not others:
        return
    finals = {label: [r.rows[-1][metric] for r in runs] for label, runs in groups.items()}
    width = max(len("configuration"), *(len(k) for k in others))
    note = "an interval holding 0 leaves the sign open"
    print(f"\nIQM difference from {baseline} and its 95% bootstrap CI ({note})")
    for label in others:
        diff = iqm(finals[label]) - iqm(finals[baseline])
        low, high = difference_ci(finals[label], finals[baseline])
        verdict = "higher" if low > 0 else "lower" if high < 0 else "undecided"
        print(f"{label:<{width}}  {diff:+.3f}  [{low:+.3f}, {high:+.3f}]  {verdict}")


def _sweep(args: argparse.Namespace) -> int:
    import time

    from chac.tools import sweep

    own = ("eta", "seeds", "sweep_dir", "backend", "workers", "ray_address", "quiet", "command")
    given = {k: v for k, v in vars(args).items() if k not in own}
    # The grid: the command line, else the config file's [sweep] table, else the paper's.
    file_values, grid = sweep.load_sweep_file(given.pop("config")) if "config" in given else ({}, {})
    cli_values = _train_values(given)[1]
    etas = sweep.parse_etas(args.eta) if args.eta is not None else grid.get("eta")
    seeds = sweep.parse_seeds(args.seeds) if args.seeds is not None else grid.get("seeds")
    etas = etas or sweep.parse_etas(sweep.DEFAULT_ETAS)
    seeds = seeds or sweep.parse_seeds(sweep.DEFAULT_SEEDS)
    if args.workers <= 0:
        raise ConfigError(f"--workers must be positive, got {args.workers}")
    env = cli_values.get("env") or file_values.get("env") or TrainConfig.env
    stamped = f"sweeps/{env.replace('/', '-')}__{time.strftime('%Y%m%d-%H%M%S')}"
    sweep_dir = Path(args.sweep_dir or grid.get("sweep_dir") or stamped)
    sweep.check_sweep_dir(sweep_dir)
    configs = sweep.plan(sweep_dir, etas, seeds, file_values, cli_values)
    sweep.check_unchanged(configs)  # before any work: a changed option would extend runs silently
    sweep.check_restartable(configs)  # a run without latest.pt but with finished epochs is not wiped
    sweep.check_sizes(configs)  # a run the machine cannot hold: refused here, as train does
    sweep.check_backend(args.backend, args.ray_address)  # before the sweep directory exists
    made = not sweep_dir.exists()
    try:
        sweep_dir.mkdir(parents=True, exist_ok=True)
        # A probe of its own: two sweeps started at once in one folder must not unlink each other's.
        # It writes a page and syncs it, so that a full disk is found here, before any run's
        # directory and train.log exist, and not as a failed run.
        fd, probe = tempfile.mkstemp(dir=sweep_dir, prefix=".chac-write-test-")
        try:
            os.write(fd, bytes(4096))
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)  # also when the write failed: a full disk keeps no probe
    except OSError as e:
        if made:
            with contextlib.suppress(OSError):
                sweep_dir.rmdir()
        if e.errno in (errno.ENOSPC, errno.EDQUOT):
            raise RunFault(f"cannot write in --sweep-dir {sweep_dir}: {e.strerror}") from None
        raise ConfigError(f"cannot use --sweep-dir {sweep_dir}: {e.strerror or e}") from None
    states = [sweep.status(c) for c in configs]
    print(
        f"chac sweep: {len(configs)} runs in {sweep_dir} ({states.count('finished')} finished, "
        f"{states.count('interrupted')} to resume), backend {args.backend}",
        flush=True,
    )
    todo = [c for c, s in zip(configs, states, strict=True) if s != "finished"]
    for c, s in zip(configs, states, strict=True):
        if s == "finished":
            print(f" skipped  {Path(c.run_dir).name}  ({sweep.finished_note(c)})", flush=True)
    if todo and args.backend == "ray":
        sweep.run_ray(todo, args.workers, args.ray_address, quiet=args.quiet)
    elif todo:
        sweep.run_local(todo, args.workers, quiet=args.quiet)
    print(
        f"sweep directory: {sweep_dir} (chac plot {sweep_dir} --out curves.png; chac report {sweep_dir})",
        flush=True,
    )
    return 0


COMMANDS = {"train": _train, "eval": _eval, "plot": _plot, "report": _report, "sweep": _sweep}


def main(argv: Sequence[str] | None = None) -> int:
    dump_stacks_on_sigusr1()  # kill -USR1: where is it stuck? (stacks to stderr; it goes on)
    # A closed terminal stops a run like SIGTERM does (SIGHUP); no print to it may end the run first.
    # Outside training (starting, resuming, after the last epoch) SIGTERM and SIGHUP interrupt
    # the command as Ctrl-C does: one line, exit 130.
    try:
        with outlive_the_terminal(), stop_signals_interrupt():
            return _run_command(argv)
    except KeyboardInterrupt:  # between the first line and the command's own handling
        print("chac: interrupted", file=sys.stderr)
        return 130


def _run_command(argv: Sequence[str] | None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_help_env(argv))
    args, extras = parser.parse_known_args(argv)
    if extras:
        parser.subcommands[args.command].unrecognized(extras)
    try:
        return COMMANDS[args.command](args)
    except (ConfigError, CheckpointError) as e:
        print(f"chac {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except TrainingInterrupted as e:
        print(
            f"chac {args.command}: interrupted: {e} in {e.run_dir}; continue with: "
            f"chac train --resume {e.run_dir}",
            file=sys.stderr,
        )
        return 130
    except SweepInterrupted as e:
        print(
            f"chac sweep: interrupted: {e}; continue with the same command (sweep directory {e.sweep_dir})",
            file=sys.stderr,
        )
        return 130
    except RunFault as e:
        print(f"chac {args.command}: error: {e}", file=sys.stderr)
        return 1
    except (NonFiniteError, EnvFault) as e:
        if args.command == "train":
            print(
                f"chac {args.command}: error: training stopped: {e}; the last good checkpoint is kept",
                file=sys.stderr,
            )
        else:  # eval of a foreign env that breaks the API: no training to stop, nothing written
            print(f"chac {args.command}: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"chac {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `chac train --show-config | head`: the reader has gone
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    from chac_launcher import _ignore_stop_signals

    code = main()
    _ignore_stop_signals()  # the command has ended: a signal in the shutdown changes nothing
    sys.exit(code)

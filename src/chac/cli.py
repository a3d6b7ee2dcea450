"""The ``chac`` command line: ``chac train`` and its options, one per field of TrainConfig."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import fields
from typing import Any, NoReturn

from chac.config import FIELD_TYPES, ConfigError, TrainConfig, coerce, field_docs, load_config_file

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line on stderr and exits with status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _format_default(value: Any) -> str:
    if isinstance(value, tuple):
        return ",".join(map(str, value))
    if value == "":
        return "(empty)"
    return str(value)


def build_parser() -> argparse.ArgumentParser:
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
            "Train CHAC (or HAC with --eta 1). Values come from the defaults (the paper's "
            "settings), then the environment's preset, then --config, then these options."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    train.add_argument(
        "--config",
        metavar="FILE",
        default=argparse.SUPPRESS,
        help="TOML file whose keys are these options' names (e.g. eta = 0.5, time_scales = [10, 10])",
    )
    docs = field_docs()
    defaults = TrainConfig()
    for f in fields(TrainConfig):
        flag = "--" + f.name.replace("_", "-")
        default = getattr(defaults, f.name)
        help_text = f"{docs.get(f.name, '')} [default: {_format_default(default)}]"
        if FIELD_TYPES[f.name] is bool:
            train.add_argument(
                flag,
                dest=f.name,
                action="store_const",
                const=True,
                default=argparse.SUPPRESS,
                help=docs.get(f.name, ""),
            )
        else:
            metavar = "N,N,..." if FIELD_TYPES[f.name] is tuple else f.name.upper()
            train.add_argument(flag, dest=f.name, metavar=metavar, default=argparse.SUPPRESS, help=help_text)
    # The defaults are shown in the help strings themselves (they are SUPPRESSed in argparse).
    train.formatter_class = argparse.HelpFormatter
    return parser


def _train(args: argparse.Namespace) -> int:
    from chac.config import resolve
    from chac.trainer import Trainer

    given = vars(args)
    file_values = load_config_file(given["config"]) if "config" in given else {}
    cli_values = {
        name: coerce(name, value, "command line") for name, value in given.items() if name in FIELD_TYPES
    }
    config, origin = resolve(file_values, cli_values)
    trainer = Trainer(config, origin)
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
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "train":
            return _train(args)
    except ConfigError as e:
        print(f"chac {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"chac {args.command}: interrupted", file=sys.stderr)
        return 130
    parser.error(f"unknown command {args.command!r}")


if __name__ == "__main__":
    sys.exit(main())

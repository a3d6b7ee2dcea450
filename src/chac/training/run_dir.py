"""A run directory and its files: its name, config.toml, the checks before a run starts or resumes in it,
and finished.json.

RUN_DIR/config.toml holds the effective configuration (with the chac version and git commit it
ran from); progress.csv the metrics rows (:mod:`chac.training.metrics`); checkpoints/ the
checkpoints (:mod:`chac.training.checkpoint`); .lock the lock of the process training in it
(:mod:`chac.training.run_lock`); finished.json, once training completed, how it ended.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import subprocess
import sys
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import tomli_w

from chac._version import __version__
from chac.config import TrainConfig, differences, load_config_file
from chac.errors import ConfigError, NonFiniteError, RunFault
from chac.training import checkpoint
from chac.training.run_lock import RunLock
from chac.userfiles import read_text


def run_name(config: TrainConfig, now: float | None = None) -> str:
    """{env}__{exp}__{seed}__{time}, with the env id's '/' made file-name safe."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    return f"{config.env.replace('/', '-')}__{config.experiment()}__{config.seed}__{stamp}"


def git_commit() -> str:
    """The commit of the chac source tree this runs from, or 'unknown' (an installed wheel)."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        )
        dirty = subprocess.run(
            ["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if out.returncode != 0:
        return "unknown"
    return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


def write_run_config(run_dir: Path, config: TrainConfig) -> None:
    """config.toml: the effective configuration, written atomically (temporary file, rename).
    A resumed run given more or fewer epochs rewrites it, so that it says the epochs it is meant to reach."""
    saved = {"chac_version": __version__, "git_commit": git_commit(), "train": config.to_dict()}
    write_text_atomic(run_dir / "config.toml", tomli_w.dumps(saved))


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` beside ``path``, then rename: ``path`` holds the old or the new text, and a
    failed write (a full disk, say) leaves no temporary file behind."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as e:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise RunFault(f"cannot write {path}: {e.strerror or e}") from None


def load_run_config(run_dir: str | Path) -> TrainConfig:
    """The config a run directory was started with (its config.toml)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"no run directory {run_dir}")
    values = load_config_file(run_dir / "config.toml")
    if "env" not in values:  # chac writes every option; empty or cut short, it is no run's config
        raise ConfigError(
            f"{run_dir / 'config.toml'} is not a chac run's config (it names no env): "
            "it is empty, cut short or hand-written"
        )
    config = dataclasses.replace(TrainConfig(), **values)
    config.validate()
    return config


def has_checkpoint(run_dir: str | Path) -> bool:
    """Whether the run directory holds a latest checkpoint to continue from."""
    return (checkpoint.checkpoint_dir(run_dir) / checkpoint.LATEST).is_file()


def has_rows(progress: Path) -> bool:
    """Whether a progress.csv holds any epoch row (beyond its header). One that is not text
    counts as holding rows: what cannot be read must not be overwritten."""
    if not progress.exists():
        return False
    try:
        text = read_text(progress, "progress file")
    except ConfigError:
        return True  # not a regular text file of sane size: what cannot be read is kept
    return sum(1 for line in text.splitlines() if line.strip()) > 1


def holds_finished_epochs(run_dir: str | Path) -> bool:
    """Whether a run directory holds something of a run that finished an epoch: progress rows or
    latest.pt (either alone is enough, e.g. after latest.pt was deleted to save disk). best.pt
    alone is not: it is written first, so a kill before latest.pt of epoch 1 leaves only it, and
    that run starts again (its best.pt written anew)."""
    ckpt = checkpoint.checkpoint_dir(run_dir)
    return (ckpt / checkpoint.LATEST).is_file() or has_rows(Path(run_dir) / "progress.csv")


FINISHED = "finished.json"
"""Written into the run directory by the trainer when training completed (see :func:`read_finished`)."""
RUN_FILES = ("config.toml", "progress.csv", FINISHED, "train.log", "checkpoints", ".lock")
"""What a run directory may hold besides TensorBoard's event files and chac's hidden temporaries."""


def foreign_entries(path: Path) -> list[str]:
    """The entries of an existing directory that no chac run writes (a sweep's runs, a user's files)."""
    try:
        names = sorted(os.listdir(path))
    except OSError:
        return []  # not a directory (yet): mkdir says what is wrong with it
    return [
        n
        for n in names
        if n not in RUN_FILES
        and not n.startswith("events.out.tfevents.")
        and not n.endswith(".tmp")
        and not (n.startswith(".") and ".tmp" in n)
    ]


def make_run_dir(config: TrainConfig) -> Path:
    """The run directory of a new run (``run_dir``, or a fresh name under ``runs_dir``), created.

    An existing directory must be empty or a chac run's: nothing is written into one that holds
    anything else (a sweep directory, ``/``, a user's folder)."""
    path = Path(config.run_dir) if config.run_dir else Path(config.runs_dir) / run_name(config)
    foreign = foreign_entries(path)
    if foreign:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise ConfigError(
            f"run directory {path} is neither empty nor a chac run (it holds {shown}); "
            "give --run-dir a new or empty directory"
        )
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"cannot write run directory {path}: {e.strerror or e}") from None
    return path


def _is_run_config(path: Path) -> bool:
    """Whether a config.toml is one chac wrote for a run (its options under [train], beside the
    chac version), not the user's own file in a folder given as --run-dir."""
    try:
        raw = tomllib.loads(read_text(path, "run config"))
    except (ConfigError, tomllib.TOMLDecodeError, RecursionError):
        return False
    return isinstance(raw.get("train"), dict) and "chac_version" in raw


def claim_run_dir(path: Path, config: TrainConfig, lock: RunLock, restarted: bool) -> None:
    """Start a new run in ``path``, whose ``lock`` the caller holds: refused (and the lock released)
    where the directory already holds a run, then config.toml is written.

    ``restarted``: ``--resume`` found the run stopped before its first checkpoint and said so.
    """
    try:
        if holds_finished_epochs(path):
            lock.release()
            what = "progress.csv" if has_rows(path / "progress.csv") else "checkpoints"
            raise ConfigError(
                f"run directory {path} already holds a run ({what}); continue it with --resume {path}"
            )
        if (path / "config.toml").exists() and not _is_run_config(path / "config.toml"):
            lock.release()
            raise ConfigError(
                f"run directory {path} holds a config.toml that is not a chac run's; chac would "
                "overwrite it with the run's own: choose another --run-dir"
            )
        # Killed before its first checkpoint: nothing of it can be continued, so the same
        # command starts it again rather than sending the user round in a circle.
        if (path / "progress.csv").exists() and not restarted:  # --resume has said so already
            print(
                f"chac train: {path} holds a run stopped before its first checkpoint; "
                "starting it again from scratch",
                file=sys.stderr,
                flush=True,
            )
        write_run_config(path, config)
    except OSError as e:
        raise ConfigError(f"cannot write run directory {path}: {e.strerror or e}") from None


def check_state_types(state: Any, run_dir: Path) -> None:
    """One line for a checkpoint that loads but whose fields are not what chac writes."""
    problem = None
    if not isinstance(state, dict):
        problem = "it is not a dictionary"
    elif not isinstance(state.get("config"), dict):
        problem = "its config is not a table"
    elif not isinstance(state.get("history"), list) or not all(
        isinstance(row, dict) and {"epoch", "test/success"} <= set(row) for row in state["history"]
    ):
        problem = "its history rows are malformed"
    elif not isinstance(state.get("levels"), list):
        problem = "its levels are not a list"
    elif not _partial_epoch_ok(state.get("partial_epoch")):
        problem = "its partial epoch is malformed"
    if problem:
        raise checkpoint.CheckpointError(f"checkpoint in {run_dir} is not a chac checkpoint ({problem})")


def _partial_epoch_ok(partial: Any) -> bool:
    """None, or the training episodes of an interrupted epoch as ``EpochStats.partial`` writes them."""
    if partial is None:
        return True
    return (
        isinstance(partial, dict)
        and isinstance(partial.get("epoch"), int)
        and isinstance(partial.get("train_success"), list)
        and isinstance(partial.get("updates"), list)
        and all(isinstance(u, list) for u in partial["updates"])
    )


def check_compatible(state: dict[str, Any], config: TrainConfig, run_dir: Path) -> None:
    """One line naming every setting in which the checkpoint differs from the run's config.toml
    (a hand-edited seed or batch size would otherwise be resumed without a word)."""
    saved = state.get("config", {})
    mine = config.to_dict()
    differ = differences(saved, config)
    if differ:
        first = differ[0]
        more = f" (and {', '.join(differ[1:])})" if len(differ) > 1 else ""
        raise checkpoint.CheckpointError(
            f"checkpoint in {run_dir} was made with {first} = {saved[first]!r}, "
            f"but the run's config.toml has {mine[first]!r}{more}"
        )


def load_resume_state(run_dir: Path, config: TrainConfig) -> dict[str, Any] | None:
    """The latest checkpoint of the run in ``run_dir``, checked to be chac's and made with
    ``config``; None where the run stopped before its first checkpoint (it starts again).

    Half-written checkpoint temporaries of a killed process are removed first.
    """
    checkpoint.remove_stale_temporaries(checkpoint.checkpoint_dir(run_dir))
    if not has_checkpoint(run_dir) and not has_rows(run_dir / "progress.csv"):
        return None
    state = checkpoint.load(checkpoint.checkpoint_dir(run_dir) / checkpoint.LATEST)
    check_state_types(state, run_dir)
    check_compatible(state, config, run_dir)
    return state


@contextlib.contextmanager
def checkpoint_fits(run_dir: Path, name: str = "") -> Iterator[None]:
    """One line, instead of a traceback, for a checkpoint (``name``, e.g. ``best.pt``) whose
    tensors do not fit the run's config (raised inside while its state is loaded)."""
    try:
        yield
    except (KeyError, ValueError, RuntimeError, TypeError, AttributeError, IndexError) as e:
        reason = str(e).splitlines()[0][:160] if str(e) else type(e).__name__
        raise checkpoint.CheckpointError(
            f"checkpoint {name + ' ' if name else ''}in {run_dir} does not fit its config ({reason})"
        ) from None


def check_finite_weights(hierarchy: Any, run_dir: Path, which: str = checkpoint.LATEST) -> None:
    """One line for a checkpoint whose loaded weights are NaN or inf (chac never saves such weights,
    so the file was damaged or edited)."""
    try:
        hierarchy.check_finite_weights()
    except NonFiniteError as e:
        raise checkpoint.CheckpointError(
            f"checkpoint {which} in {run_dir} holds non-finite weights ({e})"
        ) from None


def read_finished(run_dir: Path) -> dict[str, Any] | None:
    """The completion record of a run ({"epochs", "early_stop", "test_success"}), None if it has none
    (not finished) or it cannot be read."""
    if not (Path(run_dir) / FINISHED).exists():
        return None
    try:
        record = json.loads(read_text(Path(run_dir) / FINISHED, "completion record"))
    except (ConfigError, ValueError):
        return None
    if not isinstance(record, dict):
        return None
    # Hand-edited or foreign: a record whose fields are not what chac writes counts as none (the run
    # is then resumed from its checkpoint, which writes a good one), never a traceback.
    number = (int, float)
    epochs, early = record.get("epochs", 0), record.get("early_stop", False)
    success = record.get("test_success")
    if (
        not isinstance(epochs, int)
        or isinstance(epochs, bool)
        or not isinstance(early, bool)
        or not isinstance(success, number)
        or isinstance(success, bool)
    ):
        return None
    return record


def mark_finished(run_dir: Path, epochs: int, early_stop: bool, test_success: float) -> None:
    """finished.json says the run is complete (a sweep skips it unless given more epochs)."""
    status = {"epochs": epochs, "early_stop": early_stop, "test_success": test_success}
    write_text_atomic(run_dir / FINISHED, json.dumps(status))

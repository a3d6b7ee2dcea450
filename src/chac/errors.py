"""Errors that stop training for a reason the user should see as one line."""

from __future__ import annotations


class ConfigError(ValueError):
    """A bad option value or config file; the CLI prints it as one line and exits with status 2."""


class NonFiniteError(ArithmeticError):
    """A NaN or inf in an observation or a loss: training stops, the last good checkpoint stays."""


class TrainingInterrupted(Exception):
    """Training stopped on SIGINT/SIGTERM/SIGHUP after saving a checkpoint at an episode boundary."""

    def __init__(self, run_dir: str, epoch: int, episode: int):
        super().__init__(f"checkpoint saved after episode {episode} of epoch {epoch}")
        self.run_dir = run_dir
        self.epoch = epoch
        self.episode = episode


class SweepInterrupted(Exception):
    """A sweep stopped on SIGINT/SIGTERM/SIGHUP: no queued run started, the running ones checkpointed."""

    def __init__(self, sweep_dir: str, finished: int, stopped: int, not_started: int):
        super().__init__(
            f"{finished} run(s) finished, {stopped} stopped with a checkpoint, {not_started} never started"
        )
        self.sweep_dir = sweep_dir


class RunFault(RuntimeError):
    """A fault of the machine, not of the input (a full disk, say): one line and exit status 1;
    the last good checkpoint stays."""


class EnvFault(RuntimeError):
    """A goal env chac did not write broke the Gymnasium API or raised while chac ran it: one line
    naming the env and what it did, exit status 1; the last good checkpoint stays."""

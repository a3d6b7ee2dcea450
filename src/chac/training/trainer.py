"""The training loop: epochs of training episodes and greedy test episodes, with metrics.

for each epoch:
    for each training episode:
        run the hierarchy with exploration (it fills every level's replay)
        once past the pre-training episodes (see updates_after): each level runs `updates` gradient steps
    run `test_episodes` greedy episodes; log test success and the epoch's metrics
    stop early once the recent test success is high enough

Around the loop, all in :mod:`chac.training`: ``devices`` and ``update_threads`` (where it
computes), ``build`` (the levels), ``metrics`` and ``progress`` (what it reports), ``run_dir``,
``checkpoint`` and ``seeding`` (what it saves) and ``stop_signals``.
"""

from __future__ import annotations

import dataclasses
import random
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import chac.training.run_dir
from chac.algorithm.hierarchy import EpisodeResult
from chac.algorithm.level import Level
from chac.algorithm.replay_buffer import buffer_capacity  # noqa: F401  (benchmarks import it from here)
from chac.config import TrainConfig, check_preset_applied
from chac.envs import hac_env_of, make_hac_env
from chac.errors import ConfigError, TrainingInterrupted
from chac.training import checkpoint, resources
from chac.training.build import build_hierarchy, check_precision
from chac.training.devices import resolve_device
from chac.training.metrics import EpochStats, MetricsWriter, early_stop, epoch_row, metric_columns
from chac.training.progress import epoch_report, progress_bar
from chac.training.run_lock import RunLock
from chac.training.seeding import rng_state, set_rng_state, test_seed
from chac.training.stop_signals import graceful_stop, outlive_the_terminal
from chac.training.update_threads import SideBySideChoice, UpdateThreads, update_workers  # noqa: F401


def updates_after(episode: int, config: TrainConfig) -> bool:
    """Whether the levels update after training episode ``episode`` (1-based, counted from the
    start of training): once past the pre-training episodes, counted from the start of training
    or, with ``pretrain_per_epoch``, within each epoch (the original code's ``episode_num >
    pre_episodes`` with its episode_num counting from 0 in every epoch)."""
    if config.pretrain_per_epoch:
        return (episode - 1) % config.train_episodes > config.pretrain_episodes
    return episode > config.pretrain_episodes


class Trainer:
    """Owns the envs, the hierarchy and the run directory of one training run.

    After every epoch it writes the metrics row (progress.csv, TensorBoard) and the checkpoints
    ``latest.pt`` (everything needed to continue) and, when test success improved, ``best.pt``.
    :meth:`resume` rebuilds a trainer from a run directory so that the continued run produces the
    same rows as an uninterrupted one.
    """

    def __init__(self, config: TrainConfig, env: gym.Env | Callable[[], gym.Env] | None = None):
        """``env``: an env instance or a function that makes one, instead of ``config.env``'s id.
        A function is called twice (training and test envs); an instance serves both."""
        config.validate()
        check_preset_applied(config)
        self.config = config
        self.device = resolve_device(config.device)
        check_precision(config, self.device)  # here, not in build_hierarchy: evaluating needs no bf16
        torch.set_num_threads(config.threads)
        random.seed(config.seed)
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        if env is None:
            self.env, self.spec = make_hac_env(config)
            # Test episodes run in an env of their own, reseeded every epoch (see test_seed).
            self.test_env, _ = make_hac_env(config)
        elif isinstance(env, gym.Env):
            self.env, self.spec = hac_env_of(env, config)
            self.test_env = self.env
        else:
            self.env, self.spec = hac_env_of(env(), config)
            self.test_env, _ = hac_env_of(env(), config)
        sp = self.spec
        action_dim = int(np.asarray(sp.action_low).shape[0])
        resources.check(config, sp.state_dim, sp.goal_dim, sp.subgoal_dim, action_dim)
        self.hierarchy = build_hierarchy(config, self.spec, self.device, self.rng)
        self._update_threads = UpdateThreads(config)
        """The threads the levels update on; let go when :meth:`train` returns."""
        self._update_workers = self._update_threads.workers
        self._side_by_side: SideBySideChoice = self._update_threads.choice
        self.columns = metric_columns(config.levels)
        self.epoch = 0
        self.episodes = 0
        self.env_steps = 0
        self.elapsed = 0.0
        """Wall-clock seconds of training so far, across resumes."""
        self.best_test_success = float("-inf")
        self.history: list[dict[str, float]] = []
        self._first_reset = True
        self.run_dir: Path | None = None
        self._resumed = False
        self.restarted = False
        """Set by :meth:`resume` when the run had no checkpoint and starts again from scratch."""
        self.epoch_callback: Callable[[dict[str, float]], bool | None] | None = None
        """Called with each epoch's metrics row after its checkpoint; returning False stops."""
        self.episode_callback: Callable[[EpisodeResult], bool | None] | None = None
        """Called with each training episode's result; returning False stops after that episode
        as a stop request does (a checkpoint with the epoch's episodes so far, then
        :class:`TrainingInterrupted`)."""
        self.tensorboard_log: Path | None = None
        """A folder for the TensorBoard events, in a subfolder named as the run directory; None:
        in the run directory itself."""
        self._lock: RunLock | None = None
        """The run directory's lock, held while training."""
        self._stop_requested = False
        self._partial: dict[str, Any] | None = None
        """The episodes so far of an epoch interrupted by a stop request (saved in latest.pt)."""

    # --- episodes ----------------------------------------------------------------------------
    def _reset(self) -> dict[str, Any]:
        seed = self.config.seed if self._first_reset else None
        self._first_reset = False
        obs, _ = self.env.reset(seed=seed)
        return obs

    def train_episode(self) -> tuple[EpisodeResult, list[dict[str, float]] | None]:
        result = self.hierarchy.run_episode(self.env, self._reset(), train=True)
        self.episodes += 1
        self.env_steps += result.steps
        if not updates_after(self.episodes, self.config):
            return result, None
        return result, self.update_levels()

    def update_levels(self) -> list[dict[str, float]]:
        """After an episode, ``updates`` gradient steps for every level whose replay is big enough.

        The levels may update side by side on threads (:mod:`chac.training.update_threads`). All batches are
        drawn first, level by level, from the one shared generator, so the results are those of
        updating the levels one after the other.
        """
        c = self.config
        levels = self.hierarchy.levels
        batches = [
            level.draw_batches(c.updates, c.batch_size) if len(level.buffer) > c.min_buffer else None
            for level in levels
        ]
        jobs = [(level, b) for level, b in zip(levels, batches, strict=True) if b is not None]

        def run(job: tuple[Level, np.ndarray]) -> dict[str, float]:
            return job[0].update(c.updates, c.batch_size, job[1])

        done = iter(self._update_threads.run(run, jobs, every_level=len(jobs) == len(levels)))
        return [next(done) if b is not None else {} for b in batches]

    @property
    def _update_pool(self) -> ThreadPoolExecutor | None:
        """The update threads' pool while it runs (None before the first side-by-side round)."""
        return self._update_threads.pool

    def test_episodes(self, epoch: int, n: int) -> list[EpisodeResult]:
        """``n`` greedy episodes from the test env seeded for ``epoch``."""
        results = []
        for j in range(n):
            obs, _ = self.test_env.reset(seed=test_seed(self.config.seed, epoch) if j == 0 else None)
            results.append(self.hierarchy.run_episode(self.test_env, obs, train=False))
        return results

    # --- run directory and checkpoints -------------------------------------------------------
    def _open_run_dir(self) -> Path:
        """The new run's directory, created, locked and claimed (see ``run_dir.claim_run_dir``)."""
        path = chac.training.run_dir.make_run_dir(self.config)
        # Locked before the check: of two trainers started together on one directory, one wins.
        if self._lock is None or not self._lock.held:
            self._lock = RunLock(path)
            self._lock.acquire()
        chac.training.run_dir.claim_run_dir(path, self.config, self._lock, self.restarted)
        return path

    def state_dict(self) -> dict[str, Any]:
        """Everything :meth:`resume` needs. Full replays are shared, not copied (see
        :meth:`chac.algorithm.replay_buffer.ReplayBuffer.state_dict`): save it before training goes on."""
        return {
            **checkpoint.header(self.config.to_dict()),
            "epoch": self.epoch,
            "episodes": self.episodes,
            "env_steps": self.env_steps,
            "elapsed": self.elapsed,
            "best_test_success": self.best_test_success,
            "history": [dict(row) for row in self.history],
            "partial_epoch": self._partial,
            "levels": [level.state_dict() for level in self.hierarchy.levels],
            "rng": rng_state(self.rng, self.env, self._first_reset),
        }

    def policy_state_dict(self) -> dict[str, Any]:
        """What best.pt holds: the policy (networks) of this epoch, with the config to rebuild it."""
        return {
            **checkpoint.header(self.config.to_dict()),
            "epoch": self.epoch,
            "test_success": self.history[-1]["test/success"] if self.history else float("nan"),
            "levels": [level.policy_state_dict() for level in self.hierarchy.levels],
        }

    def load_state_dict(self, state: dict[str, Any], adopt_replays: bool = False) -> None:
        """Restore :meth:`state_dict`; ``adopt_replays`` for a state read from a file (no copies)."""
        self.epoch = int(state["epoch"])
        self.episodes = int(state["episodes"])
        self.env_steps = int(state["env_steps"])
        self.elapsed = float(state["elapsed"])
        self.best_test_success = float(state["best_test_success"])
        self.history = [dict(row) for row in state["history"]]
        self._partial = state.get("partial_epoch")
        for level, level_state in zip(self.hierarchy.levels, state["levels"], strict=True):
            level.load_state_dict(level_state, adopt_replay=adopt_replays)
        self._first_reset = set_rng_state(state["rng"], self.rng, self.env)

    def save_checkpoints(self, improved: bool) -> None:
        """latest.pt and, when test success ``improved``, best.pt (never of NaN/inf weights)."""
        assert self.run_dir is not None
        self.hierarchy.check_finite_weights()
        directory = checkpoint.checkpoint_dir(self.run_dir)
        # best.pt first: latest.pt records the best score, so a kill between the two writes must
        # leave the older latest.pt, whose resume redoes this epoch and writes best.pt again.
        if improved:
            checkpoint.save_atomic(self.policy_state_dict(), directory / checkpoint.BEST)
        checkpoint.save_atomic(self.state_dict(), directory / checkpoint.LATEST)

    @classmethod
    def resume(cls, run_dir: str | Path, epochs: int | None = None) -> Trainer:
        """A trainer that continues the run in ``run_dir`` from its latest checkpoint."""
        run_dir = Path(run_dir)
        config = chac.training.run_dir.load_run_config(run_dir)
        planned_epochs = config.epochs
        if epochs is not None:
            config = dataclasses.replace(config, epochs=epochs)
        lock = RunLock(run_dir)
        lock.acquire()  # refused while the run is still training in another process
        try:
            state = chac.training.run_dir.load_resume_state(run_dir, config)
            if state is None:  # stopped before its first checkpoint: start again with its config
                trainer = cls(dataclasses.replace(config, run_dir=str(run_dir)))
                trainer.restarted = True
            else:
                trainer = cls(config)
                with chac.training.run_dir.checkpoint_fits(run_dir):
                    trainer.load_state_dict(state, adopt_replays=True)  # the state is dropped after
                chac.training.run_dir.check_finite_weights(trainer.hierarchy, run_dir)
                trainer.run_dir, trainer._resumed = run_dir, True
                if epochs is not None and epochs < trainer.epoch:
                    # Not a silent "done": config.toml would be rewritten to say fewer epochs
                    # than the run has, and a later plain --resume would stop there too.
                    raise ConfigError(
                        f"--epochs {epochs} is fewer than the {trainer.epoch} epochs {run_dir} has "
                        f"run; give at least {trainer.epoch} (its config.toml says {planned_epochs})"
                    )
                if epochs is not None and epochs > trainer.epoch and trainer.should_stop():
                    # It would train nothing (the early stop holds at once), and config.toml
                    # would say epochs it never ran.
                    raise ConfigError(
                        f"{run_dir} stopped early after epoch {trainer.epoch} (mean test success of its last "
                        f"{config.early_stop_epochs} epochs >= {config.early_stop_success:g}): "
                        f"--epochs {epochs} would train nothing; start a new run to train further"
                    )
                if config.epochs != planned_epochs:
                    chac.training.run_dir.write_run_config(run_dir, config)
            trainer._lock = lock
            return trainer
        except BaseException:
            lock.release()
            raise

    # --- the run -----------------------------------------------------------------------------
    def run_epoch(self, epoch: int) -> dict[str, float]:
        """One epoch of training and test episodes; returns its metrics row.

        After a stop request (SIGINT/SIGTERM/SIGHUP) it saves a checkpoint at the next episode boundary,
        holding the epoch's episodes so far, and raises :class:`TrainingInterrupted`; a resumed
        run continues the epoch from there.
        """
        c = self.config
        started = time.perf_counter()
        stats = EpochStats.resumed(self._partial, epoch)
        self._partial = None
        done = len(stats.train_success)
        with progress_bar(c.train_episodes, f"epoch {epoch}/{c.epochs}", quiet=c.quiet, initial=done) as bar:
            for episode in range(done + 1, c.train_episodes + 1):
                result, update_stats = self.train_episode()
                stats.train_success.append(result.success)
                if update_stats is not None:
                    stats.updates.append(update_stats)
                bar.update()
                if self.episode_callback is not None and self.episode_callback(result) is False:
                    self.request_stop()  # the caller (chac.CHAC.learn's callback) asked to stop here
                # Honoured after every training episode, the epoch's last one included: a
                # resumed run then goes straight to the epoch's test episodes.
                if self._stop_requested:
                    self.elapsed += time.perf_counter() - started
                    self._partial = stats.partial(epoch)
                    self.save_checkpoints(improved=False)
                    raise TrainingInterrupted(str(self.run_dir), epoch, episode)
        stats.add_tests(self.test_episodes(epoch, c.test_episodes), c.levels)
        self.elapsed += time.perf_counter() - started
        return epoch_row(epoch, self.episodes, self.env_steps, self.elapsed, c.levels, stats)

    @property
    def stop_requested(self) -> bool:
        """Whether a stop was asked for. A stop asked during the last epoch's test episodes (or
        those of the epoch that reaches the early stop) does not interrupt: the run finishes."""
        return self._stop_requested

    def request_stop(self) -> None:
        """Ask the run to stop: a checkpoint at the next episode boundary, then
        :class:`TrainingInterrupted` (what the first SIGINT/SIGTERM/SIGHUP does; callable from any thread)."""
        self._stop_requested = True

    def train(self) -> list[dict[str, float]]:
        """Run (or continue) the epochs; returns one metrics row per epoch.

        Rows also go to run_dir/progress.csv and TensorBoard. A resumed run rewrites progress.csv
        from the checkpoint's rows first, so rows written after the last checkpoint are replaced,
        never duplicated.
        """
        try:
            if self._resumed and self.run_dir is not None:
                if self._lock is None:
                    self._lock = RunLock(self.run_dir)
                self._lock.acquire()
            with outlive_the_terminal():  # the Python API too: a closed terminal must not end it mid-print
                return self._train_epochs()
        finally:
            self.close_update_threads()
            if self._lock is not None:
                self._lock.release()

    def _train_epochs(self) -> list[dict[str, float]]:
        c = self.config
        if not self._resumed:
            self.run_dir = self._open_run_dir()
            if not c.quiet:
                print(f"run directory: {self.run_dir}", flush=True)  # at the start, not only the end
        assert self.run_dir is not None
        if self.should_stop() or self.epoch >= c.epochs:
            self._mark_finished()
            return self.history
        with (
            # The first SIGINT/SIGTERM/SIGHUP calls request_stop; a second SIGINT aborts at once.
            graceful_stop(lambda: self._stop_requested, self.request_stop),
            MetricsWriter(self.run_dir, self.columns, self.history, c, self._tensorboard_dir()) as writer,
        ):
            for epoch in range(self.epoch + 1, c.epochs + 1):
                row = self.run_epoch(epoch)
                self.epoch = epoch
                self.history.append(row)
                improved = row["test/success"] > self.best_test_success
                if improved:
                    self.best_test_success = row["test/success"]
                self.save_checkpoints(improved)
                writer.write(row)
                if not c.quiet:
                    print(epoch_report(self.history, c.epochs, c.levels, c.verbose), flush=True)
                if self._stop_requested and epoch < c.epochs and not self.should_stop():
                    # Asked during the epoch's test episodes: the epoch's checkpoint is saved.
                    raise TrainingInterrupted(str(self.run_dir), epoch, c.train_episodes)
                if self.epoch_callback is not None and self.epoch_callback(row) is False:
                    break  # the caller (e.g. chac.CHAC.learn's callback) asked to stop here
                if self.should_stop():
                    if not c.quiet:
                        print(
                            f"early stop: mean test success of the last {c.early_stop_epochs} "
                            f"epochs >= {c.early_stop_success:g}",
                            flush=True,
                        )
                    break
        self._mark_finished()
        return self.history

    def _tensorboard_dir(self) -> Path | None:
        """Where this run's TensorBoard events go (None: the run directory)."""
        if self.tensorboard_log is None or self.run_dir is None:
            return None
        return self.tensorboard_log / self.run_dir.name

    def close_update_threads(self) -> None:
        """Let the update threads go (a later update round starts them again)."""
        self._update_threads.close()

    def _mark_finished(self) -> None:
        """finished.json says the run is complete (a sweep skips it unless given more epochs)."""
        assert self.run_dir is not None
        last = self.history[-1]["test/success"] if self.history else float("nan")
        chac.training.run_dir.mark_finished(self.run_dir, self.epoch, self.should_stop(), last)

    def should_stop(self) -> bool:
        """Whether the early stop is reached (see :func:`chac.training.metrics.early_stop`)."""
        return early_stop(self.history, self.config)

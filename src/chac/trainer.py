"""The training loop: epochs of training episodes and greedy test episodes, with metrics.

for each epoch:
    for each training episode:
        run the hierarchy with exploration (it fills every level's replay)
        once past the pre-training episodes: each level runs `updates` gradient steps
    run `test_episodes` greedy episodes; log test success and the epoch's metrics
    stop early once the recent test success is high enough
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import math
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import gymnasium as gym
import numpy as np
import tomli_w
import torch
from tqdm import tqdm

from chac import __version__, checkpoint, resources
from chac.config import ConfigError, TrainConfig, differences, load_config_file
from chac.envs import hac_env_of, make_hac_env
from chac.envs.base import HACSpec
from chac.errors import NonFiniteError, RunFault, TrainingInterrupted, print_in_signal_handler
from chac.hierarchy import EpisodeResult, Hierarchy
from chac.level import Level, LevelSettings
from chac.replay_buffer import buffer_capacity
from chac.results import FINISHED
from chac.run_lock import RunLock

UPDATE_METRICS = (
    "q_mean",
    "critic_loss",
    "actor_loss",
    "forward_model_loss",
    "curiosity_mean",
    "curiosity_min",
    "curiosity_max",
)
CURIOSITY_SPREAD = ("curiosity_std", "curiosity_p10", "curiosity_p90")
"""Per level: the spread of r_c over the epoch's sampled transitions (a uniform subsample of them)."""


def resolve_device(name: str) -> torch.device:
    """The torch device for --device; a clear error where CUDA is asked for but absent."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except RuntimeError:
        raise ConfigError(f"--device must be cpu, cuda, cuda:N or auto, got {name!r}") from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError(f"--device {name}: CUDA is not available on this machine")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ConfigError(f"--device {name}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    elif device.type != "cpu":
        raise ConfigError(f"--device must be cpu, cuda, cuda:N or auto, got {name!r}")
    return device




def available_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def update_workers(config: TrainConfig) -> int:
    """How many levels update side by side: ``update_threads``, or (0) one per level up to the cores."""
    wanted = config.update_threads or available_cores()
    return max(1, min(wanted, config.levels))


@dataclass
class SideBySideChoice:
    """Whether levels update side by side, chosen by timing (``update_threads`` 0).

    Threads pay off for big updates (batch 1024, a 3x256 forward model: about 1.6x on two cores)
    but lose to the GIL on small ones (batch 256, 64-wide networks). So the first rounds in which
    every level updates alternate between the two ways, ``trials`` rounds each (one after the other
    first), and the faster is kept for the rest of the run. Both give the same numbers; only the
    speed depends on the choice.
    """

    decided: bool | None = None
    """True or False once chosen (or when fixed by update_threads > 1)."""
    trials: int = 3
    """Rounds timed each way before choosing."""
    seconds: dict[bool, list[float]] = field(default_factory=lambda: {False: [], True: []})

    def next_round(self) -> bool:
        if self.decided is not None:
            return self.decided
        return len(self.seconds[True]) < len(self.seconds[False])

    def record(self, side_by_side: bool, seconds: float) -> None:
        if self.decided is not None:
            return
        self.seconds[side_by_side].append(seconds)
        if min(len(v) for v in self.seconds.values()) >= self.trials:
            self.decided = min(self.seconds[True]) < min(self.seconds[False])


def build_hierarchy(
    config: TrainConfig, spec: HACSpec, device: torch.device, rng: np.random.Generator
) -> Hierarchy:
    """The k levels: level 0 acts in the env's action space, the others in the subgoal space."""
    levels = []
    k = config.levels
    ts = list(config.time_scales)
    for i in range(k):
        if i == 0:
            offset = (spec.action_high + spec.action_low) / 2
            half_range = (spec.action_high - spec.action_low) / 2
        else:
            offset, half_range = spec.subgoal_offset, spec.subgoal_half_range
        settings = LevelSettings(
            horizon=ts[i],
            buffer_capacity=buffer_capacity(
                i, ts, config.buffer_episodes, config.buffer_cap, config.her_goals, config.subgoal_test_prob
            ),
            eta=config.eta,
            gamma=config.gamma,
            actor_lr=config.actor_lr,
            critic_lr=config.critic_lr,
            forward_model_lr=config.forward_model_lr,
            hidden=config.hidden,
            forward_model_hidden=config.forward_model_hidden,
            random_action_prob=config.random_action_prob,
            noise=config.action_noise if i == 0 else config.subgoal_noise,
            action_l2=config.action_l2,
            curiosity_norm=config.curiosity_norm,
            curiosity_window=config.curiosity_window,
        )
        goal_dim = spec.goal_dim if i == k - 1 else spec.subgoal_dim
        levels.append(Level(i, spec.state_dim, goal_dim, offset, half_range, settings, device, rng))
    return Hierarchy(spec, levels, ts, config.subgoal_test_prob, config.her_goals, rng)


def run_name(config: TrainConfig, now: float | None = None) -> str:
    """{env}__{exp}__{seed}__{time}, with the env id's '/' made file-name safe."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    return f"{config.env.replace('/', '-')}__{config.experiment()}__{config.seed}__{stamp}"


def metric_columns(levels: int) -> list[str]:
    cols = ["epoch", "episodes", "env_steps", "wall_time", "train/success", "test/success"]
    for i in range(levels):
        if i < levels - 1:
            cols.append(f"level{i}/subgoal_success")
        cols += [f"level{i}/{m}" for m in UPDATE_METRICS + CURIOSITY_SPREAD]
    return cols


@dataclass
class _EpochStats:
    train_success: list[bool] = field(default_factory=list)
    test_success: list[bool] = field(default_factory=list)
    test_given: np.ndarray | None = None
    test_reached: np.ndarray | None = None
    updates: list[list[dict[str, float]]] = field(default_factory=list)


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def _curiosity_spread(level: int, level_updates: list[dict[str, Any]]) -> dict[str, float]:
    """Sample std and 10th/90th percentiles of r_c over an epoch's update rounds at one level.

    A signal that is dead (r_c the same for nearly every transition) shows as a std near 0 and
    p10 close to p90.
    """
    samples = [u["curiosity_samples"] for u in level_updates if "curiosity_samples" in u]
    names = [f"level{level}/{m}" for m in CURIOSITY_SPREAD]
    if not samples:
        return dict.fromkeys(names, float("nan"))
    r_c = torch.cat(samples).double()
    std = float(r_c.std()) if r_c.numel() > 1 else float("nan")
    p10, p90 = (float(q) for q in torch.quantile(r_c, torch.tensor([0.1, 0.9], dtype=torch.float64)))
    return dict(zip(names, (std, p10, p90), strict=True))


def test_seed(seed: int, epoch: int) -> int:
    """Seed of the test environment for one epoch's test episodes: a function of (seed, epoch)
    alone, so `chac eval` can replay exactly the episodes an epoch was tested on."""
    return int(np.random.SeedSequence([seed, epoch]).generate_state(1)[0])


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


def _env_rng_state(env: gym.Env) -> dict[str, Any] | None:
    rng = getattr(env.unwrapped, "_np_random", None)
    return None if rng is None else rng.bit_generator.state


def _set_env_rng_state(env: gym.Env, state: dict[str, Any] | None) -> None:
    if state is None:
        return
    rng = np.random.Generator(getattr(np.random, state["bit_generator"])())
    rng.bit_generator.state = state
    env.unwrapped._np_random = rng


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
        self.config = config
        self.device = resolve_device(config.device)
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
        self._update_workers = update_workers(config)
        self._update_pool: ThreadPoolExecutor | None = None
        """Created on the first side-by-side round, shut down when :meth:`train` returns."""
        self._side_by_side = SideBySideChoice(decided=True if config.update_threads > 1 else None)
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
        if self.episodes <= self.config.pretrain_episodes:
            return result, None
        return result, self.update_levels()

    def update_levels(self) -> list[dict[str, float]]:
        """After an episode, ``updates`` gradient steps for every level whose replay is big enough.

        The levels' networks and replays are disjoint, so they update side by side on threads
        (torch releases the GIL in its kernels). All batches are drawn first, level by level, from
        the one shared generator, so the results are those of updating the levels one after the other.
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

        if self._update_workers > 1 and len(jobs) > 1:
            side_by_side = self._side_by_side.next_round()
            start = time.perf_counter()
            if side_by_side:
                if self._update_pool is None:
                    self._update_pool = ThreadPoolExecutor(self._update_workers, "chac-update")
                results = list(self._update_pool.map(run, jobs))
            else:
                results = [run(job) for job in jobs]
            done = iter(results)
            if len(jobs) == len(levels):  # compare like with like: rounds where every level updates
                self._side_by_side.record(side_by_side, time.perf_counter() - start)
        else:
            done = iter([run(job) for job in jobs])
        return [next(done) if b is not None else {} for b in batches]

    def test_episodes(self, epoch: int, n: int) -> list[EpisodeResult]:
        """``n`` greedy episodes from the test env seeded for ``epoch``."""
        results = []
        for j in range(n):
            obs, _ = self.test_env.reset(seed=test_seed(self.config.seed, epoch) if j == 0 else None)
            results.append(self.hierarchy.run_episode(self.test_env, obs, train=False))
        return results

    # --- run directory and checkpoints -------------------------------------------------------
    def _open_run_dir(self) -> Path:
        c = self.config
        path = Path(c.run_dir) if c.run_dir else Path(c.runs_dir) / run_name(c)
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"cannot write run directory {path}: {e.strerror or e}") from None
        # Locked before the check: of two trainers started together on one directory, one wins.
        if self._lock is None or not self._lock.held:
            self._lock = RunLock(path)
            self._lock.acquire()
        try:
            if (path / "progress.csv").exists():
                if has_checkpoint(path) or _has_rows(path / "progress.csv"):
                    self._lock.release()
                    raise ConfigError(
                        f"run directory {path} already holds a run (progress.csv); "
                        f"continue it with --resume {path}"
                    )
                # Killed before its first checkpoint: nothing of it can be continued, so the
                # same command starts it again rather than sending the user round in a circle.
                if not self.restarted:  # --resume has said so already
                    print(
                        f"chac train: {path} holds a run stopped before its first checkpoint; "
                        "starting it again from scratch",
                        file=sys.stderr,
                        flush=True,
                    )
            write_run_config(path, c)
        except OSError as e:
            raise ConfigError(f"cannot write run directory {path}: {e.strerror or e}") from None
        return path

    def state_dict(self) -> dict[str, Any]:
        """Everything :meth:`resume` needs. Full replays are shared, not copied (see
        :meth:`chac.replay_buffer.ReplayBuffer.state_dict`): save it before training goes on."""
        return {
            "format_version": checkpoint.FORMAT_VERSION,
            "chac_version": __version__,
            "config": self.config.to_dict(),
            "epoch": self.epoch,
            "episodes": self.episodes,
            "env_steps": self.env_steps,
            "elapsed": self.elapsed,
            "best_test_success": self.best_test_success,
            "history": [dict(row) for row in self.history],
            "partial_epoch": self._partial,
            "levels": [level.state_dict() for level in self.hierarchy.levels],
            "rng": {
                "numpy": self.rng.bit_generator.state,
                "torch": torch.get_rng_state(),
                "python": random.getstate(),
                "env": _env_rng_state(self.env),
                "first_reset": self._first_reset,
            },
        }

    def policy_state_dict(self) -> dict[str, Any]:
        return {
            "format_version": checkpoint.FORMAT_VERSION,
            "chac_version": __version__,
            "config": self.config.to_dict(),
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
        rng = state["rng"]
        self.rng.bit_generator.state = rng["numpy"]
        torch.set_rng_state(rng["torch"])
        random.setstate(rng["python"])
        _set_env_rng_state(self.env, rng["env"])
        self._first_reset = bool(rng["first_reset"])

    def save_checkpoints(self, improved: bool) -> None:
        assert self.run_dir is not None
        # Never replace a good checkpoint by one whose weights went NaN/inf in the last updates.
        for level in self.hierarchy.levels:
            for name, net in (("actor", level.actor), ("critic", level.critic)):
                if not all(bool(torch.isfinite(p).all()) for p in net.parameters()):
                    raise NonFiniteError(f"level {level.index}: non-finite {name} weights")
        directory = checkpoint.checkpoint_dir(self.run_dir)
        checkpoint.save_atomic(self.state_dict(), directory / checkpoint.LATEST)
        if improved:
            checkpoint.save_atomic(self.policy_state_dict(), directory / checkpoint.BEST)

    @classmethod
    def resume(cls, run_dir: str | Path, epochs: int | None = None) -> Trainer:
        """A trainer that continues the run in ``run_dir`` from its latest checkpoint."""
        run_dir = Path(run_dir)
        config = load_run_config(run_dir)
        planned_epochs = config.epochs
        if epochs is not None:
            config = dataclasses.replace(config, epochs=epochs)
        lock = RunLock(run_dir)
        lock.acquire()  # refused while the run is still training in another process
        try:
            return cls._resume_locked(run_dir, config, planned_epochs, lock)
        except BaseException:
            lock.release()
            raise

    @classmethod
    def _resume_locked(
        cls, run_dir: Path, config: TrainConfig, planned_epochs: int, lock: RunLock
    ) -> Trainer:
        checkpoint.remove_stale_temporaries(checkpoint.checkpoint_dir(run_dir))
        if not has_checkpoint(run_dir) and not _has_rows(run_dir / "progress.csv"):
            # Stopped before its first checkpoint: start it again, from scratch, with its config.
            trainer = cls(dataclasses.replace(config, run_dir=str(run_dir)))
            trainer.restarted = True
            trainer._lock = lock
            return trainer
        state = checkpoint.load(checkpoint.checkpoint_dir(run_dir) / checkpoint.LATEST)
        _check_state_types(state, run_dir)
        check_compatible(state, config, run_dir)
        trainer = cls(config)
        try:
            trainer.load_state_dict(state, adopt_replays=True)  # the state is dropped right after
        except (KeyError, ValueError, RuntimeError, TypeError, AttributeError, IndexError) as e:
            reason = str(e).splitlines()[0][:160]
            raise checkpoint.CheckpointError(
                f"checkpoint in {run_dir} does not fit its config ({reason})"
            ) from None
        trainer.run_dir = run_dir
        trainer._resumed = True
        trainer._lock = lock
        if config.epochs != planned_epochs:
            # config.toml stays true: it says how many epochs the run is now meant to reach.
            try:
                write_run_config(run_dir, config)
            except OSError as e:
                raise ConfigError(f"cannot write {run_dir / 'config.toml'}: {e.strerror or e}") from None
        return trainer

    # --- the run -----------------------------------------------------------------------------
    def epoch_row(self, epoch: int, stats: _EpochStats) -> dict[str, float]:
        k = self.config.levels
        row: dict[str, float] = {
            "epoch": epoch,
            "episodes": self.episodes,
            "env_steps": self.env_steps,
            "wall_time": self.elapsed,
            "train/success": _mean([float(s) for s in stats.train_success]),
            "test/success": _mean([float(s) for s in stats.test_success]),
        }
        for i in range(k):
            if i < k - 1:
                given = stats.test_given[i] if stats.test_given is not None else 0
                reached = stats.test_reached[i] if stats.test_reached is not None else 0
                row[f"level{i}/subgoal_success"] = reached / given if given else float("nan")
            level_updates = [u[i] for u in stats.updates if u[i]]
            for m in UPDATE_METRICS:
                values = [u[m] for u in level_updates if m in u]
                if m == "curiosity_min":
                    row[f"level{i}/{m}"] = min(values) if values else float("nan")
                elif m == "curiosity_max":
                    row[f"level{i}/{m}"] = max(values) if values else float("nan")
                else:
                    row[f"level{i}/{m}"] = _mean(values)
            row.update(_curiosity_spread(i, level_updates))
        # Plain Python numbers: checkpoints are read with weights_only, which refuses numpy scalars.
        return {k: (int(v) if k in ("epoch", "episodes", "env_steps") else float(v)) for k, v in row.items()}

    def run_epoch(self, epoch: int) -> dict[str, float]:
        """One epoch of training and test episodes; returns its metrics row.

        After a stop request (SIGINT/SIGTERM) it saves a checkpoint at the next episode boundary,
        holding the epoch's episodes so far, and raises :class:`TrainingInterrupted`; a resumed
        run continues the epoch from there.
        """
        c = self.config
        started = time.perf_counter()
        stats = _EpochStats()
        if self._partial is not None and self._partial["epoch"] == epoch:
            stats.train_success = list(self._partial["train_success"])
            stats.updates = [list(u) for u in self._partial["updates"]]
        self._partial = None
        done = len(stats.train_success)
        with progress_bar(c.train_episodes, f"epoch {epoch}", quiet=c.quiet, initial=done) as bar:
            for episode in range(done + 1, c.train_episodes + 1):
                result, update_stats = self.train_episode()
                stats.train_success.append(result.success)
                if update_stats is not None:
                    stats.updates.append(update_stats)
                bar.update()
                # Honoured after every training episode, the epoch's last one included: a
                # resumed run then goes straight to the epoch's test episodes.
                if self._stop_requested:
                    self.elapsed += time.perf_counter() - started
                    self._partial = {
                        "epoch": epoch,
                        "train_success": stats.train_success,
                        "updates": stats.updates,
                    }
                    self.save_checkpoints(improved=False)
                    raise TrainingInterrupted(str(self.run_dir), epoch, episode)
        given = np.zeros(c.levels)
        reached = np.zeros(c.levels)
        for result in self.test_episodes(epoch, c.test_episodes):
            stats.test_success.append(result.success)
            given += result.goals_given
            reached += result.goals_reached
        stats.test_given, stats.test_reached = given, reached
        self.elapsed += time.perf_counter() - started
        return self.epoch_row(epoch, stats)

    @contextlib.contextmanager
    def _graceful_stop(self) -> Iterator[None]:
        """The first SIGINT/SIGTERM asks for a checkpoint at the next episode boundary; a second
        SIGINT aborts at once (the checkpoint of the last epoch stays)."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return

        def request_stop(signum: int, frame: Any) -> None:
            if self._stop_requested:
                if signum == signal.SIGINT:
                    raise KeyboardInterrupt
                return  # a repeated SIGTERM (a sweep sends one every second until the run stops)
            self._stop_requested = True
            print_in_signal_handler(
                "chac: stopping after this episode to save a checkpoint (Ctrl-C again to abort without it)"
            )

        previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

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
            self._graceful_stop(),
            MetricsWriter(self.run_dir, self.columns, self.history, c) as writer,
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
                    print(format_row(row, c.levels), flush=True)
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

    def close_update_threads(self) -> None:
        """Let the update threads go (a later update round starts them again)."""
        if self._update_pool is not None:
            self._update_pool.shutdown()
            self._update_pool = None

    def _mark_finished(self) -> None:
        """finished.json says the run is complete (a sweep skips it unless given more epochs)."""
        assert self.run_dir is not None
        last = self.history[-1]["test/success"] if self.history else float("nan")
        status = {"epochs": self.epoch, "early_stop": self.should_stop(), "test_success": last}
        path = self.run_dir / FINISHED
        tmp = path.with_name(".finished.json.tmp")
        try:
            tmp.write_text(json.dumps(status), encoding="utf-8")
            os.replace(tmp, path)
        except OSError as e:
            raise ConfigError(f"cannot write {path}: {e.strerror or e}") from None

    def should_stop(self) -> bool:
        c = self.config
        recent = [r["test/success"] for r in self.history[-c.early_stop_epochs :]]
        return (
            len(recent) == c.early_stop_epochs
            and c.test_episodes > 0
            and float(np.mean(recent)) >= c.early_stop_success
        )


def write_run_config(run_dir: Path, config: TrainConfig) -> None:
    """config.toml: the effective configuration, written atomically (temporary file, rename)."""
    saved = {"chac_version": __version__, "git_commit": git_commit(), "train": config.to_dict()}
    path = run_dir / "config.toml"
    tmp = path.with_name(".config.toml.tmp")
    tmp.write_text(tomli_w.dumps(saved), encoding="utf-8")
    os.replace(tmp, path)


def has_checkpoint(run_dir: str | Path) -> bool:
    """Whether the run directory holds a latest checkpoint to continue from."""
    return (checkpoint.checkpoint_dir(run_dir) / checkpoint.LATEST).is_file()


def _has_rows(progress: Path) -> bool:
    """Whether a progress.csv holds any epoch row (beyond its header)."""
    try:
        with open(progress, encoding="utf-8") as f:
            return sum(1 for line in f if line.strip()) > 1
    except OSError:
        return False


def load_run_config(run_dir: str | Path) -> TrainConfig:
    """The config a run directory was started with (its config.toml)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"no run directory {run_dir}")
    values = load_config_file(run_dir / "config.toml")
    config = dataclasses.replace(TrainConfig(), **values)
    config.validate()
    return config


def _check_state_types(state: Any, run_dir: Path) -> None:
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
    if problem:
        raise checkpoint.CheckpointError(f"checkpoint in {run_dir} is not a chac checkpoint ({problem})")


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


class MetricsWriter:
    """progress.csv and TensorBoard scalars, one row per epoch."""

    def __init__(
        self,
        run_dir: Path,
        columns: list[str],
        previous: list[dict[str, float]],
        config: TrainConfig | None = None,
    ):
        self.path = run_dir / "progress.csv"
        self.columns = columns
        try:
            self.file: TextIO = open(self.path, "w", newline="", encoding="utf-8")  # noqa: SIM115
        except OSError as e:
            raise ConfigError(f"cannot write {self.path}: {e.strerror or e}") from None
        self.csv = csv.DictWriter(self.file, fieldnames=columns)
        self.csv.writeheader()
        for row in previous:
            self._write_csv(row)
        self.file.flush()
        from torch.utils.tensorboard import SummaryWriter  # slow import: only when training

        self.tensorboard = SummaryWriter(log_dir=str(run_dir))
        if config is not None and not previous:  # the run's hyperparameters, once, as a table
            table = "\n".join(f"| {k} | {v} |" for k, v in config.to_dict().items())
            self.tensorboard.add_text("config", "| option | value |\n|---|---|\n" + table, 0)

    def _write_csv(self, row: dict[str, float]) -> None:
        self.csv.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()})

    def write(self, row: dict[str, float]) -> None:
        try:
            self._write(row)
        except OSError as e:
            raise RunFault(
                f"cannot write {self.path}: {e.strerror or e}; the epoch's checkpoint is saved"
            ) from None

    def _write(self, row: dict[str, float]) -> None:
        self._write_csv(row)
        self.file.flush()
        # Env steps on the x axis, as RL curves are compared; the epoch is a scalar of its own.
        step = int(row["env_steps"])
        for name, value in row.items():
            if name != "env_steps" and not (isinstance(value, float) and math.isnan(value)):
                self.tensorboard.add_scalar(name, value, step)
        self.tensorboard.flush()

    def __enter__(self) -> MetricsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.file.close()
        self.tensorboard.close()


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass


PROGRESS_EVERY = 30.0
"""Seconds between progress lines when the output is not a terminal (a log file, a sweep)."""


class _ProgressLines:
    """The plain fallback of the bar: a line at most every PROGRESS_EVERY seconds, so that a log
    file shows a long epoch (an Ant epoch takes minutes) moving."""

    def __init__(self, total: int, description: str, initial: int):
        self.total, self.description, self.done = total, description, initial
        self.started = self.last = time.perf_counter()

    def update(self, n: int = 1) -> None:
        self.done += n
        now = time.perf_counter()
        if now - self.last >= PROGRESS_EVERY and self.done < self.total:
            self.last = now
            print(
                f"{self.description}: {self.done}/{self.total} training episodes, "
                f"{now - self.started:.0f} s",
                flush=True,
            )


@contextlib.contextmanager
def progress_bar(total: int, description: str, quiet: bool = False, initial: int = 0) -> Iterator[Any]:
    """A tqdm bar on a terminal; otherwise a progress line at most every 30 s (none if quiet)."""
    if quiet:
        yield _NoBar()
        return
    if not sys.stderr.isatty():
        yield _ProgressLines(total, description, initial)
        return
    with tqdm(total=total, initial=initial, desc=description, leave=False, unit="ep") as bar:
        yield bar


def format_row(row: dict[str, float], levels: int) -> str:
    """One console line per epoch."""

    def fmt(v: float, spec: str) -> str:
        return "-" if isinstance(v, float) and math.isnan(v) else format(v, spec)

    parts = [
        f"epoch {int(row['epoch']):3d}",
        f"episodes {int(row['episodes']):5d}",
        f"steps {int(row['env_steps']):8d}",
        f"test {fmt(row['test/success'], '.2f')}",
        f"train {fmt(row['train/success'], '.2f')}",
    ]
    for i in range(levels):
        level = [f"L{i}"]
        if i < levels - 1:
            level.append(f"sg {fmt(row[f'level{i}/subgoal_success'], '.2f')}")
        level.append(f"Q {fmt(row[f'level{i}/q_mean'], '.2f')}")
        if not math.isnan(row[f"level{i}/curiosity_mean"]):
            # The mean and, so that a dead signal shows, the 10th to 90th percentile of r_c.
            p10, p90 = (fmt(row[f"level{i}/curiosity_p{q}"], ".2f") for q in (10, 90))
            level.append(f"cur {fmt(row[f'level{i}/curiosity_mean'], '.2f')} [{p10},{p90}]")
        parts.append(" ".join(level))
    parts.append(f"{row['wall_time']:.0f}s")
    return " | ".join(parts)

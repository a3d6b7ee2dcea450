"""The training loop: epochs of training episodes and greedy test episodes, with metrics.

for each epoch:
    for each training episode:
        run the hierarchy with exploration (it fills every level's replay)
        once past the pre-training episodes: each level runs `updates` gradient steps
    run `test_episodes` greedy episodes; log test success and the epoch's metrics
    stop early once the recent test success is high enough
"""

from __future__ import annotations

import csv
import math
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import tomli_w
import torch

from chac import __version__
from chac.config import ConfigError, TrainConfig
from chac.envs import make_hac_env
from chac.envs.base import HACSpec
from chac.hierarchy import EpisodeResult, Hierarchy
from chac.level import Level, LevelSettings

UPDATE_METRICS = (
    "q_mean",
    "critic_loss",
    "actor_loss",
    "forward_model_loss",
    "curiosity_mean",
    "curiosity_min",
    "curiosity_max",
)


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


def buffer_capacity(level: int, time_scales: list[int], episodes: int, cap: int) -> int:
    """Transitions of ``episodes`` episodes at ``level``: per sequence 3H (+ int(0.3H) penalties
    above level 0), times the sequences per episode, prod(H_j) of the levels above."""
    horizon = time_scales[level]
    per_sequence = 3 * horizon + (int(0.3 * horizon) if level > 0 else 0)
    sequences = math.prod(time_scales[level + 1 :])
    return int(min(per_sequence * sequences * episodes, cap))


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
            buffer_capacity=buffer_capacity(i, ts, config.buffer_episodes, config.buffer_cap),
            eta=config.eta,
            gamma=config.gamma,
            actor_lr=config.actor_lr,
            critic_lr=config.critic_lr,
            forward_model_lr=config.forward_model_lr,
            hidden=config.hidden,
            forward_model_hidden=config.forward_model_hidden,
            random_action_prob=config.random_action_prob,
            noise=config.action_noise if i == 0 else config.subgoal_noise,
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
        cols += [f"level{i}/{m}" for m in UPDATE_METRICS]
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


class Trainer:
    """Owns the env, the hierarchy and the run directory of one training run."""

    def __init__(self, config: TrainConfig, origin: dict[str, str] | None = None):
        config.validate()
        self.config = config
        self.origin = origin or {}
        self.device = resolve_device(config.device)
        torch.set_num_threads(config.threads)
        random.seed(config.seed)
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.env, self.spec = make_hac_env(config)
        self.hierarchy = build_hierarchy(config, self.spec, self.device, self.rng)
        self.columns = metric_columns(config.levels)
        self.episodes = 0
        self.env_steps = 0
        self.history: list[dict[str, float]] = []
        self._first_reset = True
        self.run_dir: Path | None = None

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
        stats = []
        for level in self.hierarchy.levels:
            if len(level.buffer) > self.config.min_buffer:
                stats.append(level.update(self.config.updates, self.config.batch_size))
            else:
                stats.append({})
        return result, stats

    def test_episode(self) -> EpisodeResult:
        return self.hierarchy.run_episode(self.env, self._reset(), train=False)

    # --- the run -----------------------------------------------------------------------------
    def _open_run_dir(self) -> Path:
        c = self.config
        path = Path(c.run_dir) if c.run_dir else Path(c.runs_dir) / run_name(c)
        try:
            path.mkdir(parents=True, exist_ok=True)
            if (path / "progress.csv").exists():
                raise ConfigError(f"run directory {path} already holds a run (progress.csv)")
            saved = {"chac_version": __version__, "train": c.to_dict()}
            (path / "config.toml").write_text(tomli_w.dumps(saved), encoding="utf-8")
        except OSError as e:
            raise ConfigError(f"cannot write run directory {path}: {e.strerror or e}") from None
        return path

    def epoch_row(self, epoch: int, stats: _EpochStats, start: float) -> dict[str, float]:
        k = self.config.levels
        row: dict[str, float] = {
            "epoch": epoch,
            "episodes": self.episodes,
            "env_steps": self.env_steps,
            "wall_time": time.perf_counter() - start,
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
        return row

    def train(self) -> list[dict[str, float]]:
        """Run the epochs; returns one metrics row per epoch (also in run_dir/progress.csv)."""
        c = self.config
        self.run_dir = self._open_run_dir()
        start = time.perf_counter()
        with open(self.run_dir / "progress.csv", "w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=self.columns)
            writer.writeheader()
            for epoch in range(1, c.epochs + 1):
                stats = _EpochStats()
                for _ in range(c.train_episodes):
                    result, update_stats = self.train_episode()
                    stats.train_success.append(result.success)
                    if update_stats is not None:
                        stats.updates.append(update_stats)
                given = np.zeros(c.levels)
                reached = np.zeros(c.levels)
                for _ in range(c.test_episodes):
                    result = self.test_episode()
                    stats.test_success.append(result.success)
                    given += result.goals_given
                    reached += result.goals_reached
                stats.test_given, stats.test_reached = given, reached
                row = self.epoch_row(epoch, stats, start)
                self.history.append(row)
                _write_row(writer, f, row)
                if not c.quiet:
                    print(format_row(row, c.levels), flush=True)
                if self.should_stop():
                    if not c.quiet:
                        print(
                            f"early stop: mean test success of the last {c.early_stop_epochs} "
                            f"epochs >= {c.early_stop_success:g}",
                            flush=True,
                        )
                    break
        return self.history

    def should_stop(self) -> bool:
        c = self.config
        recent = [r["test/success"] for r in self.history[-c.early_stop_epochs :]]
        return (
            len(recent) == c.early_stop_epochs
            and c.test_episodes > 0
            and float(np.mean(recent)) >= c.early_stop_success
        )


def _write_row(writer: csv.DictWriter, f: TextIO, row: dict[str, float]) -> None:
    writer.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()})
    f.flush()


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
            level.append(f"cur {fmt(row[f'level{i}/curiosity_mean'], '.2f')}")
        parts.append(" ".join(level))
    parts.append(f"{row['wall_time']:.0f}s")
    return " | ".join(parts)

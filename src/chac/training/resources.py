"""What a configuration will need in memory, checked against the machine before any work starts.

A size that cannot be met (a replay of 10**12 transitions, layers of 200,000 units, 10**10 updates
per round) would otherwise end in an out-of-memory kill or a long traceback, possibly after the
pre-training episodes. The estimate counts the big allocations only: the replays when full, the
networks with their gradients and Adam moments, one update round's batch indices, and one batch's
tensors and activations.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from chac.algorithm.replay_buffer import buffer_capacity
from chac.errors import ConfigError
from chac.training import cgroups

FLOAT = 4  # bytes: replays and networks are float32
INDEX = 8  # bytes: batch indices are int64


def available_memory(proc: Path = cgroups.PROC) -> int | None:
    """Bytes the machine can give now: Linux's MemAvailable, or less where this process's memory
    cgroup (a container's or a Slurm job's limit) has less room; None where neither can be read."""
    machine = None
    for line in (cgroups.read_small_file(proc / "meminfo") or "").splitlines():
        name, _, value = line.partition(":")
        if name == "MemAvailable" and (kib := cgroups.number(value.removesuffix(" kB"))) is not None:
            machine = kib * 1024
    known = [v for v in (machine, cgroups.memory_room(proc)) if v is not None]
    return min(known, default=None)


def _mlp_params(inputs: int, hidden: Sequence[int], outputs: int) -> int:
    widths = [inputs, *hidden, outputs]
    return sum(a * b + b for a, b in zip(widths, widths[1:], strict=False))


def estimate(config: Any, state_dim: int, goal_dim: int, subgoal_dim: int, action_dim: int) -> dict[str, int]:
    """Bytes per part: replay, networks, batches (see the module's docstring)."""
    k = config.levels
    ts = list(config.time_scales)
    replay = networks = 0
    widest = max([*config.hidden, *config.forward_model_hidden, state_dim])
    for i in range(k):
        goal = goal_dim if i == k - 1 else subgoal_dim
        action = action_dim if i == 0 else subgoal_dim
        capacity = buffer_capacity(
            i, ts, config.buffer_episodes, config.buffer_cap, config.her_goals, config.subgoal_test_prob
        )
        replay += capacity * (2 * state_dim + action + goal + 2) * FLOAT
        params = _mlp_params(state_dim + goal, config.hidden, action)
        params += _mlp_params(state_dim + goal + action, config.hidden, 1)
        if config.eta < 1.0:
            params += _mlp_params(state_dim + action, config.forward_model_hidden, state_dim)
        networks += 4 * params * FLOAT  # weights, gradients, Adam's two moments
    # One round's indices for every level, and about 16 batch-wide tensors of the widest layer.
    batches = k * config.updates * config.batch_size * INDEX + 16 * config.batch_size * widest * FLOAT
    return {"replay": replay, "networks": networks, "batches": batches}


def check(config: Any, state_dim: int, goal_dim: int, subgoal_dim: int, action_dim: int) -> None:
    """One line (ConfigError) if the configuration needs more memory than the machine has."""
    parts = estimate(config, state_dim, goal_dim, subgoal_dim, action_dim)
    available = available_memory()
    total = sum(parts.values())
    if available is not None and total > available:
        biggest = max(parts, key=lambda p: parts[p])
        hint = {
            "replay": "--buffer-episodes or --buffer-cap",
            "networks": "--hidden or --forward-model-hidden",
            "batches": "--batch-size or --updates",
        }[biggest]
        raise ConfigError(
            f"this configuration needs about {_gib(total)} of memory ({biggest}: {_gib(parts[biggest])}), "
            f"but {_gib(available)} is available; lower {hint}"
        )


def _gib(n: int | float) -> str:
    return f"{n / 2**30:,.1f} GiB" if n < 2**70 else f"about 2**{math.log2(n):.0f} bytes"

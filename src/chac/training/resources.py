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

FLOAT = 4  # bytes: replays and networks are float32
INDEX = 8  # bytes: batch indices are int64


def available_memory(proc: Path = Path("/proc")) -> int | None:
    """Bytes the machine can give now: Linux's MemAvailable, or less where this process's memory
    cgroup (a container's or a Slurm job's limit) has less room; None where neither can be read."""
    machine = None
    try:
        with open(proc / "meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    machine = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    group = cgroup_room(proc)
    if machine is None or group is None:
        return group if machine is None else machine
    return min(machine, group)


UNLIMITED = 2**62
"""cgroup v1 writes "no limit" as a number near 2**63."""


def cgroup_room(proc: Path = Path("/proc")) -> int | None:
    """Bytes this process's memory cgroup can still take before its limit, the least over it and
    the ancestors that set one (cgroup v2 or v1); None without a limit or where it cannot be read.

    Reclaimable file cache (``inactive_file``) counts as room, as MemAvailable counts it."""
    try:
        mounts = (proc / "self" / "mountinfo").read_text().splitlines()
        groups = (proc / "self" / "cgroup").read_text().splitlines()
    except OSError:
        return None
    rooms = []
    for version, limit_file, usage_file, cache_key in (
        (2, "memory.max", "memory.current", "inactive_file"),
        (1, "memory.limit_in_bytes", "memory.usage_in_bytes", "total_inactive_file"),
    ):
        # Both are looked at: a hybrid system mounts v2 while the memory controller is v1's.
        folder = _cgroup_folder(mounts, groups, version)
        if folder is None:
            continue
        for level in [folder, *folder.parents]:
            limit = _read_int(level / limit_file)
            if limit is not None and limit < UNLIMITED:
                usage = _read_int(level / usage_file) or 0
                rooms.append(max(0, limit - usage + _stat(level / "memory.stat", cache_key)))
            if level == Path(folder.anchor) or not (level.parent / limit_file).exists():
                break  # the mount's top: its parents are other file systems
    return min(rooms) if rooms else None


def _cgroup_folder(mounts: list[str], groups: list[str], version: int) -> Path | None:
    """The folder of this process's memory cgroup of ``version``, from /proc/self/{mountinfo,cgroup}."""
    for line in groups:
        number, _, rest = line.partition(":")
        controllers, _, path = rest.partition(":")
        if (version == 2 and number == "0" and not controllers) or (
            version == 1 and "memory" in controllers.split(",")
        ):
            break
    else:
        return None
    for mount in mounts:
        fields, _, fs = mount.partition(" - ")
        parts, fs_parts = fields.split(), fs.split()
        if len(parts) < 5 or len(fs_parts) < 3:
            continue
        if (version == 2 and fs_parts[0] == "cgroup2") or (
            version == 1 and fs_parts[0] == "cgroup" and "memory" in fs_parts[2].split(",")
        ):
            root, point = parts[3], parts[4]
            # In a container the mount's root is the container's own group: the path is below it.
            relative = path[len(root) :] if root != "/" and path.startswith(root) else path
            return Path(point) / relative.lstrip("/")
    return None


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None  # cgroup v2 writes "max" for no limit


def _stat(path: Path, key: str) -> int:
    try:
        for line in path.read_text().splitlines():
            name, _, value = line.partition(" ")
            if name == key and value.strip().isdigit():
                return int(value)
    except OSError:
        pass
    return 0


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

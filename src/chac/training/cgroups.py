"""What this process's control groups allow: the memory room and the CPU quota a container or a
Slurm job sets, which the machine's own figures (MemAvailable, the core count) do not show.

Both cgroup versions are read, v2 (``memory.max``, ``cpu.max``) and v1 (``memory.limit_in_bytes``,
``cpu.cfs_quota_us``), each over the group and the ancestors that set a limit: a hybrid system
mounts v2 while the controllers are v1's. Anything unreadable counts as no limit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

PROC = Path("/proc")

UNLIMITED = 2**62
"""cgroup v1 writes "no memory limit" as a number near 2**63."""


def memory_room(proc: Path = PROC) -> int | None:
    """Bytes the memory cgroups can still take before the tightest limit; None without a limit.
    Reclaimable file cache (``inactive_file``) counts as room, as MemAvailable counts it."""

    def v2(level: Path) -> int | None:
        limit = _read_int(level / "memory.max")  # "max": no limit
        if limit is None:
            return None
        used = (_read_int(level / "memory.current") or 0) - _stat(level / "memory.stat", "inactive_file")
        return max(0, limit - used)

    def v1(level: Path) -> int | None:
        limit = _read_int(level / "memory.limit_in_bytes")
        if limit is None or limit >= UNLIMITED:
            return None
        used = (_read_int(level / "memory.usage_in_bytes") or 0) - _stat(
            level / "memory.stat", "total_inactive_file"
        )
        return max(0, limit - used)

    return _tightest(proc, "memory", v2, v1)


def cpu_quota(proc: Path = PROC) -> int | None:
    """Cores' worth of CPU time the cpu cgroups allow (rounded up); None without a quota."""

    def v2(level: Path) -> int | None:
        try:
            quota, period = (level / "cpu.max").read_text().split()[:2]
        except (OSError, ValueError):
            return None
        if not quota.isdigit() or not period.isdigit() or int(period) == 0:
            return None  # "max": no quota
        return max(1, math.ceil(int(quota) / int(period)))

    def v1(level: Path) -> int | None:
        quota, period = _read_int(level / "cpu.cfs_quota_us"), _read_int(level / "cpu.cfs_period_us")
        if quota is None or not period:  # -1 (not digits): no quota
            return None
        return max(1, math.ceil(quota / period))

    return _tightest(proc, "cpu", v2, v1)


def _tightest(
    proc: Path, controller: str, v2: Callable[[Path], int | None], v1: Callable[[Path], int | None]
) -> int | None:
    """The least limit over the process's group and its ancestors, in both cgroup versions."""
    try:
        mounts = (proc / "self" / "mountinfo").read_text().splitlines()
        groups = (proc / "self" / "cgroup").read_text().splitlines()
    except OSError:
        return None
    limits = []
    for version, read in ((2, v2), (1, v1)):
        found = _group_folder(mounts, groups, version, controller)
        if found is None:
            continue
        folder, top = found
        # Up to the mount's top (a group without the controller's files may sit between limits).
        for level in [folder, *(p for p in folder.parents if p.is_relative_to(top))]:
            limit = read(level)
            if limit is not None:
                limits.append(limit)
    return min(limits) if limits else None


def _group_folder(
    mounts: list[str], groups: list[str], version: int, controller: str
) -> tuple[Path, Path] | None:
    """The folder of this process's group for ``controller`` and the mount it is under, from
    /proc/self/{mountinfo,cgroup}."""
    for line in groups:
        number, _, rest = line.partition(":")
        controllers, _, path = rest.partition(":")
        if (version == 2 and number == "0" and not controllers) or (
            version == 1 and controller in controllers.split(",")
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
            version == 1 and fs_parts[0] == "cgroup" and controller in fs_parts[2].split(",")
        ):
            root, point = parts[3], parts[4]
            # In a container the mount's root is the container's own group: the path is below it.
            relative = path[len(root) :] if root != "/" and path.startswith(root) else path
            return Path(point) / relative.lstrip("/"), Path(point)
    return None


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def _stat(path: Path, key: str) -> int:
    """A field of a memory.stat file; 0 if it is not there."""
    try:
        for line in path.read_text().splitlines():
            name, _, value = line.partition(" ")
            if name == key and value.strip().isdigit():
                return int(value)
    except OSError:
        pass
    return 0

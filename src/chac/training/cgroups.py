"""What this process's control groups allow: the memory room and the CPU quota a container or a
Slurm job sets, which the machine's own figures (MemAvailable, the core count) do not show.

Both cgroup versions are read, v2 (``memory.max``, ``cpu.max``) and v1 (``memory.limit_in_bytes``,
``cpu.cfs_quota_us``), each over the group and its ancestors up to the mount's top: a hybrid
system mounts v2 while the controllers are v1's. Nothing here raises: a file that cannot be read
or parsed counts as no limit.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path

PROC = Path("/proc")

UNLIMITED = 2**62
"""cgroup v1 writes "no memory limit" as a number near 2**63."""

MAX_READ = 1 << 20
"""Bytes read of a /proc or cgroup file at most (the mountinfo of thousands of mounts fits)."""


def read_small_file(path: Path) -> str | None:
    """The text of a small kernel file, or None if it cannot be read. Opened without blocking (a
    FIFO in its place would hang a plain open) and decoded as file names are (any byte is kept)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except (OSError, ValueError):  # ValueError: a NUL byte in the path
        return None
    try:
        chunks, size = [], 0
        while size < MAX_READ:
            chunk = os.read(fd, MAX_READ - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        return os.fsdecode(b"".join(chunks))
    except OSError:
        return None
    finally:
        os.close(fd)


def number(text: str | None) -> int | None:
    """A non-negative decimal integer of ASCII digits, or None ("max", "-1", junk, absurd lengths)."""
    text = (text or "").strip()
    return int(text) if text.isascii() and text.isdigit() and len(text) <= 40 else None


def _stat(folder: Path, key: str) -> int:
    """A field of the group's memory.stat; 0 if it is not there."""
    for line in (read_small_file(folder / "memory.stat") or "").splitlines():
        name, _, value = line.partition(" ")
        if name == key:
            return number(value) or 0
    return 0


def _room(limit: int, usage: int, inactive_file: int, active_file: int) -> int:
    # The kernel reclaims file cache before it kills: the inactive part counts as room, and half
    # of the active part (a reserve, as MemAvailable keeps one).
    return max(0, limit - usage + inactive_file + active_file // 2)


def memory_room(proc: Path = PROC) -> int | None:
    """Bytes the memory cgroups can still take before the tightest limit; None without a limit."""

    def v2(folder: Path) -> int | None:
        limit = number(read_small_file(folder / "memory.max"))  # "max": no limit
        if limit is None:
            return None
        usage = number(read_small_file(folder / "memory.current")) or 0
        return _room(limit, usage, _stat(folder, "inactive_file"), _stat(folder, "active_file"))

    def v1(folder: Path) -> int | None:
        limits = [number(read_small_file(folder / "memory.limit_in_bytes"))]
        limits.append(_stat(folder, "hierarchical_memory_limit") or None)  # also the ancestors' we cannot see
        limit = min((v for v in limits if v is not None), default=UNLIMITED)
        if limit >= UNLIMITED:
            return None
        usage = number(read_small_file(folder / "memory.usage_in_bytes")) or 0
        return _room(limit, usage, _stat(folder, "total_inactive_file"), _stat(folder, "total_active_file"))

    return _tightest(proc, "memory", v2, v1)


def _cores(quota: int, period: int) -> int:
    """Cores' worth of time in a quota, rounded up (as the JDK and loky do), at least 1."""
    return max(1, -(-quota // period))


def cpu_quota(proc: Path = PROC) -> int | None:
    """Cores' worth of CPU time the cpu cgroups allow; None without a quota."""

    def v2(folder: Path) -> int | None:
        fields = (read_small_file(folder / "cpu.max") or "").split()
        quota, period = (number(f) for f in (fields + ["", ""])[:2])
        return _cores(quota, period) if quota is not None and period else None  # "max": none

    def v1(folder: Path) -> int | None:
        quota = number(read_small_file(folder / "cpu.cfs_quota_us"))  # -1: none
        period = number(read_small_file(folder / "cpu.cfs_period_us"))
        return _cores(quota, period) if quota is not None and period else None

    return _tightest(proc, "cpu", v2, v1)


def _tightest(
    proc: Path, controller: str, v2: Callable[[Path], int | None], v1: Callable[[Path], int | None]
) -> int | None:
    """The least of what ``v2`` or ``v1`` reads in the process's group and each ancestor."""
    mounts = (read_small_file(proc / "self" / "mountinfo") or "").splitlines()
    groups = (read_small_file(proc / "self" / "cgroup") or "").splitlines()
    values = []
    for version, read in ((2, v2), (1, v1)):
        found = _group_folder(mounts, groups, version, controller)
        if found is None:
            continue
        folder, top = found
        # Up to the mount's top (a group without the controller's files may sit between limits).
        for level in [folder, *(p for p in folder.parents if p.is_relative_to(top))]:
            value = read(level)
            if value is not None:
                values.append(value)
    return min(values) if values else None


def _unescape(field: str) -> str:
    """A mountinfo path: the kernel writes a space, tab, newline and backslash as \\ooo."""
    return re.sub(r"\\([0-7]{3})", lambda m: chr(int(m.group(1), 8)), field)


def _group_folder(
    mounts: list[str], groups: list[str], version: int, controller: str
) -> tuple[Path, Path] | None:
    """The folder of this process's group for ``controller`` and the top of the mount it is
    under, from /proc/self/cgroup and /proc/self/mountinfo; None if none holds it."""
    for line in groups:
        number, _, rest = line.partition(":")
        controllers, _, path = rest.partition(":")
        if (version == 2 and number == "0" and not controllers) or (
            version == 1 and controller in controllers.split(",")
        ):
            break
    else:
        return None
    if not path.startswith("/") or ".." in path.split("/"):
        return None  # outside the cgroup namespace's root: not a folder we can see
    for mount in mounts:
        fields, separator, fs = mount.partition(" - ")
        parts, fs_parts = fields.split(" "), fs.split(" ")
        if not separator or len(parts) < 5 or not fs_parts:
            continue
        kind, options = fs_parts[0], fs_parts[-1].split(",")
        if not (
            (version == 2 and kind == "cgroup2")
            or (version == 1 and kind == "cgroup" and controller in options)
        ):
            continue
        root, point = _unescape(parts[3]), _unescape(parts[4])
        # The mount shows the groups under its root (in a container, often the container's own).
        if root == "/" or path == root or path.startswith(root.rstrip("/") + "/"):
            relative = path if root == "/" else path[len(root) :]
            return Path(point) / relative.lstrip("/"), Path(point)
    return None

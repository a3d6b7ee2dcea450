"""The memory chac counts on: MemAvailable, or less where a memory cgroup (a container's or a
Slurm job's limit) leaves less room; a configuration that needs more is one line, not the kernel's
out-of-memory kill."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from chac.training.resources import available_memory, cgroup_room

GIB = 2**30


def _fake_proc(tmp_path: Path, cgroup: str, mountinfo: str, meminfo_kib: int | None = 16 * 2**20) -> Path:
    proc = tmp_path / "proc"
    (proc / "self").mkdir(parents=True)
    (proc / "self" / "cgroup").write_text(cgroup)
    (proc / "self" / "mountinfo").write_text(mountinfo)
    if meminfo_kib is not None:
        (proc / "meminfo").write_text(f"MemTotal: {2 * meminfo_kib} kB\nMemAvailable: {meminfo_kib} kB\n")
    return proc


def _group(folder: Path, files: dict[str, str]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (folder / name).write_text(text)


def _v2_mount(point: Path, root: str = "/") -> str:
    return f"30 23 0:26 {root} {point} rw,nosuid - cgroup2 cgroup2 rw\n"


def test_a_cgroup_v2_limit_leaves_less_room_than_the_machine(tmp_path):
    mount = tmp_path / "cg"
    _group(mount, {"cgroup.procs": ""})  # the top: no memory.max there
    _group(mount / "job", {"memory.max": str(4 * GIB), "memory.current": str(GIB), "memory.stat": ""})
    _group(
        mount / "job" / "step",
        {
            "memory.max": "max",
            "memory.current": str(GIB),
            "memory.stat": f"anon 1\ninactive_file {GIB // 2}\n",
        },
    )
    proc = _fake_proc(tmp_path, "0::/job/step\n", _v2_mount(mount))
    assert cgroup_room(proc) == 3 * GIB  # the job's limit; the step sets none, its cache not counted there
    assert available_memory(proc) == 3 * GIB  # less than MemAvailable's 16 GiB


def test_the_least_room_over_the_groups_that_set_a_limit_counts_with_the_cache_as_room(tmp_path):
    mount = tmp_path / "cg"
    _group(mount, {"cgroup.procs": ""})
    _group(mount / "a", {"memory.max": str(8 * GIB), "memory.current": str(2 * GIB)})
    _group(
        mount / "a" / "b",
        {"memory.max": str(3 * GIB), "memory.current": str(2 * GIB), "memory.stat": f"inactive_file {GIB}\n"},
    )
    proc = _fake_proc(tmp_path, "0::/a/b\n", _v2_mount(mount))
    assert cgroup_room(proc) == 2 * GIB  # 3 - 2 + 1 of reclaimable cache, under a's 6


def test_a_containers_own_group_as_the_mounts_root_is_found(tmp_path):
    mount = tmp_path / "cg"
    _group(mount, {"memory.max": str(2 * GIB), "memory.current": str(GIB)})
    proc = _fake_proc(tmp_path, "0::/docker/abc\n", _v2_mount(mount, root="/docker/abc"))
    assert cgroup_room(proc) == GIB


def test_a_v1_memory_controller_beside_an_empty_v2_mount_is_read(tmp_path):
    unified, memory = tmp_path / "unified", tmp_path / "memory"
    _group(unified, {"cgroup.procs": ""})
    _group(memory, {"memory.limit_in_bytes": "9223372036854771712", "memory.usage_in_bytes": str(GIB)})
    _group(
        memory / "job",
        {
            "memory.limit_in_bytes": str(2 * GIB),
            "memory.usage_in_bytes": str(GIB),
            "memory.stat": f"cache 5\ntotal_inactive_file {GIB // 4}\n",
        },
    )
    mountinfo = _v2_mount(unified) + f"36 32 0:33 / {memory} rw,relatime - cgroup cgroup rw,memory\n"
    proc = _fake_proc(tmp_path, "4:memory:/job\n1:cpu:/\n0::/\n", mountinfo)
    assert cgroup_room(proc) == GIB + GIB // 4


@pytest.mark.parametrize(
    ("cgroup", "files"),
    [
        ("0::/\n", {"memory.max": "max", "memory.current": "5"}),  # no limit
        ("0::/\n", {}),  # no memory controller in the group
        ("garbage\n", {"memory.max": "1", "memory.current": "0"}),  # unreadable: not this process's
    ],
    ids=["no-limit", "no-controller", "malformed"],
)
def test_no_limit_or_nothing_readable_leaves_the_machines_memory(tmp_path, cgroup, files):
    mount = tmp_path / "cg"
    _group(mount, files)
    proc = _fake_proc(tmp_path, cgroup, _v2_mount(mount))
    assert cgroup_room(proc) is None
    assert available_memory(proc) == 16 * GIB


def test_without_meminfo_the_cgroup_room_is_the_bound(tmp_path):
    mount = tmp_path / "cg"
    _group(mount, {"memory.max": str(2 * GIB), "memory.current": "0"})
    proc = _fake_proc(tmp_path, "0::/\n", _v2_mount(mount), meminfo_kib=None)
    assert available_memory(proc) == 2 * GIB
    assert available_memory(tmp_path / "nothing") is None


def _memory_cgroup(limit: int) -> tuple[Path, str] | None:
    """A new memory cgroup limited to ``limit`` bytes (v1 or v2) and its procs file, or None where
    this process may not make one."""
    name = f"chac-test-{uuid.uuid4().hex[:8]}"
    for folder, limit_file in (
        (Path("/sys/fs/cgroup/memory") / name, "memory.limit_in_bytes"),
        (Path("/sys/fs/cgroup") / name, "memory.max"),
    ):
        try:
            folder.mkdir()
        except OSError:
            continue
        try:
            (folder / limit_file).write_text(str(limit))
            return folder, str(folder / "cgroup.procs")
        except OSError:
            folder.rmdir()
    return None


@pytest.mark.slow
def test_a_training_that_needs_more_than_its_cgroup_allows_is_one_line_not_a_kill(tmp_path):
    made = _memory_cgroup(GIB)
    if made is None or not shutil.which("sh"):
        pytest.skip("cannot make a memory cgroup here")
    folder, procs = made
    try:
        # About 2 GiB of networks: without the cgroup's limit, the kernel's OOM killer ends it (137).
        chac = f"{sys.executable} -m chac.cli train --run-dir {tmp_path / 'run'} --hidden 6000,6000 --quiet"
        done = subprocess.run(
            ["sh", "-c", f'echo $$ > "{procs}" || exit 97; exec {chac}'],
            capture_output=True,
            text=True,
            timeout=300,
        )
    finally:
        for _ in range(50):  # the group empties once its process has been reaped
            try:
                folder.rmdir()
                break
            except OSError:
                os.sched_yield()
    if done.returncode == 97:
        pytest.skip("cannot move a process into the new memory cgroup")
    assert done.returncode == 2, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith(
        "chac train: error: this configuration needs about 2.2 GiB of memory (networks: 2.1 GiB)"
    )
    assert ", but 0." in last  # under the cgroup's 1 GiB, not the machine's memory

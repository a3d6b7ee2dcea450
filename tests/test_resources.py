"""The memory and the cores chac counts on: MemAvailable, or less where a memory cgroup (a
container's or a Slurm job's limit) leaves less room, so that a configuration that needs more is
one line, not the kernel's out-of-memory kill; the cores the process is pinned to, or fewer where
a CPU quota gives time for fewer, so that a sweep does not start a run per core of the host."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from chac.training.cgroups import cpu_quota, memory_room
from chac.training.resources import available_memory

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
    assert memory_room(proc) == 3 * GIB  # the job's limit; the step sets none, its cache not counted there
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
    assert memory_room(proc) == 2 * GIB  # 3 - 2 + 1 of reclaimable cache, under a's 6


def test_a_containers_own_group_as_the_mounts_root_is_found(tmp_path):
    mount = tmp_path / "cg"
    _group(mount, {"memory.max": str(2 * GIB), "memory.current": str(GIB)})
    proc = _fake_proc(tmp_path, "0::/docker/abc\n", _v2_mount(mount, root="/docker/abc"))
    assert memory_room(proc) == GIB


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
    assert memory_room(proc) == GIB + GIB // 4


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
    assert memory_room(proc) is None
    assert available_memory(proc) == 16 * GIB


def test_without_meminfo_the_cgroup_room_is_the_bound(tmp_path):
    mount = tmp_path / "cg"
    _group(mount, {"memory.max": str(2 * GIB), "memory.current": "0"})
    proc = _fake_proc(tmp_path, "0::/\n", _v2_mount(mount), meminfo_kib=None)
    assert available_memory(proc) == 2 * GIB
    assert available_memory(tmp_path / "nothing") is None


def _new_cgroup(v1: tuple[str, dict[str, str]], v2: dict[str, str]) -> tuple[Path, str] | None:
    """A new cgroup with the limits ``v1`` (its controller's folder and files) or ``v2`` (files),
    and its procs file, or None where this process may not make one."""
    name = f"chac-test-{uuid.uuid4().hex[:8]}"
    for folder, files in (
        (Path("/sys/fs/cgroup") / v1[0] / name, v1[1]),
        (Path("/sys/fs/cgroup") / name, v2),
    ):
        try:
            folder.mkdir()
        except OSError:
            continue
        try:
            for file, text in files.items():
                (folder / file).write_text(text)
            return folder, str(folder / "cgroup.procs")
        except OSError:
            folder.rmdir()
    return None


def _run_in(made: tuple[Path, str], command: str) -> subprocess.CompletedProcess[str]:
    """``command`` run by sh inside the new group, which is removed after; skipped where the
    process cannot join it."""
    folder, procs = made
    try:
        done = subprocess.run(
            ["sh", "-c", f'echo $$ > "{procs}" || exit 97; exec {command}'],
            capture_output=True,
            text=True,
            timeout=300,
        )
    finally:
        deadline = time.monotonic() + 10
        while True:  # the group empties once its process has been reaped
            try:
                folder.rmdir()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
    if done.returncode == 97:
        pytest.skip("cannot move a process into the new cgroup")
    return done


@pytest.mark.slow
def test_a_training_that_needs_more_than_its_cgroup_allows_is_one_line_not_a_kill(tmp_path):
    made = _new_cgroup(("memory", {"memory.limit_in_bytes": str(GIB)}), {"memory.max": str(GIB)})
    if made is None or not shutil.which("sh"):
        pytest.skip("cannot make a memory cgroup here")
    # About 2 GiB of networks: without the cgroup's limit, the kernel's OOM killer ends it (137).
    done = _run_in(
        made, f"{sys.executable} -m chac.cli train --run-dir {tmp_path / 'run'} --hidden 6000,6000 --quiet"
    )
    assert done.returncode == 2, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith(
        "chac train: error: this configuration needs about 2.2 GiB of memory (networks: 2.1 GiB)"
    )
    assert ", but 0." in last  # under the cgroup's 1 GiB, not the machine's memory


@pytest.mark.slow
def test_a_cpu_quota_of_one_core_gives_one_core(tmp_path):
    made = _new_cgroup(
        ("cpu", {"cpu.cfs_period_us": "100000", "cpu.cfs_quota_us": "100000"}), {"cpu.max": "100000 100000"}
    )
    if made is None or not shutil.which("sh"):
        pytest.skip("cannot make a cpu cgroup here")
    code = "from chac.training.devices import available_cores; print(available_cores())"
    done = _run_in(made, f"{sys.executable} -c '{code}'")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "1"


@pytest.mark.parametrize(
    ("cgroup", "mount_fs", "files", "cores"),
    [
        (
            "0::/a/b\n",
            "cgroup2 cgroup2 rw",
            {"a": {"cpu.max": "150000 100000"}, "a/b": {"cpu.max": "max 100000"}},
            2,
        ),
        (
            "0::/a/b\n",
            "cgroup2 cgroup2 rw",
            {"a": {"cpu.max": "400000 100000"}, "a/b": {"cpu.max": "50000 100000"}},
            1,
        ),
        ("0::/a\n", "cgroup2 cgroup2 rw", {"a": {"cpu.max": "max 100000"}}, None),
        ("0::/a/b/c\n", "cgroup2 cgroup2 rw", {"a": {"cpu.max": "200000 100000"}, "a/b/c": {}}, 2),
        (
            "3:cpu,cpuacct:/a\n0::/\n",
            "cgroup cgroup rw,cpu,cpuacct",
            {"a": {"cpu.cfs_quota_us": "250000", "cpu.cfs_period_us": "100000"}},
            3,
        ),
        (
            "3:cpu,cpuacct:/a\n",
            "cgroup cgroup rw,cpu,cpuacct",
            {"a": {"cpu.cfs_quota_us": "-1", "cpu.cfs_period_us": "100000"}},
            None,
        ),
    ],
    ids=["v2-parent", "v2-child", "v2-none", "v2-gap", "v1", "v1-none"],
)
def test_the_cpu_quota_is_the_tightest_over_the_groups_rounded_up(tmp_path, cgroup, mount_fs, files, cores):
    mount = tmp_path / "cg"
    _group(mount, {"cgroup.procs": ""})
    for folder, texts in files.items():
        _group(mount / folder, texts)
    proc = _fake_proc(tmp_path, cgroup, f"30 23 0:26 / {mount} rw - {mount_fs}\n")
    assert cpu_quota(proc) == cores


def test_active_file_cache_counts_half_as_room(tmp_path):
    mount = tmp_path / "cg"
    _group(mount, {"cgroup.procs": ""})
    stat = f"active_file {2 * GIB}\ninactive_file {GIB // 2}\n"
    _group(mount / "job", {"memory.max": str(4 * GIB), "memory.current": str(4 * GIB), "memory.stat": stat})
    proc = _fake_proc(tmp_path, "0::/job\n", _v2_mount(mount))
    assert memory_room(proc) == GIB // 2 + GIB  # a full group whose memory is mostly cache


def test_the_mount_that_shows_the_group_is_chosen(tmp_path):
    other, mount = tmp_path / "other", tmp_path / "cg space"
    _group(mount / "user" / "job", {"memory.max": str(GIB), "memory.current": "0"})
    _group(mount / "docker" / "abcdef", {"memory.max": str(2 * GIB), "memory.current": "0"})
    escaped = str(mount).replace(" ", "\\040")  # as the kernel writes a space in mountinfo
    mountinfo = (
        f"29 23 0:25 /other {other} rw - cgroup2 cgroup2 rw\n"  # a mount of another subtree first
        f"30 23 0:26 / {escaped} rw shared:9 master:2 - cgroup2  rw,nsdelegate\n"  # no source
    )
    proc = _fake_proc(tmp_path, "0::/user/job\n", mountinfo)
    assert memory_room(proc) == GIB
    # A mount whose root is /docker/abc does not show /docker/abcdef (a prefix, not a parent).
    proc = _fake_proc(
        tmp_path / "b", "0::/docker/abcdef\n", f"30 23 0:26 /docker/abc {mount} rw - cgroup2 c rw\n"
    )
    assert memory_room(proc) is None


@pytest.mark.parametrize(
    ("cgroup", "files"),
    [
        (b"0::/caf\xe9\n", {"caf\xe9": {"memory.max": b"1\xff", "cpu.max": b"\xfe 1"}}),
        (
            b"0::/a\n",
            {"a": {"memory.max": "\u00b2", "memory.stat": "inactive_file \u00b3\n", "cpu.max": "\u0662 1"}},
        ),
        (b"0::/a\n", {"a": {"memory.max": "9" * 5000, "cpu.max": f"{'9' * 400} 1"}}),
        (b"0::/a\x00b\n", {"a": {"memory.max": "1"}}),
        (b"0::/../x\n", {}),
        (b"0::/a\n", {"a": {"memory.max": "-5", "memory.current": "max", "cpu.max": "max"}}),
        (b"0::/a\n", {"a": {"memory.max": "DIR", "cpu.max": "FIFO"}}),  # a FIFO must not hang the read
    ],
    ids=["bytes", "unicode-digits", "huge", "nul", "dotdot", "odd-words", "dir-and-fifo"],
)
def test_odd_cgroup_files_never_raise(tmp_path, cgroup, files):
    mount = tmp_path / "cg"
    mount.mkdir()
    for folder, texts in files.items():
        (mount / folder).mkdir()
        for name, text in texts.items():
            path = mount / folder / name
            if text == "DIR":
                path.mkdir()
            elif text == "FIFO":
                os.mkfifo(path)
            else:
                path.write_bytes(text if isinstance(text, bytes) else text.encode())
    proc = _fake_proc(tmp_path, "", _v2_mount(mount))
    (proc / "self" / "cgroup").write_bytes(cgroup)
    for read in (memory_room, cpu_quota, available_memory):
        value = read(proc)
        assert value is None or isinstance(value, int)

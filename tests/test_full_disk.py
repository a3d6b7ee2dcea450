"""A full disk: one line and exit status 1 from train, eval --video, sweep and plot, with no empty
lock file, half-written video or figure left behind."""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import err_lines, tiny_args
from test_tooling import fake_run

from chac.cli import main
from chac.tools import evaluate
from chac.training import run_lock


def _no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_run_lock_that_cannot_be_written_is_one_line_and_leaves_no_lock(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(run_lock.os, "write", _no_space)
    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), "--quiet", *tiny_args()]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        err[-1] == f"chac train: error: cannot write the lock of run directory {run}: No space left on device"
    )
    assert not (run / ".lock").exists()


class _FullFile:
    def __init__(self, path, mode):
        self.path = Path(path)
        self.path.touch()  # the file is created, then its first write finds the disk full

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def write(self, data):
        _no_space()


def test_a_gif_to_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, monkeypatch):
    frames = [evaluate.np.zeros((8, 8, 3), dtype=evaluate.np.uint8)] * 3
    video = evaluate.VideoFile(tmp_path / "v.gif", fps=5, most_frames=len(frames))
    for frame in frames:
        video.append(frame)
    monkeypatch.setattr(evaluate, "open", _FullFile, raising=False)  # the disk fills while encoding
    with pytest.raises(evaluate.RunFault, match="cannot write video .*v.gif: No space left on device"):
        video.close()
    assert list(tmp_path.iterdir()) == []


@contextlib.contextmanager
def _small_tmpfs(mount: Path, room: int | None):
    """A 256 KiB tmpfs at ``mount`` with ``room`` bytes left (None: none), unmounted after; the
    test is skipped where it cannot be mounted."""
    mount.mkdir()
    if (
        shutil.which("mount") is None
        or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)], capture_output=True
        ).returncode
    ):
        pytest.skip("cannot mount a tmpfs here")
    try:
        fd = os.open(mount / "fill", os.O_WRONLY | os.O_CREAT)
        try:
            if room is None:
                while os.write(fd, b"\0" * 4096):
                    pass
            else:
                st = os.statvfs(mount)
                os.write(fd, b"\0" * (st.f_bavail * st.f_frsize - room))
        except OSError:
            pass  # full
        finally:
            os.close(fd)
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)


@pytest.fixture
def full_disk(tmp_path):
    """A 256 KiB tmpfs filled to the last byte (needs the rights to mount; skipped elsewhere)."""
    with _small_tmpfs(tmp_path / "full", room=None) as mount:
        yield mount


@pytest.mark.slow
@pytest.mark.parametrize("command", ["train", "sweep", "eval-gif", "eval-mp4"])
def test_commands_on_a_really_full_disk_are_one_line(tmp_path, full_disk, command):
    chac = [sys.executable, "-m", "chac.cli"]
    if command == "train":
        args = ["train", "--run-dir", str(full_disk / "run"), *tiny_args()]
    elif command == "sweep":
        args = ["sweep", "--sweep-dir", str(full_disk / "s"), "--eta", "1", "--seeds", "0", *tiny_args()]
    else:
        run = tmp_path / "run"  # trained on a disk with room, evaluated to the full one
        assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *tiny_args()]) == 0
        video = full_disk / f"v.{command.removeprefix('eval-')}"
        args = ["eval", str(run), "--episodes", "1", "--video", str(video)]
    done = subprocess.run([*chac, *args], capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr
    errors = [line for line in done.stderr.splitlines() if "error" in line.lower() or "Traceback" in line]
    assert len(errors) == 1 and "No space left on device" in errors[0], done.stderr
    assert "Traceback" not in done.stderr
    assert (
        not list(full_disk.rglob(".lock"))
        and not list(full_disk.glob("v.*"))
        and not list(full_disk.glob(".v*"))
        and not list(full_disk.rglob("train.log"))  # a sweep: no run started, no empty log left
    )


def test_eval_video_to_a_full_disk_is_one_line_before_any_episode(run_copy, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(evaluate, "open", _FullFile, raising=False)
    video = tmp_path / "out" / "v.gif"
    assert main(["eval", str(run_copy), "--episodes", "1", "--video", str(video)]) == 1
    assert err_lines(capsys) == [f"chac eval: error: cannot write video {video}: No space left on device"]
    assert list(video.parent.iterdir()) == []


@pytest.mark.slow
def test_an_mp4_that_fills_the_disk_while_recording_is_one_line_and_leaves_nothing(tmp_path):
    # 80 KiB of room passes the write probe; 2,600 frames of the point task take about 150 KiB.
    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *tiny_args()]) == 0
    with _small_tmpfs(tmp_path / "small", room=80 * 1024) as mount:
        video = mount / "v.mp4"
        args = ["eval", str(run), "--checkpoint", "latest", "--episodes", "100", "--video", str(video)]
        done = subprocess.run([sys.executable, "-m", "chac.cli", *args], capture_output=True, text=True)
        assert done.returncode == 1, done.stderr  # before: exit 0 and an .mp4 cut short, unplayable
        assert (
            done.stderr.splitlines()[-1]
            == f"chac eval: error: cannot write video {video}: No space left on device"
        )
        assert "Traceback" not in done.stderr
        assert sorted(p.name for p in mount.iterdir()) == ["fill"]


def test_a_disk_that_fills_while_recording_stops_the_episodes_there(run_copy, tmp_path, capsys, monkeypatch):
    calls = iter(range(10**6))
    monkeypatch.setattr(evaluate, "_free_bytes", lambda folder: 2**30 if next(calls) < 30 else 0)
    video = tmp_path / "out" / "v.mp4"
    assert main(["eval", str(run_copy), "--episodes", "3", "--video", str(video)]) == 1
    err = err_lines(capsys)
    assert err[-1] == f"chac eval: error: cannot write video {video}: No space left on device"
    assert not any(line.startswith("video: episode 3/3") for line in err)  # not rendered in vain
    assert list(video.parent.iterdir()) == []


def test_a_plot_to_a_full_disk_is_one_line_and_leaves_no_file(tmp_path, capsys, monkeypatch):
    from matplotlib.figure import Figure

    def full(self, path, **kwargs):
        Path(path).touch()
        _no_space()

    fake_run(tmp_path / "runs", "a", 1.0, 0, [0.1, 0.2])
    monkeypatch.setattr(Figure, "savefig", full)
    out = tmp_path / "out" / "c.pdf"
    assert main(["plot", str(tmp_path / "runs"), "--out", str(out)]) == 1
    assert capsys.readouterr().err.strip() == f"chac plot: error: cannot write {out}: No space left on device"
    assert list(out.parent.iterdir()) == []

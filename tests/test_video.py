"""`chac eval --video`'s files: an .mp4 streamed to ffmpeg, a GIF encoded at the end, odd targets
refused in one line before any episode, and no half-written video left on any failure."""

from __future__ import annotations

import os
import re
import time

import numpy as np
import pytest
from conftest import err_lines

from chac.cli import main
from chac.errors import RunFault
from chac.tools import evaluate


def _frames(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (32, 48, 3), dtype=np.uint8) for _ in range(n)]


def test_an_mp4_is_written_as_it_goes_and_holds_every_frame(tmp_path):
    import imageio.v3 as iio

    video = evaluate.VideoFile(tmp_path / "v.mp4", fps=10, most_frames=40)
    for frame in _frames(40):
        video.append(frame)
    assert video.frames == []  # none kept in memory
    assert video.close() == tmp_path / "v.mp4"
    assert iio.imread(tmp_path / "v.mp4").shape == (40, 32, 48, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]


def test_an_mp4_that_ffmpeg_leaves_unfinished_is_an_error_not_a_video(
    run_copy, tmp_path, capsys, monkeypatch
):
    monkeypatch.setattr(evaluate, "_frames_in", lambda video: None)  # as an .mp4 without its index
    video = tmp_path / "v.mp4"
    assert main(["eval", str(run_copy), "--episodes", "1", "--video", str(video)]) == 1
    err = err_lines(capsys)
    assert re.fullmatch(
        rf"chac eval: error: cannot write video {video}: ffmpeg wrote 0 of its \d+ frames", err[-1]
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_gif_that_would_not_fit_in_memory_is_refused_at_its_first_frame(
    run_copy, tmp_path, capsys, monkeypatch
):
    monkeypatch.setattr(evaluate, "available_memory", lambda: 2**20)
    video = tmp_path / "v.gif"
    assert main(["eval", str(run_copy), "--episodes", "2", "--video", str(video)]) == 2
    err = err_lines(capsys)
    assert re.fullmatch(
        r"chac eval: error: a GIF of up to [\d,]+ frames needs up to \d+\.\d GiB of memory and 0\.0 GiB "
        r"is available; record an \.mp4 \(written as it goes\) or fewer --episodes",
        err[-1],
    )
    assert not any(line.startswith("video: episode") for line in err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_relative_name_with_a_colon_is_a_file_not_an_ffmpeg_protocol(run_copy, tmp_path, monkeypatch):
    import imageio.v3 as iio

    monkeypatch.chdir(tmp_path)
    assert main(["eval", str(run_copy), "--episodes", "1", "--video", "a:b.mp4"]) == 0
    assert len(iio.imread(tmp_path / "a:b.mp4")) >= 2


def _dangling_link(place):
    os.symlink(place / "nowhere" / "v.mp4", place / "v.mp4")


def _looping_link(place):
    os.symlink(place / "v.mp4", place / "v.mp4")


def _fifo(place):
    os.mkfifo(place / "v.mp4")


def _under_a_file(place):
    (place / "file").write_text("x")


@pytest.mark.parametrize(
    ("make", "target", "reason"),
    [
        (_dangling_link, "v.mp4", "it is a symbolic link to nothing"),
        (_looping_link, "v.mp4", "it is a symbolic link to nothing"),
        (_fifo, "v.mp4", "it exists and is not a regular file"),  # an open would hang
        (_under_a_file, "file/v.mp4", "{place}/file is a file, not a folder"),
    ],
    ids=["dangling-link", "looping-link", "fifo", "under-a-file"],
)
def test_a_target_that_cannot_be_a_video_file_is_one_line_and_left_as_it_was(
    run_copy, tmp_path, capsys, make, target, reason
):
    place = tmp_path / "place"
    place.mkdir()
    make(place)
    before = sorted(os.listdir(place))
    assert main(["eval", str(run_copy), "--episodes", "1", "--video", str(place / target)]) == 2
    reason = reason.format(place=place)
    assert err_lines(capsys) == [f"chac eval: error: cannot write video {place / target}: {reason}"]
    assert sorted(os.listdir(place)) == before  # the user's link or FIFO is still there


def test_a_gif_faster_than_its_frame_delays_allow_is_refused(run_copy, tmp_path, capsys):
    assert main(["eval", str(run_copy), "--video", str(tmp_path / "v.gif"), "--fps", "60"]) == 2
    assert err_lines(capsys) == [
        "chac eval: error: a GIF plays at most 50 fps, got --fps 60; record an .mp4 for more"
    ]
    assert (
        main(["eval", str(run_copy), "--episodes", "1", "--video", str(tmp_path / "v.mp4"), "--fps", "60"])
        == 0
    )


def test_an_ffmpeg_that_cannot_start_is_one_line(run_copy, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", str(tmp_path / "no-ffmpeg"))
    video = tmp_path / "v.mp4"
    assert main(["eval", str(run_copy), "--episodes", "1", "--video", str(video)]) == 1
    assert err_lines(capsys)[-1] == (
        f"chac eval: error: cannot write video {video}: cannot start ffmpeg (No such file or directory)"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_discarded_mp4_stops_ffmpeg_at_once_and_leaves_nothing(tmp_path, monkeypatch):
    import imageio_ffmpeg

    slow = tmp_path / "slow-ffmpeg"  # ffmpeg that takes 30 s to end after its input closes
    slow.write_text(f'#!/bin/sh\n"{imageio_ffmpeg.get_ffmpeg_exe()}" "$@"\nsleep 30\n')
    slow.chmod(0o755)
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", str(slow))
    video = evaluate.VideoFile(tmp_path / "out" / "v.mp4", fps=10)
    for frame in _frames(5):
        video.append(frame)
    started = time.perf_counter()
    video.discard()  # what an interrupted recording does: killed, not waited for
    assert time.perf_counter() - started < 10
    assert list((tmp_path / "out").iterdir()) == []


def test_a_file_system_that_cannot_say_its_free_space_still_records(tmp_path, monkeypatch):
    def no_statvfs(path):
        raise OSError(38, "Function not implemented")

    monkeypatch.setattr(evaluate.os, "statvfs", no_statvfs)
    video = evaluate.VideoFile(tmp_path / "v.mp4", fps=10)
    for frame in _frames(5):
        video.append(frame)
    assert video.close().is_file()


def test_an_error_without_a_message_is_named_by_its_type(tmp_path):
    video = evaluate.VideoFile(tmp_path / "v.gif", fps=10)
    fault = video._fault(MemoryError())
    assert isinstance(fault, RunFault)
    assert str(fault) == f"cannot write video {tmp_path / 'v.gif'}: MemoryError"


def test_a_read_only_folder_is_one_line(run_copy, tmp_path, capsys, monkeypatch):
    def read_only(*args, **kwargs):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(evaluate, "open", read_only, raising=False)
    monkeypatch.setattr(evaluate.Path, "unlink", read_only)  # the cleanup fails the same way
    video = tmp_path / "v.mp4"
    assert main(["eval", str(run_copy), "--episodes", "1", "--video", str(video)]) == 2
    assert err_lines(capsys) == [f"chac eval: error: cannot write video {video}: Read-only file system"]


def test_the_temporary_file_of_a_killed_recording_is_removed_by_the_next(run_copy, tmp_path):
    dead, alive, other = ".v.tmp-999999999.mp4", f".v.tmp-{os.getppid()}.mp4", ".w.tmp-999999999.mp4"
    for name in (dead, alive, other):
        (tmp_path / name).write_bytes(b"half a video")
    assert main(["eval", str(run_copy), "--episodes", "1", "--video", str(tmp_path / "v.mp4")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([alive, other, "run", "v.mp4"])

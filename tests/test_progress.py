"""What a run shows while it works: the epoch line in words and units (each level's detail only
with --verbose), and `chac eval --video`'s progress with the time left."""

from __future__ import annotations

import math
import re

import pytest
from conftest import tiny_args

from chac.cli import main
from chac.training.progress import epoch_line, epoch_report, eta_seconds, format_duration, seconds_per_epoch


def rows(*wall_times: float, success: float = 0.5) -> list[dict[str, float]]:
    """Progress rows of epochs 1.. that ended at these cumulative wall times."""
    return [
        {
            "epoch": i + 1,
            "episodes": 20 * (i + 1),
            "test/success": success,
            "train/success": 0.25,
            "wall_time": t,
        }
        for i, t in enumerate(wall_times)
    ]


@pytest.mark.parametrize(
    ("seconds", "text"),
    [(0, "0 s"), (12.4, "12 s"), (59.4, "59 s"), (59.6, "1 min"), (360, "6 min"), (3725, "1 h 02 min")],
)
def test_a_duration_reads_in_units(seconds, text):
    assert format_duration(seconds) == text


def test_durations_that_are_not_known_are_a_dash():
    assert format_duration(math.nan) == format_duration(-1) == "-"


def test_the_epoch_line_is_words_and_units():
    line = epoch_line(rows(10.0, 22.0, 37.0), epochs=30)
    # 12.3 s per epoch over the three, 27 epochs left: 333 s.
    assert line == "epoch 3/30  test success 0.50  train success 0.25  episodes 60  12.3 s/epoch  ETA 6 min"
    assert "ETA" not in epoch_line(rows(10.0, 22.0), epochs=2)  # the last epoch: nothing left
    assert "test success -" in epoch_line(rows(10.0, success=math.nan), epochs=3)  # no test episodes
    assert "2.5 min/epoch" in epoch_line(rows(150.0), epochs=3)


def test_the_pace_is_that_of_the_recent_epochs():
    # The first epochs are fast (pre-training, no updates): the ETA follows the last five.
    history = rows(1.0, 2.0, 102.0, 202.0, 302.0, 402.0, 502.0)
    assert seconds_per_epoch(history) == pytest.approx(100.0)
    assert eta_seconds(history, epochs=10) == pytest.approx(300.0)


def test_each_levels_detail_only_when_verbose():
    from chac.training.metrics import EpochStats, epoch_row

    row = epoch_row(1, 10, 500, 2.0, 2, EpochStats())
    assert epoch_report([row], 5, 2) == epoch_line([row], 5)
    lines = epoch_report([row], 5, 2, verbose=True).splitlines()
    assert len(lines) == 3 and lines[1].startswith("  level 0  reached - of 0 subgoals")
    assert lines[2].startswith("  level 1  mean Q")


@pytest.mark.slow
def test_train_prints_the_readable_line_and_the_detail_with_verbose(tmp_path, capsys):
    args = ["train", *tiny_args(epochs=2, eta=0.5)]
    assert main([*args, "--run-dir", str(tmp_path / "plain")]) == 0
    out = capsys.readouterr().out
    assert re.search(
        r"^epoch 1/2  test success \S+  train success \S+  episodes 3  \S+ s/epoch  ETA ", out, re.M
    )
    assert re.search(r"^epoch 2/2 .* s/epoch$", out, re.M) and "level 0" not in out
    assert main([*args, "--run-dir", str(tmp_path / "verbose"), "--verbose"]) == 0
    out = capsys.readouterr().out
    assert re.search(
        r"^epoch 1/2 .*\n  level 0  reached \S+ of \d+ subgoals .*curiosity .*\n  level 1  ", out, re.M
    )
    # --verbose may be given to a resumed run, as --quiet may.
    assert main(["train", "--resume", str(tmp_path / "plain"), "--epochs", "3", "--verbose"]) == 0
    assert re.search(r"^epoch 3/3 .*\n  level 0  ", capsys.readouterr().out, re.M)


class FakeClock:
    """time.perf_counter that moves one second a call."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        self.now += 1.0
        return self.now


def test_video_progress_says_frames_and_time_left(monkeypatch, capsys):
    import chac.tools.evaluate as evaluate

    monkeypatch.setattr(evaluate.time, "perf_counter", FakeClock())
    monkeypatch.setattr(evaluate, "VIDEO_PROGRESS_EVERY", 0.0)
    progress = evaluate.VideoProgress(episodes=2, max_frames=10)  # clock 1
    for _ in range(3):
        progress.frame()  # clock 2, 3, 4: 1 s per frame
    progress.episode_done(True, 2)  # clock 5, then 6
    progress.frame()  # clock 7: 4 frames in 6 s
    progress.episode_done(False, 9)
    out, err = capsys.readouterr()
    assert out == ""  # progress goes to stderr: stdout holds the result alone
    lines = err.splitlines()
    # After frame 3 of episode 1: 7 more frames at most in it and 10 in the next, at 1 s each.
    assert lines[2] == "video: episode 1/2, frame 3 of at most 10, 1.00 s per frame, at most 17 s left"
    assert (
        lines[3]
        == "video: episode 1/2 reached the goal in 2 steps (3 frames); 3 frames in 4 s, about 4 s left"
    )
    assert lines[4] == "video: episode 2/2, frame 1 of at most 10, 1.50 s per frame, at most 14 s left"
    assert lines[5].startswith("video: episode 2/2 missed the goal in 9 steps (1 frames); 4 frames in")
    assert "left" not in lines[5]


@pytest.mark.slow
def test_eval_video_prints_progress_with_time_left(tmp_path, capsys, monkeypatch):
    import chac.tools.evaluate as evaluate

    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), "--quiet", *tiny_args(epochs=1)]) == 0
    monkeypatch.setattr(evaluate, "VIDEO_PROGRESS_EVERY", 0.0)  # a line per frame
    capsys.readouterr()
    assert main(["eval", str(run), "--episodes", "2", "--video", str(tmp_path / "v.gif")]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("best policy (epoch 1): success rate") and "video:" in out  # the result alone
    lines = err.splitlines()
    assert re.fullmatch(
        r"video: episode 1/2, frame 1 of at most 26, \d+\.\d\d s per frame, at most .+ left", lines[0]
    )
    assert any(
        re.fullmatch(r"video: episode 1/2 (reached|missed) the goal .*, about .+ left", line)
        for line in lines
    )
    assert re.fullmatch(r"video: encoding \d+ frames to .*v\.gif", lines[-1])

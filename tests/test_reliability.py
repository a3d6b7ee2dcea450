"""Interrupts and non-finite numbers: the run stops cleanly and nothing is lost."""

from __future__ import annotations

import contextlib
import csv
import errno
import faulthandler
import fcntl
import io
import os
import pty
import random
import re
import signal
import struct
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import as_from_a_terminal, run_main, tiny_args

import chac
from chac.algorithm import losses
from chac.cli import main
from chac.envs.point_four_rooms import PointFourRoomsEnv
from chac.training import checkpoint
from chac.training.stop_signals import dump_stacks_on_sigusr1, outlive_the_terminal
from chac.training.trainer import Trainer

TINY = tiny_args(train_episodes=8, hidden="16,16", forward_model_hidden=16)


def rows(run: Path) -> list[dict[str, str]]:
    with open(run / "progress.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in csv.DictReader(f)]


def _training_past_its_first_checkpoint(
    run: Path, *args: str, stderr: Any = subprocess.PIPE
) -> subprocess.Popen:
    """``chac train --run-dir run ARGS`` in a subprocess, returned once epoch 1 is checkpointed."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "chac.cli", "train", "--run-dir", str(run), *args],
        stdout=subprocess.PIPE,
        stderr=stderr,
        text=True,
        preexec_fn=as_from_a_terminal,  # SIGHUP is one of the signals sent to it
    )
    deadline = time.time() + 120
    while not (run / "checkpoints" / "latest.pt").exists():  # epoch 1 finished: now mid-run
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.05)
    return proc


@pytest.mark.slow
def test_ctrl_c_saves_a_checkpoint_and_resume_continues_exactly(tmp_path):
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert main(["train", "--run-dir", str(whole), "--epochs", "4", "--quiet", *TINY]) == 0
    proc = _training_past_its_first_checkpoint(cut, "--epochs", "4", *TINY)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert f"chac train --resume {cut}" in err and "Traceback" not in err
    assert main(["train", "--resume", str(cut), "--quiet"]) == 0
    assert rows(cut) == rows(whole)


@pytest.mark.slow
def test_sigterm_is_handled_like_ctrl_c(tmp_path):
    cut = tmp_path / "cut"
    proc = subprocess.Popen(
        [sys.executable, "-m", "chac.cli", "train", "--run-dir", str(cut), "--epochs", "50", *TINY],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    while not (cut / "progress.csv").exists():
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "--resume" in err
    state = checkpoint.load(cut / "checkpoints" / "latest.pt")
    assert state["partial_epoch"] is not None or state["epoch"] >= 1


ONE = tiny_args(train_episodes=1, hidden="16,16", forward_model_hidden=16, pretrain_episodes=0)
"""A run whose epochs have one training episode each: every episode is an epoch's last."""


@pytest.fixture(scope="module")
def twelve_epochs_of_one(tmp_path_factory) -> list[dict[str, str]]:
    """The rows of an uninterrupted 12-epoch ONE run, which each stopped and resumed run must give."""
    whole = tmp_path_factory.mktemp("whole") / "run"
    assert main(["train", "--run-dir", str(whole), "--epochs", "12", "--quiet", *ONE]) == 0
    return rows(whole)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_stop_is_honoured_with_one_training_episode_per_epoch(tmp_path, sig, twelve_epochs_of_one):
    # With one training episode per epoch every episode is an epoch's last: the stop must still
    # end the run at the next boundary, not 200 epochs later, and resume exactly.
    cut = tmp_path / "cut"
    proc = _training_past_its_first_checkpoint(cut, "--epochs", "200", *ONE)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    state = checkpoint.load(cut / "checkpoints" / "latest.pt")
    assert state["epoch"] < 12
    assert main(["train", "--resume", str(cut), "--epochs", "12", "--quiet"]) == 0
    assert rows(cut) == twelve_epochs_of_one


@pytest.mark.parametrize("epochs, interrupted", [(2, True), (1, False)])
def test_a_stop_during_the_test_episodes_waits_for_them(tmp_path, capfd, monkeypatch, epochs, interrupted):
    """A SIGTERM during epoch 1's test episodes lets them end. Before the last epoch the run then
    stops with that epoch's checkpoint (130); in the last epoch the run is finished (0), and says so."""
    run_tests = Trainer.test_episodes

    def signalled_tests(self, epoch, n):
        signal.raise_signal(signal.SIGTERM)
        return run_tests(self, epoch, n)

    monkeypatch.setattr(Trainer, "test_episodes", signalled_tests)
    run = tmp_path / "run"
    code = main(["train", "--run-dir", str(run), "--epochs", str(epochs), "--quiet", *tiny_args()])
    err = capfd.readouterr().err.strip().splitlines()
    assert (code, len(rows(run))) == (130 if interrupted else 0, 1), err
    assert (run / "finished.json").exists() is not interrupted
    assert err[0].startswith("chac: stopping after this episode") and len(err) == 2, err
    assert ("--resume" in err[1]) is interrupted and ("finished before the stop" in err[1]) is not interrupted


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(signal, "SIGUSR1"), reason="POSIX")
def test_sigusr1_prints_the_stacks_and_the_run_goes_on(tmp_path):
    """How to see where a run that seems stuck is: kill -USR1 PID."""
    proc = _training_past_its_first_checkpoint(tmp_path / "run", "--epochs", "200", *ONE)
    proc.send_signal(signal.SIGUSR1)
    time.sleep(1.0)
    assert proc.poll() is None  # not ended by the signal
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "most recent call first" in err and "chac/training/trainer.py" in err, err[-2000:]


@pytest.mark.skipif(not hasattr(signal, "SIGUSR1"), reason="POSIX")
def test_the_sigusr1_dump_runs_in_the_main_thread_then_calls_on(capfd):
    """The dump is a Python-level handler, not faulthandler's C-level one: that one reads the other
    threads' frames inside the signal, without the GIL, and can crash (python/cpython#116008)."""
    asked = []
    previous = signal.getsignal(signal.SIGUSR1)
    try:
        dump_stacks_on_sigusr1(then=lambda: asked.append(threading.current_thread()))
        assert callable(signal.getsignal(signal.SIGUSR1))
        assert faulthandler.unregister(signal.SIGUSR1) is False  # no C-level registration left
        signal.raise_signal(signal.SIGUSR1)
    finally:
        signal.signal(signal.SIGUSR1, previous)
    err = capfd.readouterr().err
    assert "most recent call first" in err and "test_the_sigusr1_dump_runs_in_the_main_thread" in err, err
    assert asked == [threading.main_thread()]


@pytest.mark.skipif(not hasattr(signal, "SIGUSR1"), reason="POSIX")
def test_off_the_main_thread_the_sigusr1_dump_falls_back_to_faulthandler():
    """The Python API called from a thread cannot set a Python-level handler: faulthandler's own
    dump is kept there, since SIGUSR1's default would end the process."""
    previous = signal.getsignal(signal.SIGUSR1)
    worker = threading.Thread(target=dump_stacks_on_sigusr1)
    worker.start()
    worker.join()
    assert faulthandler.unregister(signal.SIGUSR1) is True  # it was registered
    assert signal.getsignal(signal.SIGUSR1) == previous  # and no Python-level handler was set


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(signal, "SIGUSR1"), reason="POSIX")
def test_a_storm_of_sigusr1_does_not_crash_a_run_with_update_threads(tmp_path):
    """With faulthandler's C-level dump, 300 to 500 signals a few ms apart crashed such a run
    (SIGSEGV) in 3 of 8 tries on a 2-core machine, and this test failed in 2 of 3: it catches that
    fault only some of the time."""
    args = ("--epochs", "500", "--update-threads", "2", *ONE)
    with open(tmp_path / "stderr", "w") as stderr:  # a pipe nobody reads would fill and block the run
        proc = _training_past_its_first_checkpoint(tmp_path / "run", *args, stderr=stderr)
    rng = random.Random(0)
    for _ in range(400):
        if proc.poll() is not None:
            break
        proc.send_signal(signal.SIGUSR1)
        time.sleep(rng.uniform(0.001, 0.01))
    time.sleep(0.5)
    alive = proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    err = (tmp_path / "stderr").read_text()
    assert alive and proc.returncode == 130, (proc.returncode, err[-2000:])
    assert "most recent call first" in err, err[-2000:]


API_SCRIPT = """
import sys
import chac
from chac.errors import TrainingInterrupted

model = chac.CHAC(run_dir=sys.argv[1], train_episodes=8, test_episodes=2, pretrain_episodes=1,
                  min_buffer=10, updates=2, batch_size=16, time_scales=(5, 5), hidden=(16, 16),
                  forward_model_hidden=(16,))
try:
    model.learn(total_episodes=1600)
except TrainingInterrupted:
    sys.exit(130)
"""
"""A script of a user of the Python API, run in a terminal: it prints what the trainer prints."""


@pytest.mark.slow
@pytest.mark.parametrize("how", ["chac train", "Python API"])
def test_a_closed_terminal_stops_the_run_like_sigterm(tmp_path, how):
    """A dropped ssh session: the run's controlling terminal hangs up, the kernel sends SIGHUP, and
    every later write to the terminal fails (EIO). The run must still save the episodes of the
    epoch in progress and stop as on SIGTERM, not die on a progress line or its last message."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))  # tqdm draws nothing at 0x0
    cut = tmp_path / "cut"
    command = (
        ["-m", "chac.cli", "train", "--run-dir", str(cut), "--epochs", "200", *TINY]
        if how == "chac train"
        else ["-c", API_SCRIPT, str(cut)]
    )
    proc = subprocess.Popen(
        [sys.executable, *command],
        stdin=slave,
        stdout=slave,
        stderr=slave,
        start_new_session=True,  # a session of its own, whose controlling terminal is the pty
        preexec_fn=lambda: (as_from_a_terminal(), fcntl.ioctl(0, termios.TIOCSCTTY, 0)),
        # tqdm redraws at most every 0.1 s, and on an idle machine a whole tiny epoch takes that
        # long: a redraw per episode makes "past its first episode" show on every machine.
        env={**os.environ, "TQDM_MININTERVAL": "0"},
    )
    os.close(slave)
    os.set_blocking(master, False)
    shown = b""
    deadline = time.time() + 120
    # The terminal shows the progress bar of epoch 2 or later past its first episode: work to save.
    while not re.search(rb"epoch (?:[2-9]|\d\d+)/\d+: [^\r\n]*\| *[1-9]\d*/", shown):
        assert time.time() < deadline and proc.poll() is None, shown[-500:]
        with contextlib.suppress(BlockingIOError, OSError):
            shown = (shown + os.read(master, 65536))[-65536:]
        time.sleep(0.01)
    os.close(master)  # the terminal is gone: the kernel sends the SIGHUP
    assert proc.wait(timeout=120) == 130
    state = checkpoint.load(cut / "checkpoints" / "latest.pt")
    assert state["partial_epoch"] is not None or state["epoch"] >= 2  # epoch 2's episodes were kept
    assert main(["train", "--resume", str(cut), "--epochs", str(state["epoch"] + 1), "--quiet"]) == 0


class HungUpTerminal(io.StringIO):
    """A terminal after a hangup: still a terminal to isatty, but every write fails with EIO."""

    def isatty(self) -> bool:
        return True

    def write(self, text: str) -> int:
        raise OSError(errno.EIO, "Input/output error")

    def flush(self) -> None:
        raise OSError(errno.EIO, "Input/output error")


class HungUpBytes(io.BytesIO):
    def write(self, data: bytes) -> int:
        raise OSError(errno.EIO, "Input/output error")


def test_bytes_written_to_a_hung_up_terminal_are_dropped_too(monkeypatch):
    """Code that writes bytes to ``sys.stdout.buffer`` meets the same dead terminal."""
    terminal = HungUpTerminal()
    terminal.buffer = HungUpBytes()
    monkeypatch.setattr(sys, "stdout", terminal)
    with outlive_the_terminal():
        assert sys.stdout.buffer.write(b"epoch 3") == 7
        sys.stdout.buffer.flush()
        assert sys.stdout.write("epoch 3") == 7
    assert sys.stdout is terminal


def test_the_python_api_trains_on_through_a_hung_up_terminal(tmp_path, monkeypatch):
    """Its progress lines and bars are dropped, not raised (a user's own prints are theirs)."""
    monkeypatch.setattr(sys, "stdout", HungUpTerminal())
    monkeypatch.setattr(sys, "stderr", HungUpTerminal())
    model = chac.CHAC(
        run_dir=str(tmp_path / "run"),
        train_episodes=3,
        test_episodes=2,
        pretrain_episodes=1,
        min_buffer=10,
        updates=2,
        batch_size=16,
        time_scales=(5, 5),
    )
    model.learn(total_episodes=6)
    assert len(rows(tmp_path / "run")) == 2


@pytest.mark.slow
def test_an_ignored_sighup_leaves_the_run_going(tmp_path):
    """``nohup chac train``: whoever ran it asked for the run to outlive the terminal."""
    run = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "chac.cli", "train", "--run-dir", str(run), "--epochs", "3", "--quiet", *TINY],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN),
    )
    deadline = time.time() + 120
    while not (run / "progress.csv").exists():
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert len(rows(run)) == 3


class NaNAfterSteps(PointFourRoomsEnv):
    """Returns a NaN observation from its 300th step on."""

    steps = 0

    def step(self, action):
        obs, r, term, trunc, info = super().step(action)
        NaNAfterSteps.steps += 1
        if NaNAfterSteps.steps >= 300:
            obs["observation"] = np.full(2, np.nan)
        return obs, r, term, trunc, info


def test_a_nan_observation_stops_training_and_keeps_the_last_checkpoint(tmp_path, capsys):
    if "chac-test/NaNPoint-v0" not in gym.registry:
        gym.register("chac-test/NaNPoint-v0", entry_point=NaNAfterSteps)
    NaNAfterSteps.steps = 0
    run = tmp_path / "run"
    code = main(
        ["train", "--env", "chac-test/NaNPoint-v0", "--run-dir", str(run), "--epochs", "50", "--quiet", *TINY]
    )
    assert code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "non-finite observation at step" in err[0]
    state = checkpoint.load(run / "checkpoints" / "latest.pt")  # the last good epoch, intact
    assert state["epoch"] >= 1 and len(rows(run)) == state["epoch"]


class NaNAtReset(PointFourRoomsEnv):
    """Returns a NaN in one key of the observation of its 3rd reset."""

    key = "desired_goal"
    resets = 0

    def reset(self, **kwargs):
        obs, info = super().reset(**kwargs)
        NaNAtReset.resets += 1
        if NaNAtReset.resets >= 3:
            obs[NaNAtReset.key] = np.full(2, np.inf if NaNAtReset.key == "achieved_goal" else np.nan)
        return obs, info


@pytest.mark.parametrize("key", ["desired_goal", "achieved_goal", "observation"])
def test_a_nan_in_any_key_at_reset_is_one_line(tmp_path, capsys, key):
    if "chac-test/NaNReset-v0" not in gym.registry:
        gym.register("chac-test/NaNReset-v0", entry_point=NaNAtReset)
    NaNAtReset.resets, NaNAtReset.key = 0, key
    run = str(tmp_path / "r")
    code = main(["train", "--env", "chac-test/NaNReset-v0", "--run-dir", run, "--quiet", *TINY])
    assert code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"non-finite {key} at reset" in err[0]


def test_a_nan_loss_stops_training(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(losses, "critic_loss", lambda q, target: (q * torch.tensor(float("nan"))).mean())
    code = main(["train", "--run-dir", str(tmp_path / "run"), "--epochs", "2", "--quiet", *TINY])
    assert code == 1
    err = capsys.readouterr().err
    assert "non-finite" in err and "critic loss" in err and "Traceback" not in err


def test_an_unwritable_run_directory_is_a_clear_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    code, err = run_main(["train", "--run-dir", str(blocker / "run"), *TINY], capsys)
    assert code == 2 and "cannot write run directory" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("damage", ["truncate", "garbage"])
def test_resume_from_a_damaged_checkpoint_is_one_line(tmp_path, capsys, damage):
    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *TINY]) == 0
    latest = run / "checkpoints" / "latest.pt"
    data = latest.read_bytes()
    latest.write_bytes(data[: len(data) // 2] if damage == "truncate" else b"garbage" * 100)
    code, err = run_main(["train", "--resume", str(run)], capsys)
    assert code == 2 and "corrupt or truncated" in err, err
    assert len(err.strip().splitlines()) == 1


def test_resume_with_a_changed_config_names_the_difference(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *TINY]) == 0
    config = run / "config.toml"
    config.write_text(config.read_text().replace("hidden = [\n    16,\n    16,\n]", "hidden = [\n    32,\n]"))
    code, err = run_main(["train", "--resume", str(run)], capsys)
    assert code == 2 and "hidden" in err, err


@pytest.mark.parametrize(("edit", "key"), [("seed = 0", "seed"), ("batch_size = 16", "batch_size")])
def test_resume_refuses_a_hand_edited_seed_or_batch_size(tmp_path, capsys, edit, key):
    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *TINY]) == 0
    config = run / "config.toml"
    text = config.read_text()
    assert edit in text
    config.write_text(text.replace(edit, edit.split("=")[0] + "= 7"))
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--epochs", "2", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"made with {key} = " in err[0] and "config.toml has 7" in err[0]


def _train_proc(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "chac.cli", "train", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.slow
def test_two_trainers_started_together_on_one_run_directory(tmp_path):
    run = tmp_path / "run"
    args = ["--run-dir", str(run), "--epochs", "3", "--quiet", *TINY]
    first, second = _train_proc(*args), _train_proc(*args)
    results = [(p.wait(timeout=300), p.stderr.read()) for p in (first, second)]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    refused = next(err for code, err in results if code == 2)
    assert len(refused.strip().splitlines()) == 1 and "Traceback" not in refused
    assert "in use by another chac process (PID" in refused or "already holds a run" in refused
    assert len(rows(run)) == 3  # the winner's rows, not interleaved


@pytest.mark.slow
def test_resume_while_the_run_is_training_is_refused(tmp_path):
    run = tmp_path / "run"
    proc = _training_past_its_first_checkpoint(run, "--epochs", "200", "--quiet", *TINY)
    resume = subprocess.run(
        [sys.executable, "-m", "chac.cli", "train", "--resume", str(run)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=120)
    assert resume.returncode == 2
    assert f"in use by another chac process (PID {proc.pid})" in resume.stderr
    assert len(resume.stderr.strip().splitlines()) == 1


def test_a_full_disk_is_one_line_and_exit_1_and_the_checkpoint_stays(tmp_path, capsys, monkeypatch):
    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *TINY]) == 0
    good = (run / "checkpoints" / "latest.pt").read_bytes()

    def full(*args, **kwargs):  # what torch.save raises when the disk fills up mid-write
        raise RuntimeError("[enforce fail at inline_container.cc] PytorchStreamWriter failed writing file")

    monkeypatch.setattr(torch, "save", full)
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--epochs", "2", "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write checkpoint" in err[0] and "previous one is intact" in err[0]
    assert (run / "checkpoints" / "latest.pt").read_bytes() == good
    assert not list((run / "checkpoints").glob(".*.tmp-*"))


def test_a_full_disk_for_progress_csv_is_one_line(tmp_path, capsys, monkeypatch):
    from chac.training.metrics import MetricsWriter

    def full(self, row):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(MetricsWriter, "_write_csv", full)
    assert main(["train", "--run-dir", str(tmp_path / "run"), "--epochs", "1", "--quiet", *TINY]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0]


@pytest.mark.parametrize(
    "field",
    ["config = 5", "history rows missing keys", "replay cursor 1e9", "levels = None", "state = list"],
)
def test_a_well_formed_checkpoint_with_wrong_fields_is_one_line(tmp_path, capsys, field):
    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *TINY]) == 0
    latest = run / "checkpoints" / "latest.pt"
    state = checkpoint.load(latest)
    if field == "config = 5":
        state["config"] = 5
    elif field == "history rows missing keys":
        state["history"] = [{"epoch": 1}]
    elif field == "replay cursor 1e9":
        state["levels"][0]["buffer"]["cursor"] = 10**9
    elif field == "levels = None":
        state["levels"] = None
    else:
        state = [1, 2, 3]
    checkpoint.save_atomic(state, latest)  # checksummed: the fields, not the header, are wrong
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--epochs", "2", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "checkpoint" in err[0] and "Traceback" not in err[0]


def test_a_run_whose_rows_predate_a_column_resumes_with_that_cell_empty(tmp_path):
    """A checkpoint written before ``subgoals_given`` and ``subgoals_reached_at_start`` existed:
    its rows keep empty cells, the resumed epochs fill them."""
    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *TINY]) == 0
    latest = run / "checkpoints" / "latest.pt"
    state = checkpoint.load(latest)
    new_columns = ("level0/subgoals_given", "level0/subgoals_reached_at_start")
    for row in state["history"]:
        for col in new_columns:
            del row[col]
    checkpoint.save_atomic(state, latest)
    assert main(["train", "--resume", str(run), "--epochs", "2"]) == 0
    with open(run / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    assert [rows[0][col] for col in new_columns] == ["", ""]
    assert int(rows[1]["level0/subgoals_given"]) > 0
    assert 0 <= float(rows[1]["level0/subgoals_reached_at_start"]) <= 1


def test_a_config_that_leaves_out_the_envs_preset_is_refused():
    """TrainConfig(env=X) alone would train X with the point task's schedule (the preset skipped)."""
    from chac.config import TrainConfig, check_preset_applied, resolve
    from chac.errors import ConfigError

    with pytest.raises(ConfigError, match="leaves out the env's preset"):
        Trainer(TrainConfig(env="chac/UR5Reacher-v1"))  # its preset: 3 levels x 10
    check_preset_applied(TrainConfig(env="chac/AntFourRooms-v0"))  # its preset is chac's defaults
    with pytest.raises(ConfigError, match="leaves out the env's preset"):
        check_preset_applied(TrainConfig())  # the default env has a preset too
    check_preset_applied(resolve({}, {"env": "chac/AntFourRooms-v0"})[0])  # as chac train builds it
    check_preset_applied(TrainConfig(env="chac/AntFourRooms-v0", levels=2, time_scales=(5, 5)))  # chosen
    check_preset_applied(TrainConfig(env="Pendulum-v1"))  # no preset: nothing to leave out


def _damage(run: Path, how: str) -> None:
    if how == "progress.csv deleted":
        (run / "progress.csv").unlink()
    elif how == "progress.csv not text":
        (run / "checkpoints" / "latest.pt").unlink()
        (run / "checkpoints" / "best.pt").unlink()
        (run / "progress.csv").write_bytes(bytes(range(128, 256)) * 3)
    else:  # latest.pt deleted to save disk
        (run / "checkpoints" / "latest.pt").unlink()


@pytest.mark.parametrize("how", ["progress.csv deleted", "progress.csv not text", "latest.pt deleted"])
def test_a_new_run_refuses_a_directory_that_holds_part_of_a_run(tmp_path, capsys, how):
    """Whatever is left of a run that finished an epoch (rows, or a checkpoint) is not overwritten."""
    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *TINY]) == 0
    _damage(run, how)
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file() and not p.name.startswith(".")}
    capsys.readouterr()
    assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *TINY]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "already holds a run" in err and "--resume" in err, err
    assert {p: p.read_bytes() for p in before} == before


def _nan_floats(obj):
    """The same structure with every float tensor filled with NaN."""
    if isinstance(obj, torch.Tensor):
        return torch.full_like(obj, float("nan")) if obj.is_floating_point() else obj
    if isinstance(obj, dict):
        return {k: _nan_floats(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_nan_floats(v) for v in obj)
    return obj


LOADED_DAMAGE = {
    "levels of numbers": ("best", lambda s: {**s, "levels": [1, 2]}),
    "levels of lists": ("best", lambda s: {**s, "levels": [[1], [2]]}),
    "a negative epoch": ("best", lambda s: {**s, "epoch": -5}),
    "NaN weights (eval)": ("best", lambda s: {**s, "levels": _nan_floats(s["levels"])}),
    "NaN weights (resume)": ("latest", lambda s: {**s, "levels": _nan_floats(s["levels"])}),
    "a malformed partial epoch": ("latest", lambda s: {**s, "partial_epoch": {"epoch": 3, "bogus": 1}}),
}


@pytest.mark.parametrize("damage", list(LOADED_DAMAGE))
def test_a_checkpoint_that_loads_but_is_wrong_inside_gets_one_line(tmp_path, capsys, damage):
    """eval and --resume of a checkpoint whose fields or weights chac never writes: one line, exit 2."""
    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), "--epochs", "2", "--quiet", *TINY]) == 0
    which, edit = LOADED_DAMAGE[damage]
    path = run / "checkpoints" / f"{which}.pt"
    checkpoint.save_atomic(edit(checkpoint.load(path)), path)
    capsys.readouterr()
    command = (
        ["eval", str(run), "--episodes", "1"]
        if which == "best"
        else ["train", "--resume", str(run), "--epochs", "3", "--quiet"]
    )
    assert main(command) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "checkpoint" in err and "Traceback" not in err, err

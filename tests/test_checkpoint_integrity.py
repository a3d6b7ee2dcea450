"""Checkpoints carry the SHA-256 of their payload: one changed byte is refused, never resumed from.
So are a stripped checksum header, impossible counters, a file beyond the size bound, a FIFO, and
(by eval) a config.toml that differs from the checkpoint's."""

from __future__ import annotations

import io
import os
import warnings

import pytest
import torch
from conftest import err_lines, tiny_args

from chac import CHAC
from chac.cli import main
from chac.config import ConfigError
from chac.training import checkpoint
from chac.training.checkpoint import CheckpointError


def _flip_middle_byte(path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))


def test_a_flipped_byte_anywhere_in_the_payload_is_refused(tmp_path):
    path = tmp_path / "c.pt"
    state = {**checkpoint.header({"env": "x"}), "replay": torch.arange(1000.0)}
    checkpoint.save_atomic(state, path)
    assert torch.equal(checkpoint.load(path)["replay"], state["replay"])
    size = path.stat().st_size
    for offset in (checkpoint._HEADER + 1, size // 2, size - 1):
        data = bytearray(path.read_bytes())
        data[offset] ^= 0x80
        damaged = tmp_path / f"d{offset}.pt"
        damaged.write_bytes(bytes(data))
        with pytest.raises(CheckpointError, match=f"{damaged}.*checksum does not match"):
            checkpoint.load(damaged)


def test_a_checkpoint_from_before_checksums_still_loads_with_a_warning(tmp_path, capsys):
    path = tmp_path / "old.pt"
    old = {**checkpoint.header({}), "format_version": checkpoint.UNCHECKED_FORMAT, "x": torch.ones(3)}
    torch.save(old, path)  # the layout chac wrote before checksums: format 1, no header
    assert torch.equal(checkpoint.load(path)["x"], torch.ones(3))
    err = capsys.readouterr().err.strip().splitlines()
    why = "has the layout from before checksums (format 1): read unchecked"
    assert err == [f"chac: warning: checkpoint {path} {why}"]


def test_a_pickled_checkpoint_is_refused_without_torchs_warning(tmp_path):
    path = tmp_path / "evil.pt"
    buffer = io.BytesIO()
    torch.save({"format_version": 1, "thing": object()}, buffer)
    path.write_bytes(buffer.getvalue())
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning fails the test
        with pytest.raises(CheckpointError, match="corrupt or truncated"):
            checkpoint.load(path)


def test_resume_eval_and_load_refuse_a_flipped_byte_in_one_line(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *tiny_args()]) == 0
    capsys.readouterr()
    latest, best = run / "checkpoints" / "latest.pt", run / "checkpoints" / "best.pt"
    _flip_middle_byte(latest)
    assert main(["train", "--resume", str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(latest) in err[0] and "checksum" in err[0]
    with pytest.raises(CheckpointError, match="checksum"):
        CHAC.load(latest)
    _flip_middle_byte(best)
    assert main(["eval", str(run), "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(best) in err[0] and "checksum" in err[0]


_KILLED_WHILE_WRITING_BEST = """
import os, sys
from chac.training import checkpoint
from chac.cli import main

real = checkpoint.save_atomic

def save_atomic(state, path):
    if path.name == checkpoint.BEST:
        os._exit(137)  # as SIGKILL while best.pt is being written: nothing after it runs
    real(state, path)

checkpoint.save_atomic = save_atomic
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
def test_a_kill_while_best_pt_is_written_leaves_a_resume_that_writes_it(tmp_path, capsys):
    import subprocess
    import sys

    args = ["--epochs", "2", "--quiet", "--seed", "3", *tiny_args()]
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert main(["train", "--run-dir", str(whole), *args]) == 0
    done = subprocess.run(
        [sys.executable, "-c", _KILLED_WHILE_WRITING_BEST, "train", "--run-dir", str(killed), *args],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 137
    assert main(["train", "--resume", str(killed)]) == 0
    expected = checkpoint.load(whole / "checkpoints" / checkpoint.BEST)
    got = checkpoint.load(killed / "checkpoints" / checkpoint.BEST)
    assert got["epoch"] == expected["epoch"]
    for mine, theirs in zip(got["levels"], expected["levels"], strict=True):
        for name in ("actor", "critic"):
            for key, tensor in theirs[name].items():
                assert torch.equal(mine[name][key], tensor), (name, key)
    assert main(["eval", str(killed), "--episodes", "1"]) == 0


@pytest.mark.slow
def test_a_kill_while_writing_latest_pt_of_epoch_1_restarts_cleanly(tmp_path, capsys):
    """Killed after best.pt of epoch 1 and before its latest.pt: only best.pt is there, and the
    same run starts again, by --resume or by the same command, rather than being refused."""
    args = ["--epochs", "1", "--quiet", *tiny_args()]
    for how in ("--resume", "the same command"):
        run = tmp_path / how
        assert main(["train", "--run-dir", str(run), *args]) == 0
        (run / "checkpoints" / "latest.pt").unlink()
        (run / "finished.json").unlink()
        progress = run / "progress.csv"
        progress.write_text(progress.read_text().splitlines()[0] + "\n")
        again = (
            ["train", "--resume", str(run)] if how == "--resume" else ["train", "--run-dir", str(run), *args]
        )
        assert main(again) == 0, capsys.readouterr().err
        assert (run / "finished.json").is_file() and (run / "checkpoints" / "latest.pt").is_file()


# --- checkpoints ----------------------------------------------------------------------------------
def test_a_stripped_checksum_header_is_refused_with_or_without_a_flipped_byte(run_copy, capsys):
    latest, best = run_copy / "checkpoints" / "latest.pt", run_copy / "checkpoints" / "best.pt"
    for path in (latest, best):
        path.write_bytes(path.read_bytes()[checkpoint._HEADER :])  # the payload alone
    _flip_middle_byte(latest)
    assert main(["train", "--resume", str(run_copy), "--epochs", "2", "--quiet"]) == 2
    err = err_lines(capsys)
    assert len(err) == 1 and str(latest) in err[0] and "lost its checksum header" in err[0], err
    assert main(["eval", str(run_copy), "--episodes", "1"]) == 2  # best.pt: stripped, not flipped
    err = err_lines(capsys)
    assert len(err) == 1 and str(best) in err[0] and "lost its checksum header" in err[0], err
    with pytest.raises(CheckpointError, match="lost its checksum header"):
        CHAC.load(best)


IMPOSSIBLE = {
    "episodes = -5": ("latest", {"episodes": -5}, "episodes (-5, not a count)"),
    "env steps below episodes": ("latest", {"env_steps": 1}, "env_steps (1, fewer than"),
    "fewer epochs than rows": ("latest", {"epoch": 0}, "epoch (0, but 1 history rows)"),
    "a negative time": ("latest", {"elapsed": -1.0}, "elapsed time (-1.0 s)"),
    "a best score of 7.5": ("latest", {"best_test_success": 7.5}, "best_test_success (7.5)"),
    "episodes a float": ("latest", {"episodes": 3.5}, "episodes (3.5, not a count)"),
    "best.pt's score of -1": ("best", {"test_success": -1.0}, "test_success (-1.0)"),
}


@pytest.mark.parametrize("case", list(IMPOSSIBLE))
def test_impossible_counters_are_refused_in_one_line_naming_the_file(run_copy, capsys, case):
    which, change, what = IMPOSSIBLE[case]
    path = run_copy / "checkpoints" / f"{which}.pt"
    checkpoint.save_atomic({**checkpoint.load(path), **change}, path)  # checksummed: only the value is wrong
    command = (
        ["train", "--resume", str(run_copy), "--epochs", "2", "--quiet"]
        if which == "latest"
        else ["eval", str(run_copy), "--episodes", "1"]
    )
    assert main(command) == 2
    err = err_lines(capsys)
    assert len(err) == 1 and f"checkpoint {path} holds an impossible {what}" in err[0], err
    with pytest.raises(CheckpointError, match="holds an impossible"):
        CHAC.load(path)


def test_a_checkpoint_beyond_the_size_bound_is_refused_before_a_byte_is_read(run_copy, capsys, monkeypatch):
    latest = run_copy / "checkpoints" / "latest.pt"
    size = latest.stat().st_size
    monkeypatch.setattr(checkpoint, "available_memory", lambda: size)  # the bound: half of it

    def never(*args, **kwargs):
        raise AssertionError("the checkpoint was read")

    monkeypatch.setattr(checkpoint, "read_bytes", never)
    monkeypatch.setattr(torch, "load", never)
    assert main(["train", "--resume", str(run_copy), "--epochs", "2", "--quiet"]) == 2
    err = err_lines(capsys)
    assert err == [
        f"chac train: error: checkpoint {latest} is {size:,} bytes, more than chac reads here "
        f"({size // 2:,} bytes: half the memory available now)"
    ]


def test_a_huge_sparse_checkpoint_is_one_line_at_once(run_copy, capsys):
    best = run_copy / "checkpoints" / "best.pt"
    with open(best, "r+b") as f:
        try:
            f.truncate(2**42)  # 4 TiB of holes after its real bytes
        except OSError:
            pytest.skip("this file system holds no sparse file of 4 TiB")
    assert main(["eval", str(run_copy), "--episodes", "1"]) == 2
    err = err_lines(capsys)
    assert len(err) == 1 and f"checkpoint {best} is {2**42:,} bytes, more than chac reads" in err[0]


def test_a_fifo_checkpoint_is_called_one_not_missing(run_copy, capsys):
    best = run_copy / "checkpoints" / "best.pt"
    best.unlink()
    os.mkfifo(best)
    assert main(["eval", str(run_copy), "--episodes", "1"]) == 2  # at once, never blocked on the FIFO
    assert err_lines(capsys) == [f"chac eval: error: checkpoint {best} is not a regular file"]
    with pytest.raises(CheckpointError, match="is not a regular file"):
        CHAC.load(best)
    with pytest.raises(CheckpointError, match="no checkpoint at"):
        CHAC.load(run_copy / "checkpoints" / "none.pt")


# --- eval -----------------------------------------------------------------------------------------
def test_eval_refuses_a_config_toml_that_differs_from_the_checkpoint(run_copy, capsys):
    config = run_copy / "config.toml"
    config.write_text(config.read_text().replace("seed = 0", "seed = 5"))
    assert main(["eval", str(run_copy), "--episodes", "1"]) == 2
    err = err_lines(capsys)
    assert len(err) == 1 and "was made with seed = 0" in err[0] and "config.toml has 5" in err[0], err


def test_checkpoint_errors_are_config_errors_for_the_api():
    from chac.training.checkpoint import CheckpointError

    assert issubclass(CheckpointError, ConfigError) and issubclass(CheckpointError, ValueError)

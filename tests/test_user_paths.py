"""User paths and names: run and sweep directories do not mix, user paths are read safely, and
lists and names with empty items or control characters are refused in one line."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from conftest import tiny_args

from chac.cli import main


def test_a_run_dir_that_is_neither_empty_nor_a_run_is_refused(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    (sweep / "chac-X__hac__0").mkdir(parents=True)  # what a sweep directory holds
    assert main(["train", "--run-dir", str(sweep), *tiny_args()]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (
        f"chac train: error: run directory {sweep} is neither empty nor a chac run (it holds "
        "chac-X__hac__0); give --run-dir a new or empty directory"
    )
    assert sorted(os.listdir(sweep)) == ["chac-X__hac__0"]  # nothing written, no .lock
    assert main(["train", "--run-dir", "/", *tiny_args()]) == 2
    assert "run directory / is neither empty nor a chac run" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["fifo", "/dev/zero", "directory"])
def test_a_fifo_or_device_as_config_is_one_line(tmp_path, capsys, kind):
    path = {"fifo": tmp_path / "fifo", "/dev/zero": "/dev/zero", "directory": tmp_path}[kind]
    if kind == "fifo":
        os.mkfifo(path)
    assert main(["train", "--config", str(path)]) == 2  # at once: no read that waits for ever
    assert capsys.readouterr().err.strip() == f"chac train: error: config file {path} is not a regular file"


def test_a_config_file_over_the_size_limit_is_one_line(tmp_path, capsys, monkeypatch):
    from chac import userfiles

    monkeypatch.setattr(userfiles, "TEXT_LIMIT", 100)
    monkeypatch.setattr(userfiles.read_text, "__defaults__", (100, "utf-8"))
    big = tmp_path / "big.toml"
    big.write_text("# padding\n" * 20)
    assert main(["train", "--config", str(big)]) == 2
    assert "is 200 bytes, more than chac reads (100)" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["sweep", "--eta", "1,,0.5", "--seeds", "0"], "--eta has an empty item, got '1,,0.5'"),
        (["train", "--exp-name", "a\nb"], "--exp-name must be a plain name"),
        (["sweep", "--eta", "1", "--seeds", "0", "--exp-name", "x\ty"], "--exp-name must be a plain name"),
    ],
)
def test_lists_with_an_empty_item_and_names_with_control_characters_are_refused(
    tmp_path, capsys, args, message
):
    assert main([*args, *(["--sweep-dir", str(tmp_path / "s")] if args[0] == "sweep" else [])]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "s").exists()


def test_a_sweep_dir_that_is_a_run_or_not_a_sweeps_is_refused(run_copy, capsys):
    for where in (run_copy, Path("/")):
        assert main(["sweep", "--sweep-dir", str(where), "--eta", "1", "--seeds", "0", *tiny_args()]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"--sweep-dir {where} is neither empty nor a sweep's" in err[0]
    assert not list(run_copy.glob("chac-*"))


def test_resume_refuses_a_progress_csv_that_is_a_fifo_or_a_link(run_copy, capsys):
    progress = run_copy / "progress.csv"
    saved = progress.read_text()
    progress.unlink()
    progress.symlink_to("/dev/null")
    assert main(["train", "--resume", str(run_copy), "--epochs", "2"]) == 2
    assert "progress.csv is not a regular file" in capsys.readouterr().err
    progress.unlink()
    progress.write_text(saved)


def test_a_config_nested_thousands_deep_is_one_line(tmp_path, capsys):
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    assert main(["train", "--config", str(deep), "--show-config"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"chac train: error: config file {deep} nests its values too deeply to be a chac config"
    )

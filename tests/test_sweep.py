"""Sweeps over eta x seeds: local processes and Ray; a second invocation skips finished runs."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import tiny_args

from chac.config import ConfigError
from chac.sweep import parse_etas, parse_seeds

TINY = tiny_args()


def sweep(sweep_dir: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "chac.cli",
            "sweep",
            "--sweep-dir",
            str(sweep_dir),
            "--workers",
            "2",
            *TINY,
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )


def epochs_of(run: Path) -> list[str]:
    with open(run / "progress.csv") as f:
        return [row["epoch"] for row in csv.DictReader(f)]


def test_parse_grid():
    assert parse_seeds("0-3") == [0, 1, 2, 3]
    assert parse_seeds("5,1,1") == [1, 5]
    assert parse_etas("1,0.75,0.5") == [1.0, 0.75, 0.5]
    for bad in ("a", "3-1", "", "-2"):
        with pytest.raises(ConfigError):
            parse_seeds(bad)
    with pytest.raises(ConfigError):
        parse_etas("1,2")


def test_local_sweep_runs_the_grid_skips_finished_and_resumes_interrupted(tmp_path):
    out = sweep(tmp_path, "--eta", "1,0.5", "--seeds", "0-1", "--epochs", "1")
    assert out.returncode == 0, out.stderr
    runs = sorted(p.name for p in tmp_path.iterdir())
    assert runs == [
        "chac-PointFourRooms-v0__chac-eta0.5__0",
        "chac-PointFourRooms-v0__chac-eta0.5__1",
        "chac-PointFourRooms-v0__hac__0",
        "chac-PointFourRooms-v0__hac__1",
    ]
    assert out.stdout.count("     ran  ") == 4
    again = sweep(tmp_path, "--eta", "1,0.5", "--seeds", "0-1", "--epochs", "1")
    assert again.returncode == 0 and again.stdout.count("skipped") == 4
    # More epochs: every run is resumed from its checkpoint rather than started again.
    longer = sweep(tmp_path, "--eta", "1,0.5", "--seeds", "0-1", "--epochs", "2")
    assert longer.returncode == 0 and longer.stdout.count("resumed") == 4, longer.stdout
    for run in tmp_path.iterdir():
        assert epochs_of(run) == ["1", "2"]


def test_a_run_that_never_finished_an_epoch_starts_again(tmp_path):
    stale = tmp_path / "chac-PointFourRooms-v0__hac__0"
    stale.mkdir()
    (stale / "progress.csv").write_text("epoch\n")
    out = sweep(tmp_path, "--eta", "1", "--seeds", "0", "--epochs", "1")
    assert out.returncode == 0, out.stderr
    assert epochs_of(stale) == ["1"]


def test_ray_sweep_on_local_ray(tmp_path):
    pytest.importorskip("ray")
    out = sweep(tmp_path, "--eta", "1,0.5", "--seeds", "0", "--epochs", "1", "--backend", "ray")
    assert out.returncode == 0, out.stderr[-2000:]
    runs = sorted(p.name for p in tmp_path.iterdir() if p.name != "ray_results")
    assert runs == ["chac-PointFourRooms-v0__chac-eta0.5__0", "chac-PointFourRooms-v0__hac__0"]
    for run in runs:
        assert epochs_of(tmp_path / run) == ["1"]
    again = sweep(tmp_path, "--eta", "1,0.5", "--seeds", "0", "--epochs", "1", "--backend", "ray")
    assert again.returncode == 0 and again.stdout.count("skipped") == 2
    report = subprocess.run(
        [sys.executable, "-m", "chac.cli", "report", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert report.returncode == 0 and "eta=0.5" in report.stdout and "eta=1" in report.stdout


def test_bad_sweep_input_is_one_line(tmp_path):
    for args in (["--seeds", "x"], ["--eta", "2"], ["--workers", "0"], ["--env", "Nope-v0"]):
        out = sweep(tmp_path / "s", *args)
        assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr

"""What report and plot count: a run whose progress.csv holds a success rate outside [0, 1] or
inf, whose config.toml is not a run's, or that is unfinished is skipped in one line naming it and
why; eta 1 is called HAC and a band stays within the metric's range; the walk over the given
directories enters each once and never /proc, /sys or /dev."""

from __future__ import annotations

import contextlib
import errno
import os
from pathlib import Path

import pytest
from conftest import err_lines
from test_tooling import fake_run

from chac.cli import main
from chac.tools.plotting import plot_curves
from chac.tools.results import find_runs, group_runs


@pytest.mark.parametrize("bad", ["7.5", "inf", "-0.5", "-inf"])
def test_a_success_rate_that_is_no_fraction_is_skipped_in_one_line(tmp_path, capsys, bad):
    fake_run(tmp_path, "good", 1.0, 0, [0.1, 0.2])
    fake_run(tmp_path, "bad", 1.0, 1, [0.1, float(bad)])
    assert main(["report", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    why = f"test/success of epoch 2 is {float(bad):g}, not a fraction in [0, 1]"
    assert err.strip() == f"chac: skipping {tmp_path / 'bad'}: {why}"
    assert " 1  0.200" in out  # the good run alone


def test_a_config_of_random_bytes_is_skipped_and_no_run_left_is_an_error(tmp_path, capsys):
    bad = fake_run(tmp_path, "bad", 1.0, 0, [0.1])
    (bad / "config.toml").write_bytes(os.urandom(300))
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith(f"chac: skipping {bad}: its config.toml is not a chac run's")
    assert (
        err[1] == "chac report: error: no run left to show: every run directory given was skipped (see above)"
    )
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "c.png")]) == 2


def test_a_fifo_for_progress_csv_is_one_line_not_a_hang(tmp_path, capsys):
    run = fake_run(tmp_path, "r", 1.0, 0, [0.1])
    (run / "progress.csv").unlink()
    os.mkfifo(run / "progress.csv")
    assert main(["report", str(run)]) == 2  # at once: a FIFO is no progress.csv to read
    assert capsys.readouterr().err.strip() == f"chac report: error: no runs (progress.csv) in {run}"


@pytest.mark.parametrize(
    ("epochs", "why"), [("1,2,2", "epoch 2 after epoch 2"), ("1,3,2", "epoch 2 after epoch 3")]
)
def test_repeated_or_backward_epochs_are_skipped_in_one_line(tmp_path, capsys, epochs, why):
    """A red-team finding: two progress.csv files joined by hand were reported, the last row as final."""
    fake_run(tmp_path, "good", 1.0, 0, [0.1, 0.2, 0.3])
    bad = fake_run(tmp_path, "bad", 1.0, 1, [0.1, 0.2, 0.9])
    rows = (bad / "progress.csv").read_text().splitlines()
    numbered = [rows[0]] + [
        f"{e},{row.split(',', 1)[1]}" for e, row in zip(epochs.split(","), rows[1:], strict=True)
    ]
    (bad / "progress.csv").write_text("\n".join(numbered) + "\n")
    assert main(["report", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    assert err.strip() == f"chac: skipping {bad}: its progress.csv has {why} (epochs must rise)"
    assert " 1  0.300" in out  # the good run alone


# --- report and plot: unfinished runs -------------------------------------------------------------
def _sweep_with_unfinished(root: Path) -> tuple[Path, Path]:
    for seed in range(3):
        fake_run(root, f"h{seed}", 1.0, seed, [0.1, 0.2, 0.3])
        fake_run(root, f"c{seed}", 0.5, seed, [0.3, 0.5, 0.7])
    short = fake_run(root, "c3", 0.5, 3, [0.0, 0.0, 0.0], finished=False)  # 3 of 9 epochs
    unmarked = fake_run(root, "c4", 0.5, 4, [0.0, 0.0, 0.0])
    (unmarked / "finished.json").unlink()  # all its epochs, but killed before finished.json
    return short, unmarked


def test_report_leaves_unfinished_runs_out_in_one_line_each(tmp_path, capsys):
    short, unmarked = _sweep_with_unfinished(tmp_path)
    assert main(["report", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    assert err.strip().splitlines() == [
        f"chac: leaving out {short}: 3 of 9 epochs, unfinished (--include-unfinished counts it)",
        f"chac: leaving out {unmarked}: 3 of 3 epochs, no valid finished.json, unfinished "
        "(--include-unfinished counts it)",
    ]
    chac = next(line for line in out.splitlines() if line.startswith("CHAC (eta 0.5)"))
    assert chac.split()[3:5] == ["3", "0.700"]  # runs, mean: the two unfinished zeros left out
    assert main(["report", str(tmp_path), "--include-unfinished"]) == 0
    out, err = capsys.readouterr()
    assert f"chac: counting {short} at its last epoch: 3 of 9 epochs, unfinished" in err.splitlines()
    chac = next(line for line in out.splitlines() if line.startswith("CHAC (eta 0.5)"))
    assert chac.split()[3:5] == ["5", "0.420"] and chac.endswith("(2 unfinished, at their last epoch)")


def test_the_verdict_and_plot_leave_unfinished_runs_out_too(tmp_path, capsys):
    _sweep_with_unfinished(tmp_path)
    assert main(["report", str(tmp_path), "--verdict"]) == 0
    row = [c.strip() for c in capsys.readouterr().out.strip().splitlines()[-1].strip("|").split("|")]
    assert row[1:4] == ["CHAC (eta 0.5)", "3, 3", "0.30, 0.30"] and row[5] == "0.70, 0.70"
    figure = tmp_path.parent / "c.png"
    assert main(["plot", str(tmp_path), "--out", str(figure)]) == 0
    assert "2 run(s)" not in capsys.readouterr().out  # 6 finished runs drawn
    groups = group_runs(find_runs([tmp_path], unfinished="mark"))
    labels = [line.get_label() for line in plot_curves(groups).axes[0].lines]
    assert labels == ["HAC (eta 1), 3 seeds", "CHAC (eta 0.5), 5 seeds (2 unfinished)"]


def test_only_unfinished_runs_is_one_line_naming_the_option(tmp_path, capsys):
    run = fake_run(tmp_path, "r", 1.0, 0, [0.1], finished=False)
    assert main(["report", str(tmp_path)]) == 2
    assert err_lines(capsys) == [
        f"chac: leaving out {run}: 1 of 9 epochs, unfinished (--include-unfinished counts it)",
        "chac report: error: no finished run to show: the 1 run(s) found are unfinished (see above); "
        "--include-unfinished counts them at their last epoch",
    ]
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "c.png"), "--include-unfinished"]) == 0


# --- report and plot: labels and the band ---------------------------------------------------------
def test_report_and_plot_call_eta_1_hac_and_the_band_stays_within_0_and_1(tmp_path, capsys):
    fake_run(tmp_path, "h0", 1.0, 0, [0.0, 1.0])
    fake_run(tmp_path, "h1", 1.0, 1, [1.0, 0.0])
    fake_run(tmp_path, "c0", 0.25, 0, [0.9, 1.0])
    fake_run(tmp_path, "c1", 0.25, 1, [0.1, 1.0])
    assert main(["report", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split("  ")[0] for line in out[1:3]] == ["HAC (eta 1)", "CHAC (eta 0.25)"]
    assert out[-1].startswith("CHAC (eta 0.25)")  # its difference from HAC, the baseline by default
    ax = plot_curves(group_runs(find_runs([tmp_path]))).axes[0]
    for band in ax.collections:  # mean 0.5 +- 0.71 would reach -0.21 and 1.21
        ys = band.get_paths()[0].vertices[:, 1]
        assert ys.min() >= 0.0 and ys.max() <= 1.0
    hac = ax.collections[0].get_paths()[0].vertices[:, 1]
    assert hac.min() == 0.0 and hac.max() == 1.0


# --- report: what it walks ------------------------------------------------------------------------
def test_report_survives_a_directory_that_vanishes_while_it_walks(tmp_path, capsys, monkeypatch):
    fake_run(tmp_path, "a", 1.0, 0, [0.5])
    (tmp_path / "gone" / "deeper").mkdir(parents=True)
    real = os.scandir

    def scandir(path="."):
        if Path(path).name == "gone":  # a /proc/<pid> whose process just ended
            raise FileNotFoundError(errno.ENOENT, "No such file or directory", str(path))
        return real(path)

    monkeypatch.setattr(os, "scandir", scandir)
    assert main(["report", str(tmp_path)]) == 0
    assert "HAC" not in capsys.readouterr().err


def test_report_of_the_root_never_walks_into_proc_sys_or_dev(tmp_path, capsys, monkeypatch):
    real = os.scandir
    walked = []

    @contextlib.contextmanager
    def only_system_dirs(path):  # "/" as if it held nothing but /proc, /sys and /dev
        with real(path) as entries:
            yield iter([e for e in entries if e.name in ("proc", "sys", "dev")])

    def scandir(path="."):
        resolved = os.path.realpath(path)
        if resolved == "/":
            return only_system_dirs(path)
        walked.append(resolved)
        assert not resolved.startswith(("/proc", "/sys", "/dev")), f"walked into {resolved}"
        return real(path)

    monkeypatch.setattr(os, "scandir", scandir)
    assert main(["report", "/"]) == 2
    assert err_lines(capsys) == ["chac report: error: no runs (progress.csv) in /"]
    assert walked == []


def test_report_follows_a_link_to_a_run_once_and_ends_a_symlink_loop(tmp_path, capsys):
    fake_run(tmp_path / "elsewhere", "a", 1.0, 0, [0.5])
    sweep = tmp_path / "sweep"
    fake_run(sweep, "b", 1.0, 1, [0.7])
    (sweep / "a").symlink_to(tmp_path / "elsewhere" / "a")
    (sweep / "loop").symlink_to(sweep)
    (sweep / "b" / "up").symlink_to(tmp_path)
    runs = find_runs([sweep])
    assert sorted(r.path.name for r in runs) == ["a", "b"]
    assert main(["report", str(sweep)]) == 0
    assert " 2  0.600" in capsys.readouterr().out


def test_report_skips_a_run_whose_config_holds_an_impossible_value(tmp_path, capsys):
    from test_tooling import fake_run

    fake_run(tmp_path, "good", 1.0, 0, [0.1])
    bad = fake_run(tmp_path, "bad", 0.5, 1, [0.1])
    (bad / "config.toml").write_text('chac_version = "0"\n[train]\nenv = "E"\neta = "half"\nseed = 1\n')
    assert main(["report", str(tmp_path)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"chac: skipping {bad}: its config.toml holds no valid")

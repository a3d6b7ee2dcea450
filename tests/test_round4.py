"""Reliability, round 4: what round 3 left open. Unfinished runs in report and plot, HAC's label and
a band within the metric's range, checkpoints (a stripped checksum header, impossible counters, a
size bound, a FIFO), eval's config check and its video on a full disk, the sweep's size check
before any worker, a report that walks only what it should, and predict's and save's arguments."""

from __future__ import annotations

import contextlib
import errno
import os
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import tiny_args
from test_tooling import fake_run

from chac import CHAC
from chac.cli import main
from chac.config import ConfigError
from chac.tools import evaluate
from chac.tools.plotting import plot_curves
from chac.tools.results import find_runs, group_runs
from chac.training import checkpoint
from chac.training.checkpoint import CheckpointError


def _err_lines(capsys) -> list[str]:
    return capsys.readouterr().err.strip().splitlines()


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
    assert _err_lines(capsys) == [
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
    assert _err_lines(capsys) == ["chac report: error: no runs (progress.csv) in /"]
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


# --- checkpoints ----------------------------------------------------------------------------------
def _flip_middle_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))


def test_a_stripped_checksum_header_is_refused_with_or_without_a_flipped_byte(run_copy, capsys):
    latest, best = run_copy / "checkpoints" / "latest.pt", run_copy / "checkpoints" / "best.pt"
    for path in (latest, best):
        path.write_bytes(path.read_bytes()[checkpoint._HEADER :])  # the payload alone
    _flip_middle_byte(latest)
    assert main(["train", "--resume", str(run_copy), "--epochs", "2", "--quiet"]) == 2
    err = _err_lines(capsys)
    assert len(err) == 1 and str(latest) in err[0] and "lost its checksum header" in err[0], err
    assert main(["eval", str(run_copy), "--episodes", "1"]) == 2  # best.pt: stripped, not flipped
    err = _err_lines(capsys)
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
    err = _err_lines(capsys)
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
    err = _err_lines(capsys)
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
    err = _err_lines(capsys)
    assert len(err) == 1 and f"checkpoint {best} is {2**42:,} bytes, more than chac reads" in err[0]


def test_a_fifo_checkpoint_is_called_one_not_missing(run_copy, capsys):
    best = run_copy / "checkpoints" / "best.pt"
    best.unlink()
    os.mkfifo(best)
    assert main(["eval", str(run_copy), "--episodes", "1"]) == 2  # at once, never blocked on the FIFO
    assert _err_lines(capsys) == [f"chac eval: error: checkpoint {best} is not a regular file"]
    with pytest.raises(CheckpointError, match="is not a regular file"):
        CHAC.load(best)
    with pytest.raises(CheckpointError, match="no checkpoint at"):
        CHAC.load(run_copy / "checkpoints" / "none.pt")


# --- eval -----------------------------------------------------------------------------------------
def test_eval_refuses_a_config_toml_that_differs_from_the_checkpoint(run_copy, capsys):
    config = run_copy / "config.toml"
    config.write_text(config.read_text().replace("seed = 0", "seed = 5"))
    assert main(["eval", str(run_copy), "--episodes", "1"]) == 2
    err = _err_lines(capsys)
    assert len(err) == 1 and "was made with seed = 0" in err[0] and "config.toml has 5" in err[0], err


class _FullFile:
    """A file on a full disk: created, then its first write fails."""

    def __init__(self, path, mode="r", *args, **kwargs):
        self.path = Path(path)
        self.path.touch()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def write(self, data):
        raise OSError(errno.ENOSPC, "No space left on device")


def test_eval_video_to_a_full_disk_is_one_line_before_any_episode(run_copy, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(evaluate, "open", _FullFile, raising=False)
    video = tmp_path / "out" / "v.gif"
    assert main(["eval", str(run_copy), "--episodes", "1", "--video", str(video)]) == 1
    assert _err_lines(capsys) == [f"chac eval: error: cannot write video {video}: No space left on device"]
    assert list(video.parent.iterdir()) == []


# --- sweep ----------------------------------------------------------------------------------------
def test_a_sweep_refuses_a_network_too_large_before_any_worker(tmp_path, capsys, monkeypatch):
    from chac.tools import sweep

    def no_workers(*args, **kwargs):
        raise AssertionError("a worker was started")

    monkeypatch.setattr(sweep, "run_local", no_workers)
    sweep_dir = tmp_path / "s"
    args = ["sweep", "--sweep-dir", str(sweep_dir), "--eta", "1,0.5", "--seeds", "0", "--workers", "1"]
    assert main([*args, *tiny_args(), "--hidden", "200000,200000", "--epochs", "1"]) == 2
    err = _err_lines(capsys)
    assert len(err) == 1 and err[0].startswith("chac sweep: error: ") and "of memory" in err[0], err
    assert "--hidden" in err[0] and not sweep_dir.exists()


# --- the Python API -------------------------------------------------------------------------------
def _model(tmp_path: Path) -> CHAC:
    return CHAC(eta=0.5, seed=0, run_dir=str(tmp_path / "m"), train_episodes=1, quiet=True)


def _observation(model: CHAC, first: float | complex) -> dict[str, np.ndarray]:
    obs, _ = model._trainer.env.reset(seed=0)
    obs = {
        k: np.asarray(v, dtype=np.complex128 if isinstance(first, complex) else np.float64)
        for k, v in obs.items()
    }
    obs["observation"][0] = first
    return obs


def test_predict_refuses_a_value_beyond_float32_naming_the_argument(tmp_path):
    model = _model(tmp_path)
    with pytest.raises(
        ConfigError, match=r"predict: observation\['observation'\] holds 1e\+308, beyond float32"
    ):
        model.predict(_observation(model, 1e308))
    action, _ = model.predict(_observation(model, 1e30))  # finite in float32, beyond the space: as given
    assert np.isfinite(action).all()
    with pytest.raises(ConfigError, match=r"observation\['observation'\] must be real numbers"):
        model.predict(_observation(model, 1 + 2j))


def test_predict_never_returns_a_non_finite_action(tmp_path):
    model = _model(tmp_path)
    actors = [level.actor for level in model.hierarchy.levels]
    saved = [{k: v.clone() for k, v in actor.state_dict().items()} for actor in actors]
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for actor in actors:  # weights of +-1e30: the hidden layers overflow, and inf - inf is NaN
            for p in actor.parameters():
                p.copy_(torch.where(torch.rand(p.shape, generator=generator) < 0.5, 1e30, -1e30))
    with pytest.raises(ConfigError, match=r"the action for observation\['observation'\] .* is not finite"):
        model.predict(_observation(model, 0.5))
    for actor, state in zip(actors, saved, strict=True):
        actor.load_state_dict(state)
    assert np.isfinite(model.predict(_observation(model, 0.5))[0]).all()  # the env starts afresh


def test_save_to_a_directory_is_a_config_error(tmp_path):
    model = _model(tmp_path)
    for path in ("/", tmp_path):
        with pytest.raises(ConfigError, match="save: path must name a file, not a directory"):
            model.save(path)

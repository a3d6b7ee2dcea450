"""Checkpoints, exact resume, TensorBoard, eval, plot, report."""

from __future__ import annotations

import csv
import dataclasses
import errno
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import run_main, tiny_args

from chac.cli import main
from chac.config import TrainConfig
from chac.errors import RunFault
from chac.tools.evaluate import evaluate
from chac.tools.plotting import plot_curves
from chac.tools.results import find_runs, group_runs
from chac.tools.stats import bootstrap_ci, difference_ci, iqm, summarise
from chac.training import checkpoint
from chac.training.progress import progress_bar
from chac.training.trainer import Trainer

TINY = TrainConfig(
    epochs=3,
    time_scales=(5, 5),
    train_episodes=4,
    test_episodes=3,
    pretrain_episodes=1,
    min_buffer=10,
    updates=3,
    batch_size=32,
    forward_model_hidden=(16,),
    hidden=(16, 16),
    eta=0.5,
    quiet=True,
)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> tuple[Path, int]:
    """One finished TINY run (3 epochs) that the tests reading a run share, and how many transitions
    level 0's buffer held when it ended. Read only: a test that changes a run trains its own."""
    run = tmp_path_factory.mktemp("tiny") / "run"
    trainer = Trainer(dataclasses.replace(TINY, run_dir=str(run)))
    trainer.train()
    return run, len(trainer.hierarchy.levels[0].buffer)


def without_wall_time(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(f)]


@pytest.mark.parametrize("eta", [0.5, 1.0])
def test_resumed_run_gives_the_same_rows_as_an_uninterrupted_one(tmp_path, eta):
    whole = dataclasses.replace(TINY, eta=eta, epochs=4, run_dir=str(tmp_path / "whole"))
    Trainer(whole).train()
    part = dataclasses.replace(whole, epochs=2, run_dir=str(tmp_path / "part"))
    Trainer(part).train()
    Trainer.resume(tmp_path / "part", epochs=4).train()
    a, b = (
        without_wall_time(tmp_path / "whole/progress.csv"),
        without_wall_time(tmp_path / "part/progress.csv"),
    )
    assert len(a) == 4 and a == b


def test_rows_written_after_the_last_checkpoint_are_replaced_not_duplicated(tmp_path):
    run = tmp_path / "run"
    Trainer(dataclasses.replace(TINY, epochs=2, run_dir=str(run))).train()
    with open(run / "progress.csv", "a") as f:  # as if killed after a row but before its checkpoint
        f.write("3,12,100,1.0,0,0\n")
    Trainer.resume(run, epochs=3).train()
    epochs = [row["epoch"] for row in without_wall_time(run / "progress.csv")]
    assert epochs == ["1", "2", "3"]


def test_checkpoints_hold_what_resume_needs(tiny_run):
    run, buffered = tiny_run
    state = checkpoint.load(run / "checkpoints" / "latest.pt")
    assert state["epoch"] == 3 and state["episodes"] == 12 and len(state["history"]) == 3
    level = state["levels"][0]
    for key in (
        "actor",
        "critic",
        "forward_model",
        "actor_optim",
        "critic_optim",
        "forward_model_optim",
        "buffer",
        "normaliser",
    ):
        assert key in level
    assert level["buffer"]["size"] == buffered
    assert set(state["rng"]) == {"numpy", "torch", "python", "env", "first_reset"}
    best = checkpoint.load(run / "checkpoints" / "best.pt")
    assert "buffer" not in best["levels"][0]
    assert best["test_success"] == max(r["test/success"] for r in state["history"])


def test_a_checkpoint_write_that_fails_half_way_keeps_the_good_one(tmp_path, monkeypatch):
    path = tmp_path / "latest.pt"
    checkpoint.save_atomic({"format_version": 1, "value": torch.arange(3)}, path)
    good = path.read_bytes()

    def half_write(obj, f):
        f.write(b"\x80\x02partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", half_write)
    with pytest.raises(RunFault, match="No space left on device"):
        checkpoint.save_atomic({"format_version": 1, "value": torch.arange(5)}, path)
    assert path.read_bytes() == good
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind
    monkeypatch.undo()
    assert torch.equal(checkpoint.load(path)["value"], torch.arange(3))


def test_bad_checkpoints_get_one_clear_line(tmp_path):
    truncated = tmp_path / "t.pt"
    checkpoint.save_atomic({"format_version": 1, "x": torch.zeros(1000)}, truncated)
    truncated.write_bytes(truncated.read_bytes()[:500])
    with pytest.raises(checkpoint.CheckpointError, match="corrupt or truncated"):
        checkpoint.load(truncated)
    newer = tmp_path / "n.pt"
    checkpoint.save_atomic({"format_version": 99}, newer)
    with pytest.raises(checkpoint.CheckpointError, match="newer than this chac"):
        checkpoint.load(newer)
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        checkpoint.load(tmp_path / "missing.pt")


def test_run_directory_records_version_commit_and_tensorboard_scalars(tiny_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run, _ = tiny_run
    saved = tomllib.loads((run / "config.toml").read_text())
    assert saved["chac_version"] and saved["git_commit"]
    events = EventAccumulator(str(run))
    events.Reload()
    rows = without_wall_time(run / "progress.csv")
    tags = ("test/success", "level0/critic_loss", "level1/curiosity_mean", "level0/curiosity_std", "epoch")
    for tag in tags:
        values = [e.value for e in events.Scalars(tag)]
        assert values == pytest.approx([float(r[tag]) for r in rows], rel=1e-6)
    # The x axis is env steps; the hyperparameters are logged once as a text table.
    assert [e.step for e in events.Scalars("epoch")] == [int(r["env_steps"]) for r in rows]
    assert "config" in events.Tags()["tensors"] or "config/text_summary" in events.Tags()["tensors"]


@pytest.mark.slow
def test_eval_reproduces_the_recorded_test_success(tmp_path):
    from chac.config import resolve

    config, _ = resolve({}, {"seed": 0})  # the point task's preset: learns a little in 2 epochs
    config = dataclasses.replace(config, epochs=2, quiet=True, run_dir=str(tmp_path / "run"))
    history = Trainer(config).train()
    for which in ("best", "latest"):
        result = evaluate(tmp_path / "run", which=which)
        assert result.success_rate == result.recorded_test_success
    assert max(r["test/success"] for r in history) > 0  # a non-trivial number was reproduced


def test_eval_writes_a_video(tiny_run, tmp_path):
    import imageio.v2 as imageio

    result = evaluate(tiny_run[0], episodes=1, video=tmp_path / "out.gif")
    frames = imageio.mimread(result.video)
    assert len(frames) >= 2 and frames[0].shape == (256, 256, 3)
    colours = {tuple(c) for c in np.asarray(frames[1])[..., :3].reshape(-1, 3)}
    assert (220, 40, 40) in colours and (0, 230, 230) in colours  # goal and level-0 subgoal


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc (no file can be made there)")
def test_eval_video_into_an_unwritable_place_is_one_line_before_any_episode(tiny_run, capsys):
    capsys.readouterr()
    args = ["eval", str(tiny_run[0]), "--episodes", "1", "--video", "/proc/chac-test-video.mp4"]
    assert main(args) == 2
    out, err = capsys.readouterr()
    assert err.strip().splitlines() == [
        "chac eval: error: cannot write video /proc/chac-test-video.mp4: No such file or directory"
    ]
    assert "episode" not in out  # refused before evaluating


def test_progress_bar_falls_back_to_lines_when_not_a_terminal(monkeypatch, capsys):
    import chac.training.progress

    with progress_bar(5, "x", quiet=True) as bar:
        assert type(bar).__name__ == "_NoBar"
    with progress_bar(5, "epoch 3") as bar:
        assert type(bar).__name__ == "_ProgressLines"
        bar.update()  # within 30 s of the start: no line
        monkeypatch.setattr(chac.training.progress, "PROGRESS_EVERY", 0.0)
        bar.update()
    assert capsys.readouterr().out.splitlines() == ["epoch 3: 2/5 training episodes, 0 s"]


# --- plot and report ---------------------------------------------------------------------------
def fake_run(
    root: Path,
    name: str,
    eta: float,
    seed: int,
    success: list[float],
    early_stop: bool = False,
    finished: bool = True,
) -> Path:
    """A run directory of ``len(success)`` epochs, finished (its finished.json written) unless not
    ``finished``; with ``early_stop`` it planned 9 epochs and ended by the early stop, and one not
    ``finished`` planned 9 and has not reached them."""
    run = root / name
    run.mkdir(parents=True)
    epochs = 9 if early_stop or not finished else len(success)
    (run / "config.toml").write_text(
        f'chac_version = "0"\n[train]\nenv = "E"\neta = {eta}\nseed = {seed}\nepochs = {epochs}\n'
    )
    if finished or early_stop:
        record = {"epochs": len(success), "early_stop": early_stop, "test_success": success[-1]}
        (run / "finished.json").write_text(json.dumps(record))
    with open(run / "progress.csv", "w") as f:
        f.write("epoch,episodes,env_steps,wall_time,train/success,test/success\n")
        for i, s in enumerate(success, 1):
            f.write(f"{i},{i * 10},{i * 100},{i},0,{s}\n")
    return run


def test_plot_draws_the_mean_and_std_over_seeds_per_configuration(tmp_path):
    fake_run(tmp_path, "a0", 1.0, 0, [0.0, 0.2, 0.4])
    fake_run(tmp_path, "a1", 1.0, 1, [0.2, 0.4, 0.8])
    fake_run(tmp_path, "b0", 0.5, 0, [0.5, 1.0], early_stop=True)  # its last value is carried on
    fake_run(tmp_path, "b1", 0.5, 1, [0.3, 0.5, 0.7])
    fake_run(tmp_path, "c0", 0.25, 0, [0.2, 0.4, 0.6])
    # Merely shorter (interrupted): no value after epoch 1.
    fake_run(tmp_path, "c1", 0.25, 1, [0.0], finished=False)
    groups = group_runs(find_runs([tmp_path]))
    assert list(groups) == ["HAC (eta 1)", "CHAC (eta 0.5)", "CHAC (eta 0.25)"]
    fig = plot_curves(groups)
    ax = fig.axes[0]
    lines = {line.get_label(): line for line in ax.lines}
    hac = lines["HAC (eta 1), 2 seeds"]
    np.testing.assert_allclose(hac.get_xdata(), [1, 2, 3])
    np.testing.assert_allclose(hac.get_ydata(), [0.1, 0.3, 0.6])
    np.testing.assert_allclose(lines["CHAC (eta 0.5), 2 seeds"].get_ydata(), [0.4, 0.75, 0.85])
    np.testing.assert_allclose(lines["CHAC (eta 0.25), 2 seeds"].get_ydata(), [0.1, 0.4, 0.6])
    # HAC's band: mean +- the sample std (0.2 * sqrt(2) at the end, 0.1 * sqrt(2) at epoch 1), cut at 0.
    band = ax.collections[0].get_paths()[0].vertices
    assert band[:, 1].max() == pytest.approx(0.6 + 0.2 * math.sqrt(2))
    assert band[:, 1].min() == 0.0
    steps = plot_curves(groups, x="steps").axes[0].lines[0]
    assert steps.get_xdata()[-1] == 300
    out = tmp_path / "fig.png"
    assert main(["plot", str(tmp_path), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_iqm_and_bootstrap_by_hand():
    assert iqm([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]) == pytest.approx(0.45)  # mean of 0.3..0.6
    assert iqm([0.0, 1.0, 0.5, 0.25, 0.75, 0.9, 0.1]) == pytest.approx((0.1 + 0.25 + 0.5 + 0.75 + 0.9) / 5)
    assert iqm([0.3, 0.9]) == pytest.approx(0.6)  # int(0.5) = 0 cut from each end
    assert bootstrap_ci([0.4, 0.4, 0.4]) == pytest.approx((0.4, 0.4))
    # Two runs: a resample is (a,a), (a,b), (b,a) or (b,b), so the IQM takes the values a, mean, b.
    low, high = bootstrap_ci([0.0, 1.0], resamples=4000)
    assert (low, high) == (0.0, 1.0)
    s = summarise([0.0, 0.5, 1.0, 1.0])
    assert (s.n, s.mean, s.iqm) == (4, pytest.approx(0.625), pytest.approx(0.75))
    # The sample std (n - 1): 0.4787 here, where the population std would be 0.4146.
    assert s.std == pytest.approx(math.sqrt(((0.625) ** 2 + 0.125**2 + 2 * 0.375**2) / 3))
    assert summarise([0.64, 0.84]).std == pytest.approx(0.1414, abs=1e-4)
    assert math.isnan(summarise([0.5]).std)
    assert s.ci_low <= s.iqm <= s.ci_high


def test_the_difference_interval_by_hand():
    assert difference_ci([0.9] * 5, [0.1] * 5) == pytest.approx((0.8, 0.8))
    # One run each: every resample is the same pair; two baseline runs give the IQMs a, mean, b.
    assert difference_ci([1.0], [0.0, 1.0], resamples=4000) == (0.0, 1.0)
    low, high = difference_ci([0.0, 0.6, 0.52, 0.8, 0.72], [0.68, 0.0, 0.24, 0.24, 0.56])
    assert low < 0 < high  # the sign undecided, though the IQMs differ by 0.27
    with pytest.raises(ValueError):
        difference_ci([], [0.5])


def test_report_prints_final_success_per_configuration(tmp_path, capsys):
    for seed, final in enumerate([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]):
        fake_run(tmp_path, f"h{seed}", 1.0, seed, [0.0, final])
    fake_run(tmp_path, "c0", 0.5, 0, [0.9])
    assert main(["report", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    hac = next(line for line in out if line.startswith("HAC (eta 1)"))
    fields = hac.removeprefix("HAC (eta 1)").split()
    assert fields[0] == "8" and fields[1] == "0.450" and fields[3] == "0.450"  # runs, mean, IQM
    assert next(line for line in out if line.startswith("CHAC (eta 0.5)")).split()[3:7] == [
        "1",
        "0.900",
        "-",  # no sample std from one run
        "0.900",
    ]


def test_report_prints_the_difference_from_hac_and_whether_the_seeds_decide_it(tmp_path, capsys):
    """Ant four rooms' final test successes (docs/results): the same interval as the results doc,
    whatever order the run directories are given in."""
    hac, chac = [0.68, 0.0, 0.24, 0.24, 0.56], [0.0, 0.6, 0.52, 0.8, 0.72]
    dirs = [fake_run(tmp_path, f"h{seed}", 1.0, seed, [0.0, v]) for seed, v in enumerate(hac)]
    dirs += [fake_run(tmp_path, f"c{seed}", 0.5, seed, [0.0, v]) for seed, v in enumerate(chac)]
    fake_run(tmp_path, "far", 0.25, 0, [1.0])  # one run far above: its interval excludes 0
    outputs = []
    for order in (dirs + [tmp_path / "far"], [tmp_path / "far", *reversed(dirs)]):
        assert main(["report", *map(str, order)]) == 0
        outputs.append(capsys.readouterr().out)
    assert outputs[0] == outputs[1]
    lines = outputs[0].splitlines()
    assert "IQM difference from HAC (eta 1) and its 95% bootstrap CI" in outputs[0]
    assert next(line for line in lines if line.startswith("CHAC (eta 0.5)") and "[-" in line).split()[3:] == [
        "+0.267",
        "[-0.227,",
        "+0.573]",
        "undecided",
    ]
    assert next(line for line in lines if line.startswith("CHAC (eta 0.25)") and "higher" in line)
    assert main(["report", str(tmp_path), "--baseline", "CHAC (eta 0.5)"]) == 0
    swapped = capsys.readouterr().out.splitlines()[-2]  # the difference lines: HAC's, then eta 0.25's
    assert swapped.split()[:4] == ["HAC", "(eta", "1)", "-0.267"] and swapped.endswith("undecided")
    assert main(["report", str(tmp_path), "--baseline", "eta=2"]) == 2
    labels = "HAC (eta 1), CHAC (eta 0.5), CHAC (eta 0.25)"
    assert f"--baseline 'eta=2' is not a configuration of the table ({labels})" in capsys.readouterr().err


def test_plot_and_report_errors_are_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for args in (["plot", str(tmp_path / "none"), "--out", "x.png"], ["report", str(tmp_path)]):
        code, err = run_main(args, capsys)
        assert code == 2 and len(err.strip().splitlines()) == 1, err


def test_resume_with_more_epochs_keeps_config_toml_true(tmp_path):
    run = tmp_path / "run"
    Trainer(dataclasses.replace(TINY, epochs=2, run_dir=str(run))).train()
    Trainer.resume(run, epochs=3).train()
    saved = tomllib.loads((run / "config.toml").read_text())["train"]
    assert saved["epochs"] == 3 and len(without_wall_time(run / "progress.csv")) == 3
    assert not list(run.glob(".config.toml.tmp"))


def test_report_refuses_an_unknown_metric_and_says_95_percent(tmp_path, capsys):
    fake_run(tmp_path, "h0", 1.0, 0, [0.0, 0.5])
    assert main(["report", str(tmp_path), "--metric", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'nope' is not a column" in err[0]
    with pytest.raises(SystemExit):
        main(["report", "--help"])
    out = capsys.readouterr().out
    assert "95%" in out and "95%%" not in out


def test_a_run_found_twice_is_counted_once_and_few_runs_are_flagged(tmp_path, capsys):
    fake_run(tmp_path / "local", "h0", 1.0, 0, [0.0, 0.5])
    fake_run(tmp_path / "ray", "h0", 1.0, 0, [0.0, 0.5, 0.6])  # the same run, further along
    fake_run(tmp_path / "local", "h1", 1.0, 1, [0.0, 0.7])
    runs = find_runs([tmp_path])
    assert len(runs) == 2 and {len(r.rows) for r in runs} == {2, 3}
    assert "counted once" in capsys.readouterr().err
    assert main(["report", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "2  " in out and out.rstrip().endswith("a bootstrap CI from so few is unreliable")


def test_a_directory_named_twice_is_one_run_without_a_warning(tmp_path, capsys):
    fake_run(tmp_path / "sweep", "h0", 1.0, 0, [0.0, 0.5])
    fake_run(tmp_path / "sweep", "h1", 1.0, 1, [0.0, 0.7])
    run = next((tmp_path / "sweep").iterdir())
    again = tmp_path / "sweep" / ".." / "sweep" / run.name
    for paths in ([run, run], [tmp_path / "sweep", run], [run, again]):
        capsys.readouterr()
        assert len(find_runs(paths)) == (2 if tmp_path / "sweep" in paths else 1)
        assert "warning" not in capsys.readouterr().err


def test_curves_by_steps_stop_where_a_run_stops(tmp_path):
    fake_run(tmp_path, "a0", 1.0, 0, [0.0, 0.2, 0.4, 0.6])  # up to 400 steps
    fake_run(tmp_path, "a1", 1.0, 1, [0.2, 0.4], finished=False)  # interrupted at 200: the curve ends there
    fake_run(tmp_path, "b0", 0.5, 0, [0.5, 1.0], early_stop=True)  # converged: carried on
    fake_run(tmp_path, "b1", 0.5, 1, [0.3, 0.5, 0.7, 0.9])
    fig = plot_curves(group_runs(find_runs([tmp_path])), x="steps")
    lines = {line.get_label(): line for line in fig.axes[0].lines}
    hac = lines["HAC (eta 1), 2 seeds"]
    after_first_epoch = hac.get_xdata() >= 100
    assert hac.get_xdata()[-1] == 200 and np.all(np.isfinite(hac.get_ydata()[after_first_epoch]))
    chac = lines["CHAC (eta 0.5), 2 seeds"]
    assert chac.get_xdata()[-1] == 400 and chac.get_ydata()[-1] == pytest.approx((1.0 + 0.9) / 2)


def test_eval_fps_sets_the_videos_frame_rate(tiny_run, tmp_path, capsys):
    from PIL import Image

    run = tiny_run[0]
    out = tmp_path / "slow.gif"
    assert main(["eval", str(run), "--episodes", "1", "--video", str(out), "--fps", "5"]) == 0
    assert Image.open(out).info["duration"] == 200  # ms per frame at 5 fps
    assert main(["eval", str(run), "--fps", "0"]) == 2
    assert "--fps must be 1 to 240" in capsys.readouterr().err


def test_a_full_disk_at_finished_json_is_one_line_exit_1_and_leaves_no_temporary_file(
    tmp_path, capsys, monkeypatch
):
    real_write_text = Path.write_text

    def full_at_finished(self, text, *args, **kwargs):
        if self.name == ".finished.json.tmp":
            real_write_text(self, text[:3], *args, **kwargs)  # a part written, then the disk is full
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write_text(self, text, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full_at_finished)
    run = tmp_path / "run"
    code, err = run_main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *tiny_args()], capsys)
    assert code == 1 and err.strip().splitlines() == [
        f"chac train: error: cannot write {run / 'finished.json'}: No space left on device"
    ], err
    assert not (run / "finished.json").exists() and not list(run.glob(".*.tmp*"))
    monkeypatch.undo()
    # --resume finishes it: finished.json is written, no epoch is run twice.
    assert main(["train", "--resume", str(run), "--quiet"]) == 0
    assert (run / "finished.json").is_file() and len(without_wall_time(run / "progress.csv")) == 1

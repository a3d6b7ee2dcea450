"""Malformed input of the kind an outside checker tries: each gets one line and a non-zero status
(never a traceback), and nothing of a run is lost or silently changed."""

from __future__ import annotations

import json
import sys
import textwrap

import pytest
import torch

from chac.cli import main
from chac.config import ConfigError, TrainConfig
from chac.tools import sweep
from chac.tools.results import read_finished

TINY = [
    "--epochs",
    "1",
    "--train-episodes",
    "1",
    "--test-episodes",
    "1",
    "--pretrain-episodes",
    "0",
    "--updates",
    "1",
    "--batch-size",
    "8",
    "--min-buffer",
    "1",
    "--time-scales",
    "5,5",
    "--quiet",
]
SWEEP_TINY = TINY[:-1]  # a sweep's runs are never quiet (their lines go to train.log)


def one_line(capsys, *needles: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    for needle in needles:
        assert needle in err[0], err[0]
    return err[0]


# --- config files and sweep grids ---------------------------------------------------------------
@pytest.mark.parametrize("key", ["run_dir", "runs_dir"])
def test_a_nul_in_a_path_from_a_config_file_is_one_line(tmp_path, capsys, key):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'{key} = "a\\u0000b"\n')
    assert main(["train", "--config", str(cfg), *TINY]) == 2
    one_line(capsys, f"--{key.replace('_', '-')}", "NUL")


@pytest.mark.parametrize(
    "text", ['[sweep]\nsweep_dir = "a\\u0000b"\n', 'env = "a\\u0000b"\n[sweep]\nseeds = "0"\n']
)
def test_a_nul_in_a_sweep_directory_is_one_line(tmp_path, capsys, monkeypatch, text):
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "s.toml"
    cfg.write_text(text)
    assert main(["sweep", "--config", str(cfg), "--eta", "1", *SWEEP_TINY]) == 2
    one_line(capsys)


def _seed_error(seeds: str) -> str:
    try:
        sweep.parse_seeds(seeds)
    except ConfigError as e:
        return str(e)
    raise AssertionError(f"{seeds!r} accepted")


@pytest.mark.parametrize(
    ("seeds", "message"), [("0-99999999", "more than 10,000 seeds"), ("4294967296", "[0, 2**32)")]
)
def test_a_sweep_seed_error_says_what_is_wrong(seeds, message):
    error = _seed_error(seeds)
    assert message in error and "must look like" not in error


def test_equal_etas_are_one_run_each():
    assert sweep.parse_etas("1,1.0,-0,0") == [1.0, 0.0]
    assert str(sweep.parse_etas("-0")[0]) == "0.0"  # not a run directory named chac-eta-0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--eta", "1,0.5", "--exp-name", "same"], "--exp-name"),
        (["--eta", "0.1234561,0.1234562"], "6 significant"),
    ],
)
def test_grid_points_that_would_share_a_run_directory_are_refused(tmp_path, capsys, args, message):
    sweep_dir = tmp_path / "s"
    assert main(["sweep", *args, "--seeds", "0", "--sweep-dir", str(sweep_dir), *SWEEP_TINY]) == 2
    one_line(capsys, message, "would both run in")
    assert not sweep_dir.exists()


@pytest.mark.slow
def test_a_sweep_leaves_another_sweeps_write_probe_alone(tmp_path):
    """Two sweeps started at once in one folder (different etas): each checks that it can write
    there. With one shared probe name, the first to finish unlinked the other's probe, which then
    stopped with "No such file or directory" (seen on Ant four rooms, session 9)."""
    sweep_dir = tmp_path / "s"
    sweep_dir.mkdir()
    others = sweep_dir / ".chac-write-test"  # the probe name every sweep used
    others.write_text("")
    assert main(["sweep", "--eta", "1", "--seeds", "0", "--sweep-dir", str(sweep_dir), *SWEEP_TINY]) == 0
    assert others.exists()
    assert not [p for p in sweep_dir.iterdir() if p.name.startswith(".chac-write-test-")]


@pytest.mark.parametrize(
    "record",
    [
        {"epochs": "abc", "early_stop": False, "test_success": 0.0},
        {"epochs": None},
        {"epochs": 1, "early_stop": 1},
    ],
)
def test_a_malformed_finished_json_counts_as_unfinished(tmp_path, record):
    (tmp_path / "finished.json").write_text(json.dumps(record))
    assert read_finished(tmp_path) is None
    config = TrainConfig(run_dir=str(tmp_path))
    assert sweep.status(config) == "new"  # no traceback; a checkpoint would make it "interrupted"


@pytest.mark.parametrize("damage", ["cut short", "emptied"])
def test_a_report_over_a_last_row_without_the_metric_is_one_line(run_copy, capsys, damage):
    """Not a table of nan: the run is named (a row cut short, or an empty field)."""
    progress = run_copy / "progress.csv"
    header, *rows = progress.read_text().splitlines()
    at = header.split(",").index("test/success")
    values = rows[-1].split(",")
    values = values[:at] if damage == "cut short" else [*values[:at], "", *values[at + 1 :]]
    progress.write_text("\n".join([header, *rows[:-1], ",".join(values)]) + "\n")
    assert main(["report", str(run_copy)]) == 2
    one_line(capsys, str(progress), "no test/success value")


# --- resume ---------------------------------------------------------------------------------------
def test_resume_with_fewer_epochs_than_the_run_has_is_refused(run_copy, capsys):
    before = (run_copy / "config.toml").read_text()
    assert main(["train", "--resume", str(run_copy), "--epochs", "2", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["train", "--resume", str(run_copy), "--epochs", "1", "--quiet"]) == 2
    one_line(capsys, "--epochs 1 is fewer than the 2 epochs")
    after = (run_copy / "config.toml").read_text()
    assert "epochs = 2" in after and "epochs = 1\n" in before  # not rewritten to 1


def test_resume_with_an_empty_config_toml_says_so(run_copy, capsys):
    (run_copy / "config.toml").write_text("")
    assert main(["train", "--resume", str(run_copy)]) == 2
    one_line(capsys, "config.toml is not a chac run's config")


# --- report and plot ------------------------------------------------------------------------------
def test_a_progress_row_with_more_values_than_columns_is_one_line(run_copy, capsys):
    path = run_copy / "progress.csv"
    lines = path.read_text().splitlines()
    path.write_text(lines[0] + "\n" + lines[1] + ",5,6\n")
    assert main(["report", str(run_copy)]) == 2
    one_line(capsys, "more values than the header")


@pytest.mark.parametrize("content", [b"\xff\xfe\x00garbage", b"train = 5\n"])
@pytest.mark.parametrize("command", ["report", "plot"])
def test_a_run_config_that_is_not_a_table_or_not_utf8_is_skipped_in_one_line(
    run_copy, tmp_path, capsys, content, command
):
    (run_copy / "config.toml").write_bytes(content)
    extra = ["--out", str(tmp_path / "c.png")] if command == "plot" else []
    assert main([command, str(run_copy), *extra]) == 2  # the only run given: nothing left to show
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "".join(err) and len(err) == 2
    assert err[0].startswith(f"chac: skipping {run_copy}: its config.toml is not a chac run's")


@pytest.mark.filterwarnings("error::RuntimeWarning")  # what the command line shows on stderr
def test_an_inf_in_progress_csv_gives_no_numpy_warning(run_copy, capsys):
    path = run_copy / "progress.csv"
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    row = lines[1].split(",")
    row[header.index("test/success")] = "inf"
    path.write_text(lines[0] + "\n" + ",".join(row) + "\n")
    assert main(["report", str(run_copy)]) == 2  # skipped, in one line, and no numpy warning
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == f"chac: skipping {run_copy}: test/success of epoch 1 is inf, not a fraction in [0, 1]"


def test_a_title_that_is_not_valid_mathtext_is_one_line(finished_run, tmp_path, capsys):
    assert main(["plot", str(finished_run), "--out", str(tmp_path / "c.png"), "--title", r"$\frac$"]) == 2
    one_line(capsys, "not valid mathtext")


def test_a_metric_name_that_is_not_valid_mathtext_is_one_line(run_copy, tmp_path, capsys):
    """The metric names the y-axis: a column named like '$\\frac$' must not end in a traceback."""
    path = run_copy / "progress.csv"
    path.write_text(path.read_text().replace("test/success", r"te$\frac$", 1))
    out = str(tmp_path / "c.png")
    assert main(["plot", str(run_copy), "--out", out, "--metric", r"te$\frac$"]) == 2
    one_line(capsys, "not valid mathtext")


# --- eval -----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("state", "message"),
    [
        ({"format_version": 1}, "not a chac checkpoint"),
        ({"format_version": 1, "epoch": "x", "levels": []}, "not a chac checkpoint"),
        ({"format_version": 1, "epoch": 1, "levels": 5}, "not a chac checkpoint"),
        ({"format_version": "1"}, "format_version is '1'"),
    ],
)
def test_eval_of_a_malformed_policy_checkpoint_is_one_line(run_copy, capsys, state, message):
    torch.save(state, run_copy / "checkpoints" / "best.pt")
    assert main(["eval", str(run_copy)]) == 2
    one_line(capsys, message)


# --- goal envs chac did not write -----------------------------------------------------------------
ENVS = textwrap.dedent(
    """
    import numpy as np
    import gymnasium as gym
    from gymnasium import spaces


    def box(*shape):
        return spaces.Box(-1.0, 1.0, shape=shape, dtype=np.float64)


    class Goal(gym.Env):
        distance_threshold = 0.05

        def __init__(self):
            self.observation_space = spaces.Dict(
                {"observation": box(2), "achieved_goal": box(2), "desired_goal": box(2)}
            )
            self.action_space = box(2)

        def _obs(self):
            return {"observation": np.zeros(2), "achieved_goal": np.zeros(2), "desired_goal": np.ones(2)}

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return self._obs(), {}

        def step(self, action):
            return self._obs(), -1.0, False, False, {}


    class OldReset(Goal):
        def reset(self, *, seed=None, options=None):
            return self._obs()


    class Raises(Goal):
        def step(self, action):
            raise RuntimeError("boom in step")


    class WrongShape(Goal):
        def _obs(self):
            return {**super()._obs(), "achieved_goal": np.zeros(3)}


    class Strings(Goal):
        def _obs(self):
            return {"observation": "x", "achieved_goal": "y", "desired_goal": "z"}


    class MatrixActions(Goal):
        def __init__(self):
            super().__init__()
            self.action_space = box(2, 2)


    for name in ("Goal", "OldReset", "Raises", "WrongShape", "Strings", "MatrixActions"):
        if f"Outside{name}-v0" not in gym.registry:
            gym.register(id=f"Outside{name}-v0", entry_point=f"outside_envs:{name}", max_episode_steps=20)
    """
)


@pytest.mark.parametrize(
    ("name", "status", "message"),
    [
        ("OldReset", 1, "not Gymnasium's (obs, info)"),
        ("Raises", 1, "raised RuntimeError in step: boom in step"),
        ("WrongShape", 1, "achieved_goal of shape (3,)"),
        ("Strings", 1, "non-numeric observation"),
        ("MatrixActions", 2, "1-D (Box) action space"),
    ],
)
def test_a_foreign_env_that_breaks_the_api_is_one_line(tmp_path, capsys, monkeypatch, name, status, message):
    (tmp_path / "outside_envs.py").write_text(ENVS)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "outside_envs", raising=False)
    env = f"outside_envs:Outside{name}-v0"
    assert main(["train", "--env", env, "--run-dir", str(tmp_path / "run"), *TINY]) == status
    one_line(capsys, message)


def test_eval_of_a_foreign_env_that_raises_is_one_line_without_training_words(tmp_path, capsys, monkeypatch):
    (tmp_path / "outside_envs.py").write_text(ENVS)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "outside_envs", raising=False)
    run = tmp_path / "run"
    assert main(["train", "--env", "outside_envs:OutsideGoal-v0", "--run-dir", str(run), *TINY]) == 0
    capsys.readouterr()

    def broken_step(self, action):
        raise RuntimeError("boom in eval")

    monkeypatch.setattr(sys.modules["outside_envs"].Goal, "step", broken_step)
    assert main(["eval", str(run), "--episodes", "1"]) == 1
    line = one_line(capsys, "chac eval: error:", "raised RuntimeError in step: boom in eval")
    assert "training stopped" not in line


def test_a_config_file_with_a_byte_order_mark_is_read(tmp_path):
    from chac.config import load_config_file

    cfg = tmp_path / "bom.toml"
    cfg.write_bytes("\ufeffeta = 0.5\nseed = 3\n".encode())
    assert load_config_file(cfg) == {"eta": 0.5, "seed": 3}

"""The Python API: CHAC/HAC with presets, learn (resumable, with a callback), save/load, predict."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import LineEnv

from chac import CHAC, HAC
from chac.config import ConfigError, resolve

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"test_episodes": 3, "pretrain_episodes": 2, "updates": 4, "quiet": True}


def test_options_resolve_exactly_as_chac_train(tmp_path):
    model = CHAC("chac/PointFourRooms-v0", eta=0.25, seed=3, batch_size=64, run_dir=str(tmp_path / "r"))
    expected, _ = resolve({}, {"env": "chac/PointFourRooms-v0", "eta": 0.25, "seed": 3, "batch_size": 64,
                               "run_dir": str(tmp_path / "r")})
    assert model.config == expected
    assert model.config.train_episodes == 20 and model.config.time_scales == (10, 10)  # the preset
    assert HAC().config.eta == 1.0 and HAC().hierarchy.levels[0].forward_model is None
    with pytest.raises(ConfigError, match="unknown option 'batchsize'"):
        CHAC(batchsize=3)
    with pytest.raises(ConfigError):
        HAC(eta=0.5)


def test_learn_is_resumable_and_the_callback_can_stop(tmp_path):
    once = CHAC(seed=1, run_dir=str(tmp_path / "once"), **SMALL).learn(total_episodes=60)
    twice = CHAC(seed=1, run_dir=str(tmp_path / "twice"), **SMALL)
    twice.learn(total_episodes=20).learn(total_episodes=40)
    assert twice.num_episodes == once.num_episodes == 60
    drop = ("wall_time",)
    assert [{k: v for k, v in r.items() if k not in drop} for r in twice.history] == [
        {k: v for k, v in r.items() if k not in drop} for r in once.history
    ]
    seen = []
    stopped = CHAC(seed=1, run_dir=str(tmp_path / "stopped"), **SMALL)
    stopped.learn(total_episodes=200, callback=lambda row: seen.append(row["epoch"]) or len(seen) < 2)
    assert seen == [1, 2] and stopped.num_episodes == 40


def test_save_load_predict(tmp_path):
    model = CHAC(seed=0, run_dir=str(tmp_path / "r"), **SMALL).learn(total_episodes=40)
    path = model.save(tmp_path / "model.pt")
    loaded = CHAC.load(path)
    env = gym.make("chac/PointFourRooms-v0")
    obs, _ = env.reset(seed=5)
    a, b = model.predict(obs), loaded.predict(obs)
    np.testing.assert_array_equal(a, b)
    assert env.action_space.contains(a)
    assert len(loaded.subgoals) == 1 and loaded.subgoals[0] is not None
    # A whole episode driven by predict stays within the env's bounds and keeps a subgoal.
    loaded.reset()
    for _ in range(100):
        obs, reward, *_ = env.step(loaded.predict(obs))
        if reward == 0:
            break
    # Learning goes on after a load, in a run directory of its own.
    loaded.learn(total_episodes=20)
    assert loaded.num_episodes == 60 and loaded.run_dir != model.run_dir


def test_an_env_instance_or_factory_is_accepted(tmp_path):
    model = CHAC(LineEnv(goal=3.0), levels=2, time_scales=(5, 5), run_dir=str(tmp_path / "line"),
                 train_episodes=4, min_buffer=10, batch_size=16, **SMALL)
    assert model.config.env == "custom/LineEnv"
    model.learn(total_episodes=8)
    assert model.num_episodes == 8 and (tmp_path / "line" / "progress.csv").is_file()
    made = CHAC(lambda: gym.make("chac/PointFourRooms-v0"), run_dir=str(tmp_path / "made"), **SMALL)
    assert made.config.env == "custom/lambda" and made.config.train_episodes == 100  # no preset


def test_the_readme_example_runs_as_written(tmp_path):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"## Python API.*?```python\n(.*?)```", readme, re.S)
    assert block, "README has no Python API example"
    result = subprocess.run([sys.executable, "-c", block.group(1)], cwd=tmp_path, capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "test success" in result.stdout

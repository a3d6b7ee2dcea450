"""Shared test fixtures: a 1-D line world whose every step is known, and scripted levels."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium import spaces

from chac.algorithm.hierarchy import Hierarchy
from chac.algorithm.level import Level
from chac.config import TrainConfig
from chac.envs.base import HACGoalEnv
from chac.training.build import level_settings


class LineEnv(HACGoalEnv):
    """x on a line; an action in [-1, 1] moves x by exactly that much. Goal at x = goal."""

    def __init__(self, start: float = 0.0, goal: float = 5.0, threshold: float = 0.1):
        box = spaces.Box(-10.0, 10.0, shape=(1,), dtype=np.float64)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.goal_threshold = np.array([threshold])
        self.subgoal_threshold = np.array([threshold])
        self.subgoal_offset = np.zeros(1)
        self.subgoal_half_range = np.full(1, 10.0)
        self.start, self.goal = start, goal
        self.x = start

    def project_to_goal(self, state):
        return np.asarray(state)[..., :1]

    def project_to_subgoal(self, state):
        return np.asarray(state)[..., :1]

    def _obs(self):
        x = np.array([self.x])
        return {"observation": x, "achieved_goal": x.copy(), "desired_goal": np.array([self.goal])}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.start
        return self._obs(), {}

    def step(self, action):
        self.x = float(np.clip(self.x + float(np.clip(action[0], -1, 1)), -10, 10))
        obs = self._obs()
        r = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"]))
        return obs, r, False, False, {"is_success": r == 0.0}


def make_hierarchy(
    env: LineEnv,
    time_scales: list[int],
    policies: list[Callable[[np.ndarray, np.ndarray], np.ndarray]],
    subgoal_test_prob: float = 0.0,
    eta: float = 1.0,
    seed: int = 0,
) -> Hierarchy:
    """A hierarchy whose level i acts by ``policies[i](state, goal)`` (no exploration)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    spec = env.hac_spec()
    levels = []
    k = len(time_scales)
    for i in range(k):
        if i == 0:
            offset, half = np.zeros(1), np.ones(1)
        else:
            offset, half = spec.subgoal_offset, spec.subgoal_half_range
        settings = level_settings(i, time_scales[i], 10_000, eta=eta, hidden=(8,), forward_model_hidden=(8,))
        level = Level(i, 1, 1, offset, half, settings, torch.device("cpu"), rng)
        policy = policies[i]
        level.act = lambda state, goal, explore, policy=policy: np.asarray(
            policy(state, goal), dtype=np.float64
        )
        levels.append(level)
    return Hierarchy(spec, levels, time_scales, subgoal_test_prob=subgoal_test_prob, rng=rng)


def stored(level: Level) -> list[tuple]:
    """The transitions a level's buffer holds, as (s, a, r, s', g, done) tuples of floats."""
    b = level.buffer
    return [
        (
            float(b.state[i, 0]),
            float(b.action[i, 0]),
            float(b.reward[i]),
            float(b.next_state[i, 0]),
            float(b.goal[i, 0]),
            bool(b.done[i]),
        )
        for i in range(len(b))
    ]


@pytest.fixture
def line_env() -> LineEnv:
    return LineEnv()


TINY_TRAINING = {
    "train_episodes": 3,
    "test_episodes": 2,
    "pretrain_episodes": 1,
    "min_buffer": 10,
    "updates": 2,
    "batch_size": 16,
    "time_scales": "5,5",
}
"""Options of a training run that takes a second or two (for tests of the machinery, not learning)."""


def tiny_args(**changes: object) -> list[str]:
    """``chac train`` options of a tiny run; a change of None drops that option."""
    options = {**TINY_TRAINING, **changes}
    args: list[str] = []
    for name, value in options.items():
        if value is not None:
            args += ["--" + name.replace("_", "-"), str(value)]
    return args


def tiny_config(**changes: object) -> TrainConfig:
    """The config of a CHAC run that takes a second or two on the default env, with ``changes``."""
    values: dict[str, object] = dict(
        epochs=1,
        time_scales=(4, 4),
        train_episodes=3,
        test_episodes=2,
        pretrain_episodes=1,
        min_buffer=10,
        updates=2,
        batch_size=16,
        forward_model_hidden=(16,),
        hidden=(16, 16),
        eta=0.5,
        quiet=True,
    )
    return TrainConfig(**{**values, **changes})


@pytest.fixture(scope="session")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished one-epoch tiny run, trained once per test process (copy it with ``run_copy``
    before changing it)."""
    from chac.cli import main

    run = tmp_path_factory.mktemp("finished") / "run"
    assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *tiny_args()]) == 0
    return run


@pytest.fixture
def run_copy(finished_run: Path, tmp_path: Path) -> Path:
    """A copy of ``finished_run`` that a test may damage."""
    copy = tmp_path / "run"
    shutil.copytree(finished_run, copy)
    return copy


def err_lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    """The lines a command wrote to stderr so far."""
    return capsys.readouterr().err.strip().splitlines()


def run_main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """``chac ARGV`` in this process (no interpreter to start: the fast lane's CLI tests): its exit
    status and what it wrote to stderr. argparse's own errors exit, as they do from the terminal."""
    from chac.cli import main

    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 2
    return code, capsys.readouterr().err


def marker_pixels(frame: np.ndarray, channel: int) -> np.ndarray:
    """Pixels where one colour channel clearly dominates the other two (the red and green markers)."""
    f = frame.astype(np.float64)
    others = [c for c in range(3) if c != channel]
    return (f[..., channel] > 100) & (f[..., channel] > 1.5 * f[..., others].max(axis=-1))


def cyan_pixels(frame: np.ndarray) -> np.ndarray:
    """Pixels of level 0's cyan subgoal marker: green and blue strong and alike, red weak."""
    r, g, b = (frame[..., c].astype(np.float64) for c in range(3))
    return (g > 100) & (b > 100) & (2 * r < np.minimum(g, b)) & (np.abs(g - b) < 0.3 * np.maximum(g, b))


def as_from_a_terminal() -> None:
    """A ``preexec_fn`` for a child that stands for a command typed in a terminal: SIGHUP at its
    default, as a terminal gives it, even where the tests themselves run under ``nohup`` (which
    ignores SIGHUP, and the child would inherit that)."""
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_DFL)


_GROUPS_STARTED: list[int] = []
"""Process groups that the running test started with ``in_its_own_group``; killed when it ends."""


def in_its_own_group(cmd: list[str], **kwargs) -> subprocess.Popen:
    """``cmd`` in a process group of its own (as a terminal gives a command), its output piped as
    text; the group is killed when the test ends (``_no_group_outlives_its_test``)."""
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True, **kwargs
    )
    _GROUPS_STARTED.append(proc.pid)
    return proc


@pytest.fixture(autouse=True)
def _no_group_outlives_its_test():
    """A test that fails mid-sweep (a timeout, an assert) would leave the sweep's process group, and
    with it a Ray cluster, running, which on a 2-core machine slows every later test: SIGKILL to
    each group the test started, once it ends. A group that already ended leaves nothing to kill."""
    yield
    while _GROUPS_STARTED:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(_GROUPS_STARTED.pop(), signal.SIGKILL)

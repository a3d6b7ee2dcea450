"""The built-in PointFourRooms task."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from chac.envs import hac_spec_of, make_env
from chac.envs.point_four_rooms import (
    DOOR_CENTRE,
    DOOR_HALF,
    WALL_HALF,
    PointFourRoomsEnv,
    move,
    room_of,
)


def test_passes_gymnasiums_env_checker():
    check_env(PointFourRoomsEnv(), skip_render_check=True)


def test_compute_reward_is_vectorised_and_equals_the_step_reward():
    env = PointFourRoomsEnv()
    obs, _ = env.reset(seed=0)
    achieved, desired, rewards = [], [], []
    for _ in range(50):
        obs, r, *_ = env.step(env.action_space.sample())
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        rewards.append(r)
    env.position = env.goal.copy()  # and one step that reaches the goal
    obs, r, *_ = env.step(np.zeros(2, dtype=np.float32))
    achieved.append(obs["achieved_goal"])
    desired.append(obs["desired_goal"])
    rewards.append(r)
    batch = env.compute_reward(np.array(achieved), np.array(desired), None)
    np.testing.assert_array_equal(batch, rewards)
    assert rewards[-1] == 0.0 and min(rewards) == -1.0


def test_reset_with_a_seed_is_deterministic():
    a, b = PointFourRoomsEnv(), PointFourRoomsEnv()
    for seed in (0, 1, 2):
        oa, _ = a.reset(seed=seed)
        ob, _ = b.reset(seed=seed)
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key])


def test_start_and_goal_lie_in_different_rooms():
    env = PointFourRoomsEnv()
    env.reset(seed=0)
    for _ in range(200):
        obs, _ = env.reset()
        assert room_of(obs["observation"]) != room_of(obs["desired_goal"])
        assert np.all(np.abs(obs["observation"]) >= 0.15)


def test_the_point_cannot_pass_through_a_wall():
    # y = -0.8 meets the solid lower arm of the vertical wall: pushed right, it stops at its face.
    p = np.array([-0.5, -0.8])
    for _ in range(20):
        p = move(p, np.array([0.1, 0.0]))
    assert p[0] == pytest.approx(-WALL_HALF)
    # Large steps cannot tunnel through either.
    assert move(np.array([-0.5, -0.8]), np.array([1.0, 0.0]))[0] == pytest.approx(-WALL_HALF)
    # Through the doorway (y = -0.5) it passes.
    p = np.array([-0.5, -0.5])
    for _ in range(10):
        p = move(p, np.array([0.1, 0.0]))
    assert p[0] > 0.4


def test_the_point_slides_along_a_wall_and_stays_in_the_arena():
    p = move(np.array([-0.5, -0.8]), np.array([0.6, 0.05]))
    assert p == pytest.approx([-WALL_HALF, -0.75])
    p = move(np.array([0.9, 0.9]), np.array([0.5, 0.5]))
    assert p == pytest.approx([1.0, 1.0])


def test_random_walk_never_enters_a_wall():
    env = PointFourRoomsEnv()
    env.reset(seed=3)
    for _ in range(3000):
        obs, *_ = env.step(env.action_space.sample())
        x, y = obs["observation"]
        lo, hi = DOOR_CENTRE - DOOR_HALF, DOOR_CENTRE + DOOR_HALF
        inside_cross = (abs(x) < WALL_HALF and not lo <= abs(y) <= hi) or (
            abs(y) < WALL_HALF and not lo <= abs(x) <= hi
        )
        assert not inside_cross and abs(x) <= 1.0 and abs(y) <= 1.0


def test_rejects_bad_actions_with_a_clear_error():
    env = PointFourRoomsEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))


def test_renders_walls_point_goal_and_subgoals():
    env = make_env("chac/PointFourRooms-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.unwrapped.subgoals = [np.array([0.5, 0.5])]
    frame = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8
    colours = {tuple(c) for c in frame.reshape(-1, 3)}
    assert (220, 40, 40) in colours and (0, 230, 230) in colours and (60, 60, 60) in colours


def test_describes_itself_for_hac():
    spec = hac_spec_of(make_env("chac/PointFourRooms-v0"))
    assert spec.state_dim == 2 and spec.action_dim == 2 and spec.goal_dim == 2
    np.testing.assert_array_equal(spec.subgoal_half_range, [1.0, 1.0])
    np.testing.assert_array_equal(spec.project_to_goal(np.array([0.1, 0.2])), [0.1, 0.2])


def test_import_chac_registers_the_env_ids():
    code = (
        "import gymnasium as gym, chac; gym.register_envs(chac); "
        "env = gym.make('chac/PointFourRooms-v0'); "
        "print(sorted(i for i in gym.registry if i.startswith('chac/')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "chac/AntFourRooms-v0" in out.stdout and "chac/PointFourRooms-v0" in out.stdout

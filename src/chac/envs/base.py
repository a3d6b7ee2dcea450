"""The one interface through which an environment tells the hierarchy what HAC needs.

Every environment of chac is a Gymnasium goal environment (observation dict with ``observation``,
``achieved_goal`` and ``desired_goal``; a vectorised ``compute_reward``) that also describes:

- the projection of a state onto the end-goal space and onto the subgoal space,
- the subgoal bounds (offset + half-range per dimension), which are the action space of every level > 0,
- the per-dimension thresholds under which an end goal or a subgoal counts as reached.

The agent reads all of this from a :class:`HACSpec`, so it has no environment-specific code.

:class:`HookedGoalEnv` holds the one ``reset`` and the one ``step`` of chac's own envs, and
:func:`goal_observation_space` builds every env's observation space: a task supplies only the hooks
listed on :class:`HookedGoalEnv` (how an episode starts, what an action does, what the state is).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

GOAL_RGB = (220, 40, 40)
"""Colour of the end-goal marker in every env's frames (red)."""
SUBGOAL_RGB = ((0, 230, 230), (40, 190, 60), (200, 40, 200))
"""Colours of the subgoal markers of levels 0, 1, 2 (cyan, green, magenta), the same in every env:
the subgoal that level is pursuing, i.e. the one the level above proposed. No robot part of a chac
env has a colour near them (tests/test_mujoco_envs.py); docs/environments.md lists them."""


def goal_reached(achieved: np.ndarray, desired: np.ndarray, threshold: np.ndarray) -> np.ndarray:
    """True where every dimension is within its threshold: |desired_j - achieved_j| <= threshold_j.

    Works on single goals and on batches (the last axis holds the goal dimensions).
    """
    return np.all(np.abs(np.asarray(desired) - np.asarray(achieved)) <= threshold, axis=-1)


def sparse_reward(achieved: np.ndarray, desired: np.ndarray, threshold: np.ndarray) -> np.ndarray:
    """The extrinsic reward of HAC: 0 where the goal is reached, -1 elsewhere (vectorised)."""
    return goal_reached(achieved, desired, threshold).astype(np.float32) - 1.0


def goal_observation_space(state_dim: int, goal_dim: int, bound: float = np.inf) -> spaces.Dict:
    """A goal env's observation space: the flat state and the achieved and desired goals, float64
    boxes within +-``bound`` (unbounded unless the task confines them, as PointFourRooms does)."""
    state = spaces.Box(-bound, bound, shape=(state_dim,), dtype=np.float64)
    goal = spaces.Box(-bound, bound, shape=(goal_dim,), dtype=np.float64)
    return spaces.Dict({"observation": state, "achieved_goal": goal, "desired_goal": goal})


@dataclass(frozen=True)
class HACSpec:
    """What the hierarchy needs to know about a goal environment."""

    state_dim: int
    """Length of the flat state vector (the ``observation`` entry of the observation dict)."""
    action_low: np.ndarray
    """Lower bound of each primitive action dimension (level 0's action space)."""
    action_high: np.ndarray
    """Upper bound of each primitive action dimension."""
    subgoal_offset: np.ndarray
    """Centre of the subgoal space per dimension (the action space of every level above 0)."""
    subgoal_half_range: np.ndarray
    """Half-width of the subgoal space per dimension."""
    goal_threshold: np.ndarray
    """Per-dimension distance under which the end goal counts as reached."""
    subgoal_threshold: np.ndarray
    """Per-dimension distance under which a subgoal counts as reached."""
    project_to_goal: Callable[[np.ndarray], np.ndarray]
    """Maps a state to the end-goal space (what the top level's goal is compared with)."""
    project_to_subgoal: Callable[[np.ndarray], np.ndarray]
    """Maps a state to the subgoal space (what a lower level's goal is compared with)."""
    state_offset: np.ndarray | None = None
    """Centre of the states' usual range per dimension (``input_norm = "bounds"``); None: 0."""
    state_half_range: np.ndarray | None = None
    """Half-width of the states' usual range per dimension; None: 1 (the state is not scaled)."""
    goal_offset: np.ndarray | None = None
    """Centre of the end-goal space per dimension; None: 0."""
    goal_half_range: np.ndarray | None = None
    """Half-width of the end-goal space per dimension; None: 1."""

    @property
    def action_dim(self) -> int:
        return int(self.action_low.shape[0])

    @property
    def goal_dim(self) -> int:
        return int(self.goal_threshold.shape[0])

    @property
    def subgoal_dim(self) -> int:
        return int(self.subgoal_offset.shape[0])

    def __post_init__(self) -> None:
        # Fill the input bounds an env does not declare with the identity (offset 0, half-range 1).
        for name, dim, fill in (
            ("state_offset", self.state_dim, 0.0),
            ("state_half_range", self.state_dim, 1.0),
            ("goal_offset", self.goal_dim, 0.0),
            ("goal_half_range", self.goal_dim, 1.0),
        ):
            value = getattr(self, name)
            value = np.full(dim, fill) if value is None else np.asarray(value, dtype=np.float64)
            if value.shape != (dim,) or not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be {dim} finite numbers, got {value}")
            object.__setattr__(self, name, value)
        if np.any(self.state_half_range <= 0) or np.any(self.goal_half_range <= 0):
            raise ValueError("every state and goal half-range must be positive")
        if self.subgoal_threshold.shape != self.subgoal_offset.shape:
            raise ValueError("subgoal thresholds and subgoal bounds must have the same length")
        if self.subgoal_half_range.shape != self.subgoal_offset.shape:
            raise ValueError("subgoal offset and half-range must have the same length")
        if np.any(self.subgoal_half_range <= 0):
            raise ValueError("every subgoal half-range must be positive")
        if np.any(self.action_high <= self.action_low):
            raise ValueError("every action upper bound must exceed its lower bound")


class HACGoalEnv(gym.Env):
    """Base of chac's environments: a Gymnasium goal env that also describes itself for HAC.

    Subclasses set ``observation_space``, ``action_space``, the four arrays below, and implement
    :meth:`project_to_goal`, :meth:`project_to_subgoal`, ``reset`` and ``step``; chac's own envs get
    ``reset`` and ``step`` from :class:`HookedGoalEnv`.
    """

    goal_threshold: np.ndarray
    subgoal_threshold: np.ndarray
    subgoal_offset: np.ndarray
    subgoal_half_range: np.ndarray
    # The usual range of the state and of the end goal, which ``input_norm = "bounds"`` scales the
    # networks' inputs by; an env that leaves them None gets offset 0 and half-range 1 (no scaling).
    state_offset: np.ndarray | None = None
    state_half_range: np.ndarray | None = None
    goal_offset: np.ndarray | None = None
    goal_half_range: np.ndarray | None = None

    def project_to_goal(self, state: np.ndarray) -> np.ndarray:
        """The end-goal part of a state (or of a batch of states, along the last axis)."""
        raise NotImplementedError

    def set_input_bounds_from_subgoals(
        self, subgoal_dim_of_state: Mapping[int, int], subgoal_dim_of_goal: Sequence[int]
    ) -> None:
        """Declare the state and end-goal ranges (what ``input_norm = "bounds"`` scales by) from the
        subgoal bounds: state dimension i gets the range of subgoal dimension
        ``subgoal_dim_of_state[i]`` (other state dimensions are left unscaled), end-goal dimension j
        that of ``subgoal_dim_of_goal[j]``. Call it once the observation space and subgoal bounds
        are set."""
        state_dim = int(self.observation_space["observation"].shape[0])
        self.state_offset, self.state_half_range = np.zeros(state_dim), np.ones(state_dim)
        for i, j in subgoal_dim_of_state.items():
            self.state_offset[i] = self.subgoal_offset[j]
            self.state_half_range[i] = self.subgoal_half_range[j]
        index = list(subgoal_dim_of_goal)
        self.goal_offset = np.asarray(self.subgoal_offset, dtype=np.float64)[index]
        self.goal_half_range = np.asarray(self.subgoal_half_range, dtype=np.float64)[index]

    def project_to_subgoal(self, state: np.ndarray) -> np.ndarray:
        """The subgoal part of a state (or of a batch of states, along the last axis)."""
        raise NotImplementedError

    def checked_action(self, action: np.ndarray) -> np.ndarray:
        """The action as float64, clipped to the action space; a clear ValueError for a wrong
        shape or a NaN/inf (which would otherwise reach the simulator)."""
        action = np.asarray(action, dtype=np.float64)
        space = self.action_space
        if action.shape != space.shape:
            raise ValueError(f"action must have shape {space.shape}, got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite, got {action}")
        return np.clip(action, space.low, space.high)

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray:
        """0 where every dimension is within the end-goal threshold, -1 elsewhere; vectorised."""
        return sparse_reward(achieved_goal, desired_goal, self.goal_threshold)

    def hac_spec(self) -> HACSpec:
        """Everything the hierarchy needs, in one object."""
        return HACSpec(
            state_dim=int(self.observation_space["observation"].shape[0]),
            action_low=np.asarray(self.action_space.low, dtype=np.float64),
            action_high=np.asarray(self.action_space.high, dtype=np.float64),
            subgoal_offset=np.asarray(self.subgoal_offset, dtype=np.float64),
            subgoal_half_range=np.asarray(self.subgoal_half_range, dtype=np.float64),
            goal_threshold=np.asarray(self.goal_threshold, dtype=np.float64),
            subgoal_threshold=np.asarray(self.subgoal_threshold, dtype=np.float64),
            project_to_goal=self.project_to_goal,
            project_to_subgoal=self.project_to_subgoal,
            state_offset=self.state_offset,
            state_half_range=self.state_half_range,
            goal_offset=self.goal_offset,
            goal_half_range=self.goal_half_range,
        )


class HookedGoalEnv(HACGoalEnv):
    """Base of chac's own envs: the one ``reset`` and the one ``step``, built from small hooks.

    Subclasses set ``observation_space`` (with :func:`goal_observation_space`), ``action_space``,
    the thresholds and subgoal bounds, ``goal`` and ``subgoals``, and provide the hooks under "what
    a subclass provides". A reset seeds ``np_random``, starts an episode (:meth:`_start_episode`)
    and clears the subgoals; a step validates and clips the action, applies it
    (:meth:`_apply_action`), advances the world (:meth:`_simulate`) and returns the observation,
    the sparse reward and :meth:`_step_info`, never terminating or truncating.
    """

    goal: np.ndarray
    """The end goal of the current episode (the observation's ``desired_goal``)."""
    subgoals: list[np.ndarray]
    """Subgoals to draw in rendered frames, lowest level first (set by the agent)."""

    # --- what a subclass provides (besides the projections) --------------------------------------
    def state(self) -> np.ndarray:
        """The flat state vector now: the observation's ``observation`` entry."""
        raise NotImplementedError

    def _start_episode(self) -> np.ndarray:
        """Put the task at a new episode's start, drawn with ``self.np_random``; return its end goal."""
        raise NotImplementedError

    def _apply_action(self, action: np.ndarray) -> None:
        """Carry out an action, already validated and clipped to the action space."""
        raise NotImplementedError

    def _simulate(self) -> None:
        """Advance the world by one action's time once the action is applied (kinematic tasks: nothing)."""

    def _step_info(self, reward: float) -> dict[str, Any]:
        """The info of a step with this reward: ``is_success``, and what a simulator has to report."""
        return {"is_success": reward == 0.0}

    # --- the episode ----------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        self.goal = np.asarray(self._start_episode(), dtype=np.float64)
        self.subgoals = []
        return self._obs(), {"is_success": False}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        self._apply_action(self.checked_action(action))
        self._simulate()
        obs = self._obs()
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"]))
        return obs, reward, False, False, self._step_info(reward)

    def _obs(self) -> dict[str, np.ndarray]:
        """The goal-env observation now; each entry is an array of its own."""
        state = self.state()
        return {
            "observation": state,
            "achieved_goal": np.array(self.project_to_goal(state), dtype=np.float64),
            "desired_goal": self.goal.copy(),
        }


def hac_spec_of(env: gym.Env) -> HACSpec:
    """The :class:`HACSpec` of an environment, looking through Gymnasium wrappers."""
    base = env.unwrapped
    if not isinstance(base, HACGoalEnv):
        raise TypeError(
            f"{type(base).__name__} does not describe its subgoal space and thresholds "
            "(it is not a chac.envs.HACGoalEnv)"
        )
    return base.hac_spec()

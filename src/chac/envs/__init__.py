"""chac's environments, registered with Gymnasium, and their per-environment presets."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from chac.envs.base import HACGoalEnv, HACSpec, goal_reached, hac_spec_of, sparse_reward

__all__ = [
    "HACGoalEnv",
    "HACSpec",
    "PRESETS",
    "goal_reached",
    "hac_spec_of",
    "make_env",
    "make_hac_env",
    "preset_for",
    "sparse_reward",
]

PRESETS: dict[str, dict[str, Any]] = {
    # Small and fast: learned to >= 0.9 test success in about a minute on one core.
    "chac/PointFourRooms-v0": {
        "levels": 2,
        "time_scales": (10, 10),
        "train_episodes": 20,
        "test_episodes": 25,
        "pretrain_episodes": 10,
        "batch_size": 256,
        "forward_model_hidden": (64, 64),
        "epochs": 30,
    },
}
"""Per-environment settings that replace the defaults; the command line overrides them."""

_REGISTERED = {
    "chac/PointFourRooms-v0": "chac.envs.point_four_rooms:PointFourRoomsEnv",
}
for _env_id, _entry_point in _REGISTERED.items():
    if _env_id not in gym.registry:
        gym.register(id=_env_id, entry_point=_entry_point)


def preset_for(env_id: str) -> dict[str, Any]:
    """The preset of an env id (empty for ids without one)."""
    return dict(PRESETS.get(env_id, {}))


class UnknownEnvError(ValueError):
    """The env id is not registered."""


def make_hac_env(config: Any, render_mode: str | None = None) -> tuple[gym.Env, HACSpec]:
    """The environment of a run and its :class:`HACSpec`.

    ``config`` is a :class:`chac.config.TrainConfig`. Problems the user can fix (unknown id, an env
    that does not describe what HAC needs) raise :class:`chac.config.ConfigError` with one line.
    """
    from chac.config import ConfigError

    kwargs = {} if render_mode is None else {"render_mode": render_mode}
    try:
        env = make_env(config.env, **kwargs)
    except UnknownEnvError as e:
        raise ConfigError(str(e)) from None
    try:
        spec = hac_spec_of(env)
    except TypeError as e:
        raise ConfigError(f"env {config.env!r} cannot be trained with HAC: {e}") from None
    return env, spec


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """``gym.make`` with a one-line error for ids Gymnasium does not know."""
    if env_id not in gym.registry:
        known = ", ".join(sorted(i for i in gym.registry if i.startswith("chac/")))
        raise UnknownEnvError(f"unknown env id {env_id!r} (chac's own: {known})")
    # Our goal envs have no time limit of their own: the hierarchy bounds each episode.
    return gym.make(env_id, disable_env_checker=True, **kwargs)

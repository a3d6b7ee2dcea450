"""The two floors of a training run's cost, shared by the benchmark scripts.

- :func:`physics_floor`: a bare ``mj_step`` loop on the env's own model doing a given number of
  physics steps (``substeps`` per action, controls drawn beforehand), nothing else.
- :func:`update_floor`: the same gradient updates as a level of chac (critic, actor and, with
  curiosity, forward model; the same shapes, batch and Adam settings) written as the plainest tight
  PyTorch loop over a pre-filled buffer: no replay class, no statistics, no checks. Its forward
  model's prediction serves both the curiosity and the model's loss, as in chac, so the floor does
  no work chac skips.

Also :func:`machine`, the facts printed with every benchmark line, :func:`updating_trainer` and
:func:`warm_up`.
"""

from __future__ import annotations

import os
import platform
import time

import mujoco
import numpy as np
import torch
from torch import nn


def machine() -> dict[str, object]:
    """What the numbers were measured on (printed with every JSON line)."""
    return {
        "cpu": platform.processor() or platform.machine(),
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "load_1min": round(os.getloadavg()[0], 2),
        "torch": torch.__version__,
        "mujoco": mujoco.__version__,
    }


def updating_trainer(env_id: str, eta: float, runs_dir: str, trainer_cls=None, **overrides):
    """A quiet trainer (``trainer_cls``, default ``chac.trainer.Trainer``) with ``env_id``'s preset in
    which every level updates from the first episode (no pre-training episodes, ``min_buffer`` 0).
    Overrides that the installed chac version has no setting for (older checkouts) are left out."""
    import dataclasses

    from chac.config import TrainConfig, resolve
    from chac.trainer import Trainer

    known = {f.name for f in dataclasses.fields(TrainConfig)}
    values = {"env": env_id, "eta": eta, "pretrain_episodes": 0, "min_buffer": 0, "quiet": True}
    values.update({k: v for k, v in overrides.items() if k in known}, runs_dir=runs_dir)
    config, _ = resolve({}, values)
    return (trainer_cls or Trainer)(config)


def warm_up(trainer, episodes: int = 2) -> int:
    """Train ``episodes`` episodes, then on until the automatic side-by-side choice is made (its
    trial rounds alternate the two ways, which a steady-state timing must not include). Works with
    trainers of chac versions that have no such choice. Returns the episodes trained."""
    done = 0
    while done < episodes or getattr(getattr(trainer, "_side_by_side", None), "decided", True) is None:
        if done >= episodes + 20:
            break  # some level never gets enough replay to update: nothing to decide
        trainer.train_episode()
        done += 1
    return done


def physics_floor(env, episode_lengths: list[int], seed: int = 0) -> float:
    """Seconds a bare ``mj_step(nstep=substeps)`` loop takes for episodes of these lengths.

    Each episode starts from the state ``env.reset`` gives (the reset is not timed), so the bare
    loop meets the contacts the run met; controls are uniform in the actuator ranges, drawn beforehand.
    """
    base = env.unwrapped
    model, substeps = base.model, base.substeps
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    elapsed = 0.0
    for episode, length in enumerate(episode_lengths):
        env.reset(seed=seed + episode)
        data.qpos[:], data.qvel[:] = base.data.qpos, base.data.qvel
        mujoco.mj_forward(model, data)
        controls = rng.uniform(low, high, size=(length, model.nu))
        start = time.perf_counter()
        for ctrl in controls:
            data.ctrl[:] = ctrl
            mujoco.mj_step(model, data, nstep=substeps)
        elapsed += time.perf_counter() - start
    return elapsed


def _mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_dim, width), nn.ReLU()]
        in_dim = width
    return nn.Sequential(*layers, nn.Linear(in_dim, out_dim))


def update_floor(
    state_dim: int,
    goal_dim: int,
    action_dim: int,
    n_updates: int,
    curious: bool,
    batch_size: int = 1024,
    hidden: tuple[int, ...] = (64, 64, 64),
    forward_model_hidden: tuple[int, ...] = (256, 256, 256),
    horizon: int = 27,
    eta: float = 0.5,
    gamma: float = 0.98,
    capacity: int = 20_000,
    seed: int = 0,
) -> float:
    """Seconds ``n_updates`` plain DDPG(+forward model) updates of one level take in a tight loop."""
    gen = torch.Generator().manual_seed(seed)
    actor = _mlp(state_dim + goal_dim, hidden, action_dim)
    critic = _mlp(state_dim + goal_dim + action_dim, hidden, 1)
    actor_optim = torch.optim.Adam(actor.parameters(), lr=1e-3)
    critic_optim = torch.optim.Adam(critic.parameters(), lr=1e-3)
    if curious:
        model = _mlp(state_dim + action_dim, forward_model_hidden, state_dim)
        model_optim = torch.optim.Adam(model.parameters(), lr=1e-3)
    states = torch.randn(capacity, state_dim, generator=gen)
    actions = torch.rand(capacity, action_dim, generator=gen) * 2 - 1
    rewards = -torch.randint(0, 2, (capacity,), generator=gen).float()
    next_states = states + 0.1 * torch.randn(capacity, state_dim, generator=gen)
    goals = torch.randn(capacity, goal_dim, generator=gen)
    dones = (rewards == 0).float()
    err_min, err_max = float("inf"), float("-inf")

    def pi(s: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        return torch.tanh(actor(torch.cat([s, g], -1)))

    def q(s: torch.Tensor, g: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(critic(torch.cat([s, g, a], -1)).squeeze(-1) - 6.0) * -horizon

    start = time.perf_counter()
    for _ in range(n_updates):
        idx = torch.randint(0, capacity, (batch_size,), generator=gen)
        s, a, r, s2, g, d = states[idx], actions[idx], rewards[idx], next_states[idx], goals[idx], dones[idx]
        if curious:
            predicted = model(torch.cat([s, a], -1))
            err = ((s2 - predicted.detach()) ** 2).mean(-1) / 2
            err_min, err_max = min(err_min, float(err.min())), max(err_max, float(err.max()))
            r_c = ((err - err_min) / (err_max - err_min + 1e-12) - 1).clamp(-1, 0)
            r = eta * r + (1 - eta) * r_c
        with torch.no_grad():
            target = (r + gamma * q(s2, g, pi(s2, g)) * (1 - d)).clamp(-horizon, 0)
        critic_loss = ((q(s, g, a) - target) ** 2).mean()
        critic_optim.zero_grad(set_to_none=True)
        critic_loss.backward()
        critic_optim.step()
        critic.requires_grad_(False)
        actor_loss = -q(s, g, pi(s, g)).mean()
        actor_optim.zero_grad(set_to_none=True)
        actor_loss.backward()
        actor_optim.step()
        critic.requires_grad_(True)
        if curious:
            model_loss = ((predicted - s2) ** 2).mean()
            model_optim.zero_grad(set_to_none=True)
            model_loss.backward()
            model_optim.step()
    return time.perf_counter() - start

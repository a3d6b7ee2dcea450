"""The three networks of a level: actor, bounded critic and forward model."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

Q_INIT = -0.067
"""Initial Q value of every critic (HAC's choice: a little below 0, the best return)."""


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int) -> nn.Sequential:
    """ReLU MLP; the last layer starts small so outputs begin near 0 (hence Q near Q_INIT)."""
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers += [nn.Linear(last, width), nn.ReLU()]
        last = width
    head = nn.Linear(last, out_dim)
    nn.init.uniform_(head.weight, -3e-3, 3e-3)
    nn.init.uniform_(head.bias, -3e-3, 3e-3)
    layers.append(head)
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """pi(state, goal) -> action in [offset - half_range, offset + half_range] via tanh."""

    def __init__(
        self,
        state_dim: int,
        goal_dim: int,
        offset: torch.Tensor,
        half_range: torch.Tensor,
        hidden: Sequence[int] = (64, 64, 64),
    ):
        super().__init__()
        self.net = mlp(state_dim + goal_dim, hidden, offset.shape[0])
        self.register_buffer("offset", offset.clone().float())
        self.register_buffer("half_range", half_range.clone().float())
        self._linears = tuple(m for m in self.net if isinstance(m, nn.Linear))

    def forward(self, state: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(torch.cat([state, goal], dim=-1))) * self.half_range + self.offset

    @torch.inference_mode()
    def act(self, state: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """:meth:`forward` for one (state, goal) on the CPU, as float64 numpy.

        The same kernels as ``forward`` on a 1-D input (bitwise equal, tested), called directly
        and in place: the acting path runs once per primitive action, where the module calls of
        ``forward`` cost three times as much as the arithmetic.
        """
        x = torch.from_numpy(np.concatenate((state, goal)).astype(np.float32))
        *hidden, head = self._linears
        for layer in hidden:
            x = torch.addmv(layer.bias, layer.weight, x).relu_()
        x = torch.addmv(head.bias, head.weight, x).tanh_().mul_(self.half_range).add_(self.offset)
        return x.numpy().astype(np.float64)


def q_bias(horizon: int, q_init: float = Q_INIT) -> float:
    """The shift b with sigmoid(0 + b) * (-horizon) = q_init: b = -ln(horizon / -q_init - 1)."""
    return -math.log(horizon / -q_init - 1.0)


class Critic(nn.Module):
    """Q(state, goal, action) squashed to [-horizon, 0]: sigmoid(x + b) * (-horizon).

    A level can collect at most -1 per attempt for ``horizon`` attempts (or the -horizon
    subgoal-testing penalty), so no true Q lies outside [-horizon, 0].
    """

    def __init__(
        self,
        state_dim: int,
        goal_dim: int,
        action_dim: int,
        horizon: int,
        hidden: Sequence[int] = (64, 64, 64),
    ):
        super().__init__()
        self.net = mlp(state_dim + goal_dim + action_dim, hidden, 1)
        self.horizon = float(horizon)
        self.bias = q_bias(horizon)

    def forward(self, state: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        x = self.net(torch.cat([state, goal, action], dim=-1)).squeeze(-1)
        return torch.sigmoid(x + self.bias) * -self.horizon


class ForwardModel(nn.Module):
    """f(state, action) -> predicted next state (linear output), CHAC's source of curiosity.

    At a level above 0 the "action" is the (hindsight) subgoal and the next state is the state
    after the level below finished its attempt.
    """

    def __init__(self, state_dim: int, action_dim: int, hidden: Sequence[int] = (256, 256, 256)):
        super().__init__()
        self.net = mlp(state_dim + action_dim, hidden, state_dim)
        # The small head suits Q; a forward model predicts states of any scale, so use the default.
        self.net[-1].reset_parameters()

    def forward(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([state, action], dim=-1))

    def prediction_error(
        self, state: torch.Tensor, action: torch.Tensor, next_state: torch.Tensor
    ) -> torch.Tensor:
        """Per-transition raw surprise: mean over state dims of (s' - f(s, a))^2 / 2."""
        return surprise(self(state, action), next_state)


def surprise(predicted_next: torch.Tensor, next_state: torch.Tensor) -> torch.Tensor:
    """Per-transition raw surprise of a forward model's prediction: mean of (s' - f(s, a))^2 / 2."""
    return ((next_state - predicted_next) ** 2).mean(dim=-1) / 2.0

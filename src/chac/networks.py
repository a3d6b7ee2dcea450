"""The three networks of a level: actor, bounded critic and forward model.

Each network has two ways to run. ``forward`` is the plain module call (acting, evaluation, and
the critic's target). ``forward_for_grad`` and ``backward`` are the training steps' path: the
forward pass keeps what its backward pass needs, and the backward pass writes the parameter
gradients into ``p.grad`` in place (see :class:`chac.optim.FlatAdam`), by calling the kernels that
autograd itself would (:class:`Linears`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

aten = torch.ops.aten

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


class Linears:
    """The forward and backward passes of an :func:`mlp`, written out for the training steps.

    At chac's sizes (batch 1024, 64-wide layers) autograd's recording and replaying of the graph
    costs about as much as the arithmetic. These are the kernels autograd runs for
    ``Linear``/``ReLU`` (``addmm`` forward; ``mm`` and ``sum`` for the gradients;
    ``threshold_backward`` for ReLU), called directly, so the results are bitwise autograd's
    (tests/test_speed_equivalence.py compares them, and whole updates, with autograd).
    """

    def __init__(self, net: nn.Sequential):
        self.layers = tuple(m for m in net if isinstance(m, nn.Linear))
        # The passes below are those of mlp()'s shape: Linear, ReLU, ..., Linear, with biases.
        kinds = [type(m) for m in net]
        expected = [nn.Linear, nn.ReLU] * (len(self.layers) - 1) + [nn.Linear]
        if kinds != expected or any(layer.bias is None for layer in self.layers):
            raise ValueError(f"Linears needs Linear/ReLU layers with biases, as mlp() builds, not {kinds}")

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """The output and the input of every layer (which the backward pass needs)."""
        inputs = []
        *hidden, head = self.layers
        for layer in hidden:
            inputs.append(x)
            x = torch.addmm(layer.bias, x, layer.weight.t()).relu_()
        inputs.append(x)
        return torch.addmm(head.bias, x, head.weight.t()), inputs

    def backward(
        self,
        grad_out: torch.Tensor,
        inputs: list[torch.Tensor],
        weights: bool = True,
        input_grad: bool = False,
    ) -> torch.Tensor | None:
        """Write d(loss)/d(parameters) into each ``p.grad`` (if ``weights``); return d(loss)/d(input)
        if ``input_grad``. ``grad_out`` is d(loss)/d(output).

        The gradients are written in place, into tensors that must exist (:class:`chac.optim.FlatAdam`
        makes them views of its flat gradient), so that no step reads a stale one.
        """
        if not (weights or input_grad):
            raise ValueError("Linears.backward with neither weights nor input_grad computes nothing")
        grad = grad_out
        for i in range(len(self.layers) - 1, -1, -1):
            layer, x = self.layers[i], inputs[i]
            if weights:
                if layer.weight.grad is None or layer.bias.grad is None:
                    raise RuntimeError("Linears.backward writes into p.grad, which is None: allocate it")
                torch.mm(grad.t(), x, out=layer.weight.grad)
                torch.sum(grad, 0, out=layer.bias.grad)
            if i == 0 and not input_grad:
                return None
            grad = grad.mm(layer.weight)
            if i > 0:  # through the ReLU whose output is this layer's input
                grad = aten.threshold_backward(grad, x, 0)
        return grad


class ActorSaved(NamedTuple):
    """What :meth:`Actor.backward` needs from :meth:`Actor.forward_for_grad`."""

    inputs: list[torch.Tensor]
    tanh_out: torch.Tensor


class CriticSaved(NamedTuple):
    """What :meth:`Critic.backward` needs from :meth:`Critic.forward_for_grad`."""

    inputs: list[torch.Tensor]
    sigmoid_out: torch.Tensor
    action_dim: int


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
        self.linears = Linears(self.net)

    def forward(self, state: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(torch.cat([state, goal], dim=-1))) * self.half_range + self.offset

    def forward_for_grad(self, state: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, ActorSaved]:
        """:meth:`forward` on a batch, and what :meth:`backward` needs."""
        out, inputs = self.linears.forward(torch.cat([state, goal], dim=-1))
        tanh_out = torch.tanh(out)
        return tanh_out * self.half_range + self.offset, ActorSaved(inputs, tanh_out)

    def backward(self, grad_action: torch.Tensor, saved: ActorSaved) -> None:
        """Write d(loss)/d(parameters) into ``p.grad``, given d(loss)/d(action)."""
        grad_out = aten.tanh_backward(grad_action * self.half_range, saved.tanh_out)
        self.linears.backward(grad_out, saved.inputs)

    @torch.inference_mode()
    def act(self, state: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """:meth:`forward` for one (state, goal) on the CPU, as float64 numpy.

        The same kernels as ``forward`` on a 1-D input (bitwise equal, tested), called directly
        and in place: the acting path runs once per primitive action, where the module calls of
        ``forward`` cost three times as much as the arithmetic.
        """
        x = torch.from_numpy(np.concatenate((state, goal)).astype(np.float32))
        *hidden, head = self.linears.layers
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
        self.linears = Linears(self.net)

    def forward(self, state: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        x = self.net(torch.cat([state, goal, action], dim=-1)).squeeze(-1)
        return torch.sigmoid(x + self.bias) * -self.horizon

    def forward_for_grad(
        self, state: torch.Tensor, goal: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, CriticSaved]:
        """:meth:`forward` on a batch, and what :meth:`backward` needs."""
        out, inputs = self.linears.forward(torch.cat([state, goal, action], dim=-1))
        sigmoid_out = torch.sigmoid(out.squeeze(-1) + self.bias)
        return sigmoid_out * -self.horizon, CriticSaved(inputs, sigmoid_out, action.shape[-1])

    def backward(self, grad_q: torch.Tensor, saved: CriticSaved, weights: bool = True) -> torch.Tensor | None:
        """Write d(loss)/d(parameters) into ``p.grad`` (if ``weights``), given d(loss)/d(Q); without
        ``weights`` return d(loss)/d(action) instead (the actor's update)."""
        grad_out = aten.sigmoid_backward(grad_q * -self.horizon, saved.sigmoid_out).unsqueeze(-1)
        grad_input = self.linears.backward(grad_out, saved.inputs, weights=weights, input_grad=not weights)
        return None if grad_input is None else grad_input[:, -saved.action_dim :]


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
        self.linears = Linears(self.net)

    def forward(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([state, action], dim=-1))

    def forward_for_grad(
        self, state: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """:meth:`forward` on a batch, and what :meth:`backward` needs (every layer's input)."""
        return self.linears.forward(torch.cat([state, action], dim=-1))

    def backward(self, grad_predicted: torch.Tensor, saved: list[torch.Tensor]) -> None:
        """Write d(loss)/d(parameters) into ``p.grad``, given d(loss)/d(predicted next state)."""
        self.linears.backward(grad_predicted, saved)

    def prediction_error(
        self, state: torch.Tensor, action: torch.Tensor, next_state: torch.Tensor
    ) -> torch.Tensor:
        """Per-transition raw surprise: mean over state dims of (s' - f(s, a))^2 / 2."""
        return surprise(self(state, action), next_state)


def surprise(predicted_next: torch.Tensor, next_state: torch.Tensor) -> torch.Tensor:
    """Per-transition raw surprise of a forward model's prediction: mean of (s' - f(s, a))^2 / 2."""
    return ((next_state - predicted_next) ** 2).mean(dim=-1) / 2.0

"""The losses of one level's actor, critic and forward model."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def critic_target(
    reward: torch.Tensor,
    next_q: torch.Tensor,
    done: torch.Tensor,
    gamma: float,
    horizon: int,
) -> torch.Tensor:
    """r + gamma * Q(s', pi(s')) * (1 - done), clipped to the reachable range [-horizon, 0]."""
    return (reward + gamma * next_q * (1.0 - done)).clamp(-float(horizon), 0.0)


def critic_loss(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared TD error (no target network, as in both reference implementations)."""
    return F.mse_loss(q, target)


def actor_loss(q_of_policy: torch.Tensor) -> torch.Tensor:
    """DDPG's deterministic policy gradient: maximise Q(s, g, pi(s, g))."""
    return -q_of_policy.mean()


def action_penalty(action: torch.Tensor, offset: torch.Tensor, half_range: torch.Tensor) -> torch.Tensor:
    """Mean squared action in units of the half-range (OpenAI baselines' HER adds it to the actor
    loss, weight 1, to keep tanh from saturating); chac adds it only when --action-l2 > 0."""
    return (((action - offset) / half_range) ** 2).mean()


def forward_model_loss(predicted_next: torch.Tensor, next_state: torch.Tensor) -> torch.Tensor:
    """Mean squared error of the predicted next state."""
    return F.mse_loss(predicted_next, next_state)


# --- their gradients, for the hand-written backward passes (chac.networks.Linears) ---------------
# Each runs the same operations, in the same order, as autograd's backward of the loss above, so
# the updates are bitwise autograd's.

MEAN_REDUCTION = 1
"""ATen's code for reduction="mean" (``mse_loss_backward`` takes the code, not the name)."""


def _mse_loss_grad(predicted: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """d(F.mse_loss(predicted, target))/d(predicted)."""
    return torch.ops.aten.mse_loss_backward(predicted.new_ones(()), predicted, target, MEAN_REDUCTION)


def critic_loss_grad(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """d(critic_loss)/d(q)."""
    return _mse_loss_grad(q, target)


def actor_loss_grad(q_of_policy: torch.Tensor) -> torch.Tensor:
    """d(actor_loss)/d(q): -1/n for each of the n transitions."""
    return torch.full_like(q_of_policy, -1.0) / q_of_policy.numel()


def action_penalty_grad(
    action: torch.Tensor, offset: torch.Tensor, half_range: torch.Tensor, weight: float
) -> torch.Tensor:
    """d(weight * action_penalty)/d(action)."""
    grad = torch.full_like(action, weight) / action.numel()
    return grad * (2.0 * ((action - offset) / half_range)) / half_range


def forward_model_loss_grad(predicted_next: torch.Tensor, next_state: torch.Tensor) -> torch.Tensor:
    """d(forward_model_loss)/d(predicted_next)."""
    return _mse_loss_grad(predicted_next, next_state)

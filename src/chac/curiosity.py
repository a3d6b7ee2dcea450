"""CHAC's curiosity: normalise the forward model's surprise and mix it with the extrinsic reward.

The forward model itself is :class:`chac.networks.ForwardModel`; this module holds what turns its
prediction error into a reward.
"""

from __future__ import annotations

import torch


class CuriosityNormaliser:
    """Maps raw prediction errors to r_c in [-1, 0] by the min/max of every error seen so far.

    r_c = (err - err_min) / (err_max - err_min) - 1: the most surprising transition seen gets ~0,
    the least surprising ~ -1, the same range as the extrinsic reward. The history never freezes
    (the original code stopped updating it once the buffer's capacity of errors had been seen).
    """

    def __init__(self) -> None:
        self.err_min = float("inf")
        """Smallest raw error seen so far."""
        self.err_max = float("-inf")
        """Largest raw error seen so far."""

    def update(self, errors: torch.Tensor) -> None:
        """Fold a batch of raw errors into the history."""
        self.err_min = min(self.err_min, float(errors.min()))
        self.err_max = max(self.err_max, float(errors.max()))

    def normalise(self, errors: torch.Tensor) -> torch.Tensor:
        """r_c of each error, clipped to [-1, 0]; all -1 while the history has no spread."""
        spread = self.err_max - self.err_min
        if not spread > 0.0:
            return torch.full_like(errors, -1.0)
        return ((errors - self.err_min) / spread - 1.0).clamp(-1.0, 0.0)

    def __call__(self, errors: torch.Tensor) -> torch.Tensor:
        """Update the history with this batch, then normalise it (the order CHAC uses)."""
        self.update(errors)
        return self.normalise(errors)


def mix_rewards(extrinsic: torch.Tensor, curiosity: torch.Tensor, eta: float) -> torch.Tensor:
    """r = eta * r_e + (1 - eta) * r_c; eta = 1 returns the extrinsic rewards untouched (plain HAC)."""
    if eta == 1.0:
        return extrinsic
    return eta * extrinsic + (1.0 - eta) * curiosity

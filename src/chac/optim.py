"""Adam over one network's parameters held as views of a single flat vector.

``torch.optim.Adam(net.parameters())`` runs its nine elementwise kernels once per tensor: 8 tensors
per 3-hidden-layer network, so 72 small kernel calls per step. Adam is elementwise, so the same
kernels over the concatenation of all tensors give bitwise the same parameters (tested in
tests/test_speed_equivalence.py) in nine calls.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn


class FlatAdam:
    """``torch.optim.Adam`` for ``net``, whose parameters and gradients become views of two flat vectors.

    After construction ``p.data`` of every parameter is a view of :attr:`flat`, and ``p.grad`` a view
    of :attr:`flat_grad`: whoever computes the gradients writes them into ``p.grad`` in place, then
    calls :meth:`step`. Build it after the network has been moved to its device (moving it again
    would break the views).

    :meth:`state_dict` has the per-tensor layout of ``torch.optim.Adam(net.parameters())``, so a
    checkpoint does not depend on this layout, and :meth:`load_state_dict` reads either.
    """

    def __init__(self, net: nn.Module, lr: float):
        self.params = list(net.parameters())
        with torch.no_grad():
            self.flat = torch.cat([p.detach().reshape(-1) for p in self.params])
        self.flat_grad = torch.zeros_like(self.flat)
        self._slices: list[slice] = []
        start = 0
        for p in self.params:
            n = p.numel()
            self._slices.append(slice(start, start + n))
            p.data = self.flat[start : start + n].view_as(p)
            p.grad = self.flat_grad[start : start + n].view_as(p)
            start += n
        self.flat.requires_grad_(True)
        self.flat.grad = self.flat_grad
        self.optim = torch.optim.Adam([self.flat], lr=lr)

    def step(self) -> None:
        self.optim.step()

    def state_dict(self) -> dict[str, Any]:
        """The state ``torch.optim.Adam(net.parameters())`` would hold (its tensors are views)."""
        flat_state = self.optim.state_dict()
        group = dict(flat_state["param_groups"][0], params=list(range(len(self.params))))
        state: dict[int, dict[str, torch.Tensor]] = {}
        if 0 in flat_state["state"]:
            moments = flat_state["state"][0]
            for i, (p, part) in enumerate(zip(self.params, self._slices, strict=True)):
                state[i] = {
                    "step": moments["step"].clone(),
                    "exp_avg": moments["exp_avg"][part].view_as(p),
                    "exp_avg_sq": moments["exp_avg_sq"][part].view_as(p),
                }
        return {"state": state, "param_groups": [group]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`'s per-tensor layout (or the flat one)."""
        group = state["param_groups"][0]
        if len(group["params"]) == 1 and len(self.params) != 1:
            self.optim.load_state_dict(state)
            return
        if len(group["params"]) != len(self.params):
            expected, got = len(self.params), len(group["params"])
            raise ValueError(f"optimiser state for {got} tensors, expected {expected}")
        per_tensor = [state["state"].get(i) for i in range(len(self.params))]
        flat_state: dict[int, dict[str, torch.Tensor]] = {}
        if all(s is not None for s in per_tensor):
            steps = {float(s["step"]) for s in per_tensor}
            if len(steps) != 1:
                raise ValueError("optimiser state with different step counts per tensor")
            flat_state[0] = {
                "step": per_tensor[0]["step"].clone(),
                "exp_avg": torch.cat([s["exp_avg"].reshape(-1) for s in per_tensor]),
                "exp_avg_sq": torch.cat([s["exp_avg_sq"].reshape(-1) for s in per_tensor]),
            }
        elif any(s is not None for s in per_tensor):
            raise ValueError("optimiser state for only some of the network's tensors")
        self.optim.load_state_dict({"state": flat_state, "param_groups": [dict(group, params=[0])]})

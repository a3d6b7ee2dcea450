"""Where a run computes: the torch device named by ``--device`` and the CPU cores it may use."""

from __future__ import annotations

import os

import torch

from chac.errors import ConfigError
from chac.training import cgroups


def resolve_device(name: str) -> torch.device:
    """The torch device for --device; a clear error where CUDA is asked for but absent."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except RuntimeError:
        raise ConfigError(f"--device must be cpu, cuda, cuda:N or auto, got {name!r}") from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError(f"--device {name}: CUDA is not available on this machine")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ConfigError(f"--device {name}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    elif device.type != "cpu":
        raise ConfigError(f"--device must be cpu, cuda, cuda:N or auto, got {name!r}")
    return device


def available_cores() -> int:
    """CPU cores this process may run on: those it is pinned to (a Slurm job's, ``taskset``), no
    more than a cgroup's CPU quota (a container's ``--cpus``) gives time for."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    quota = cgroups.cpu_quota()
    return cores if quota is None else min(cores, quota)

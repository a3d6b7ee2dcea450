"""chac: Curious Hierarchical Actor-Critic (Roeder, Eppe et al., ICANN 2020) in PyTorch.

Importing chac registers its environment ids with Gymnasium (``chac/PointFourRooms-v0``,
``chac/AntFourRooms-v0``, ...), so ``gym.make`` and ``gym.register_envs(chac)`` work after it.
"""

__version__ = "0.1.0"

from chac import envs as envs  # noqa: E402  (registers the env ids)

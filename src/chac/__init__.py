"""chac: Curious Hierarchical Actor-Critic (Roeder, Eppe et al., ICANN 2020) in PyTorch."""

__version__ = "0.1.0"

"""Baselines the learned detector is measured against."""

from f3dsg.baselines.geometric import geometric_concepts

__all__ = ["geometric_concepts"]

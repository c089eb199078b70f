"""Baselines the learned detector is measured against: the geometric rule, S-Graphs+, Hydra and SghsGnn."""

from f3dsg.baselines.free_space import FreeSpace
from f3dsg.baselines.geometric import geometric_concepts
from f3dsg.baselines.hydra import hydra_concepts
from f3dsg.baselines.sghsgnn import sghsgnn_concepts
from f3dsg.baselines.sgraphs import sgraphs_concepts, sgraphs_factors, sgraphs_room_factor

__all__ = [
    "FreeSpace",
    "geometric_concepts",
    "hydra_concepts",
    "sghsgnn_concepts",
    "sgraphs_concepts",
    "sgraphs_factors",
    "sgraphs_room_factor",
]

"""Learned models: Sem-GAT (pair classes) and the Monte-Carlo dropout they share."""

from f3dsg.models.mc_dropout import MCDropout, MonteCarlo
from f3dsg.models.sem_gat import SemGAT

__all__ = ["MCDropout", "MonteCarlo", "SemGAT"]

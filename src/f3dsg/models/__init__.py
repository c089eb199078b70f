"""Learned models: Sem-GAT (pair classes), Met-GNN (centroids) and the Monte-Carlo dropout they share."""

from f3dsg.models.mc_dropout import MCDropout, MonteCarlo
from f3dsg.models.met_gnn import MetGNN
from f3dsg.models.sem_gat import SemGAT

__all__ = ["MCDropout", "MetGNN", "MonteCarlo", "SemGAT"]

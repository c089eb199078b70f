"""SghsGnn's pairwise classifier: one logit per plane pair that it is of one concept (a same-room or a same-wall
model, trained apart; ``research/reasoning_repos.md`` §2).

Two edge-aware attention hops over the SghsGnn graph (``baselines.sghsgnn.sghsgnn_graph``), each updating nodes,
``v' = ReLU(GAT(v_i, e_ij, v_j))``, and edges, ``e' = ReLU(W [v_i, e_ij, v_j])``, as its ``EGATConv`` encoder does;
then an MLP decoder on ``[v_i, v_j, e_ij, e_ji]``, the two nodes and both directions of the pair. No dropout and
no uncertainty: the original trains and infers with dropout 0, so its Monte-Carlo passes are one deterministic
pass, and that is what this baseline measures against Sem-GAT.
"""

from __future__ import annotations

import torch
from torch import nn
from torch_geometric.nn import GATv2Conv

NODE_FEATURES = 3
"""Length, n_x, n_y (``baselines.sghsgnn``)."""
EDGE_FEATURES = 3
"""Least distance between the segments, relative centre position x, y (``baselines.sghsgnn``)."""


class SghsGnnHop(nn.Module):
    """Nodes ``(N, h)`` and edges ``(E, h)`` in, the same shapes out."""

    def __init__(self, hidden: int, heads: int) -> None:
        super().__init__()
        self.attention = GATv2Conv(hidden, hidden, heads=heads, concat=False, edge_dim=hidden, add_self_loops=False)
        self.edge_update = nn.Linear(3 * hidden, hidden)

    def forward(self, v: torch.Tensor, e: torch.Tensor, edge_index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        src, dst = edge_index
        nodes = torch.relu(self.attention(v, edge_index, e))
        edges = torch.relu(self.edge_update(torch.cat([v[src], e, v[dst]], dim=1)))
        return nodes, edges


class SghsGnn(nn.Module):
    """Logits ``(P,)`` of the pairs ``pair_edges (2, P)`` (forward and backward edge of each) of a graph with nodes
    ``x (N, 3)``, edges ``edge_index (2, E)`` and edge features ``edge_attr (E, 3)``."""

    def __init__(self, hidden: int = 32, heads: int = 4, hops: int = 2, decoder: tuple[int, ...] = (64, 32)) -> None:
        super().__init__()
        self.config = {"hidden": hidden, "heads": heads, "hops": hops, "decoder": list(decoder)}
        self.node_encoder = nn.Linear(NODE_FEATURES, hidden)
        self.edge_encoder = nn.Linear(EDGE_FEATURES, hidden)
        self.hops = nn.ModuleList(SghsGnnHop(hidden, heads) for _ in range(hops))
        sizes = [4 * hidden, *decoder]
        layers: list[nn.Module] = []
        for a, b in zip(sizes[:-1], sizes[1:]):
            layers += [nn.Linear(a, b), nn.ReLU()]
        self.decoder = nn.Sequential(*layers, nn.Linear(sizes[-1], 1))

    def forward(
        self, x: torch.Tensor, edge_index: torch.Tensor, edge_attr: torch.Tensor, pair_edges: torch.Tensor
    ) -> torch.Tensor:
        v, e = torch.relu(self.node_encoder(x)), torch.relu(self.edge_encoder(edge_attr))
        for hop in self.hops:
            v, e = hop(v, e, edge_index)
        forward, backward = pair_edges
        src, dst = edge_index[:, forward]
        return self.decoder(torch.cat([v[src], v[dst], e[forward], e[backward]], dim=1)).squeeze(1)

"""Rooms: greedy modularity communities of the confident same-room pairs."""

from __future__ import annotations

import networkx as nx
import numpy as np


def room_communities(pairs: np.ndarray, confidence: np.ndarray, resolution: float = 1.0) -> list[tuple[frozenset[int], float]]:
    """Communities of at least two nodes over same-room pairs weighted by confidence, each with its
    confidence: the mean confidence of the same-room pairs inside it."""
    if len(pairs) == 0:
        return []
    graph = nx.Graph()
    for (i, j), q in zip(pairs.tolist(), confidence.tolist()):
        graph.add_edge(i, j, weight=q)
    out = []
    for community in nx.community.greedy_modularity_communities(graph, weight="weight", resolution=resolution):
        if len(community) < 2:
            continue
        inside = graph.subgraph(community)
        q = float(np.mean([w for _, _, w in inside.edges(data="weight")])) if inside.number_of_edges() else 0.0
        out.append((frozenset(community), q))
    out.sort(key=lambda c: min(c[0]))
    return out

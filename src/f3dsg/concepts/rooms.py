"""Rooms from Sem-GAT's pair probabilities.

``linkage_rooms`` (the default): average-linkage agglomeration over the proximity graph. Every plane starts
as its own cluster; the two clusters whose graph pairs between them have the highest weighted mean
P(same-room) merge, again and again, while that mean is at least ``LINKAGE_THRESHOLD``. Each pair's weight
``1 / (1 + σ/ε)`` falls with how much the Monte-Carlo passes disagree on it (σ their standard deviation, ε
``SPREAD_FLOOR``; ``linkage_weights``). Why linkage and not the paper's modularity: it needs no resolution
(which splits even perfectly labelled rooms) and it weighs the evidence against a merge, the many `none`
pairs seen through an opening, where modularity sees only the few confident same-room pairs across it.

``room_communities``: greedy modularity of the confident same-room pairs (the paper's method), kept for
comparison. The threshold and ε are chosen by ``f3dsg tune`` for each shipped Sem-GAT; the alternatives tried
and their validation scores: ``docs/experiments.md`` (Rooms).
"""

from __future__ import annotations

import heapq

import networkx as nx
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from f3dsg.errors import InvalidInputError
from f3dsg.sorting import grouped

LINKAGE_THRESHOLD = 0.4
"""Least weighted mean P(same-room) over the proximity-graph pairs between two clusters for them to
merge, with the pairs weighted at ``SPREAD_FLOOR`` (chosen by ``f3dsg tune`` on validation)."""
SPREAD_FLOOR = 0.02
"""ε of ``linkage_weights``, chosen with ``LINKAGE_THRESHOLD`` on validation."""


def linkage_weights(spread: np.ndarray, floor: float) -> np.ndarray:
    """Weights ``(P,)`` of the pairs in the linkage's means from the spread σ of each pair's P(same-room) over
    the MC passes: ``1 / (1 + σ/ε)``, proportional to ``1 / (σ + ε)``. A pair on which the passes agree
    counts fully; one they dispute (σ of 0.2 against ε = 0.02: a weight of 0.09) hardly moves a merge, so
    an opening or a reflex corner that the model is unsure about no longer decides one. ``ε = inf``: all 1."""
    return 1.0 / (1.0 + np.asarray(spread, dtype=float) / floor)


def linkage_rooms(
    pairs: np.ndarray, same_room: np.ndarray, threshold: float, weights: np.ndarray | None = None
) -> list[tuple[frozenset[int], float]]:
    """Average-linkage clusters of at least two nodes over the proximity-graph ``pairs (P, 2)`` with their
    MC-mean P(same-room) ``same_room (P,)``: merge the two clusters of highest mean P(same-room) over the
    pairs between them while it is at least ``threshold`` (ties: the lowest node ids first; the detector's
    is ``LINKAGE_THRESHOLD``, for weights from ``linkage_weights`` at ``SPREAD_FLOOR``). The means are
    weighted by ``weights (P,)`` (positive; default all 1). Each room's confidence is the weighted mean
    P(same-room) over the pairs inside it, and the rooms come ordered by their least node."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    same_room = np.asarray(same_room, dtype=float).reshape(-1)
    weights = np.ones(len(same_room)) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    if not len(pairs) == len(same_room) == len(weights):
        raise InvalidInputError(
            f"linkage needs one P(same-room) and one weight per pair, got {len(pairs)} pairs, "
            f"{len(same_room)} probabilities and {len(weights)} weights"
        )
    if not np.all(np.isfinite(weights) & (weights > 0)):
        raise InvalidInputError("linkage weights must be positive and finite")
    component = np.zeros(0, dtype=np.int64)
    if len(pairs):
        node_component, inside = linkage_components(pairs, same_room, threshold)
        pairs, same_room, weights = pairs[inside], same_room[inside], weights[inside]
        component = node_component[pairs[:, 0]]
    out = agglomerated(pairs, same_room, weights, threshold, component)
    out.sort(key=lambda c: min(c[0]))
    return out


def linkage_components(pairs: np.ndarray, same_room: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """The connected component of each node ``(N,)`` over the pairs that reach ``threshold``, and which pairs lie
    inside one ``(P,)``. Two clusters can only merge if some pair between them reaches the threshold (a mean is at
    most its largest term), so clusters never grow beyond these components: the pairs between them, most of a
    building's, can be dropped before the linkage, and each component clustered on its own."""
    strong = same_room >= threshold
    n = int(pairs.max()) + 1
    _, component = connected_components(
        coo_matrix((np.ones(strong.sum()), tuple(pairs[strong].T)), shape=(n, n)), directed=False
    )
    return component, component[pairs[:, 0]] == component[pairs[:, 1]]


def agglomerated(pairs, same_room, weights, threshold, component) -> list[tuple[frozenset[int], float]]:
    """The average-linkage clusters of at least two nodes over ``pairs`` (of node rows) that lie inside linkage
    components (``component (P,)``: each pair's, from ``linkage_components``), unordered. A component whose pairs
    all reach the threshold is one cluster (every mean over its pairs does, and its pairs connect it), with the
    weighted mean of its pairs: most components, taken without the heap."""
    if not len(pairs):
        return []
    weak = np.zeros(int(component.max()) + 1, dtype=bool)
    weak[component[same_room < threshold]] = True
    strong = np.flatnonzero(~weak[component])
    strong, _, starts = grouped(strong, component[strong])
    weight = np.where(pairs[strong, 0] != pairs[strong, 1], weights[strong], 0.0)  # a node with itself: no link
    sums, totals = np.add.reduceat(weight * same_room[strong], starts), np.add.reduceat(weight, starts)
    ends = np.split(pairs[strong].reshape(-1), 2 * starts[1:]) if len(strong) else []
    whole = [
        (frozenset(nodes), s / n if n else 0.0)
        for nodes, s, n in zip(map(np.ndarray.tolist, ends), sums.tolist(), totals.tolist())
    ]
    rest = np.flatnonzero(weak[component])
    return [c for c in whole if len(c[0]) >= 2] + _agglomerated_by_heap(
        pairs[rest], same_room[rest], weights[rest], threshold
    )


def _agglomerated_by_heap(pairs, same_room, weights, threshold) -> list[tuple[frozenset[int], float]]:
    """``agglomerated`` merge by merge: a heap of the links between clusters, the highest mean first."""
    links: dict[int, dict[int, list[float]]] = {}  # cluster → neighbour cluster → [sum of w·P, sum of w]
    inner: dict[int, list[float]] = {}
    members: dict[int, set[int]] = {}
    for (i, j), p, w in zip(pairs.tolist(), same_room.tolist(), weights.tolist()):
        for a in (i, j):
            members.setdefault(a, {a})
            links.setdefault(a, {})
            inner.setdefault(a, [0.0, 0.0])
        if i == j:
            continue
        link = links[i].setdefault(j, [0.0, 0.0])
        link[0] += w * p
        link[1] += w
        links[j][i] = link
    # clusters are named by their least node; a heap entry is stale once either cluster has changed
    version = {a: 0 for a in members}
    heap = [(-s / n, a, b, 0, 0) for a in links for b, (s, n) in links[a].items() if a < b]
    heapq.heapify(heap)
    while heap:
        negative, a, b, va, vb = heapq.heappop(heap)
        if -negative < threshold:
            break
        if version.get(a) != va or version.get(b) != vb:
            continue
        # merge b into a (a < b)
        s, n = links[a].pop(b)
        del links[b][a]
        inner[a][0] += inner[b][0] + s
        inner[a][1] += inner[b][1] + n
        members[a] |= members.pop(b)
        for c, (sc, nc) in links.pop(b).items():
            del links[c][b]
            link = links[a].setdefault(c, [0.0, 0.0])
            link[0] += sc
            link[1] += nc
            links[c][a] = link
        del version[b], inner[b]
        version[a] += 1
        for c, (sc, nc) in links[a].items():
            lo, hi = min(a, c), max(a, c)
            heapq.heappush(heap, (-sc / nc, lo, hi, version[lo], version[hi]))
    return [
        (frozenset(m), inner[a][0] / inner[a][1] if inner[a][1] else 0.0) for a, m in members.items() if len(m) >= 2
    ]


def room_communities(
    pairs: np.ndarray, confidence: np.ndarray, resolution: float = 1.0
) -> list[tuple[frozenset[int], float]]:
    """Greedy modularity communities of at least two nodes over same-room pairs weighted by confidence,
    each with its confidence: the mean confidence of the same-room pairs inside it (the former default,
    ``DetectionSettings(rooms="modularity")``)."""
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

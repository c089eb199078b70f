"""Rooms from Sem-GAT's pair probabilities.

Default (``linkage_rooms``): average-linkage agglomeration over the proximity graph. Every plane starts
as its own cluster; the two clusters whose proximity-graph pairs between them have the highest mean
P(same-room) are merged, again and again, while that mean is at least ``LINKAGE_THRESHOLD``. Unlike
modularity over the confident pairs, this needs no resolution (which at 2.5 splits even a perfectly
labelled room: greedy modularity on the ground-truth same-room pairs of the proximity graph scores
0.928 room IoU on validation, connected components 0.988) and it weighs the evidence against a
merge: the many `none` pairs seen through an opening pull the mean down, where modularity sees only
the few confident same-room pairs across it; and two arms of an L that do not see each other still
join through the planes both arms see.

Chosen on the validation split (6 plans per environment + 112 R2V plans, Sem-GAT's MC probabilities
cached once per scene), scored by room plane-IoU pooled over all scenes: greedy modularity of the
confident pairs (τ_e 0.6, resolution 2.5, ``room_communities``) 0.815; the same with other edge
weights (q_e², P(same) − P(none), clipped log-odds), Louvain, label propagation or connected
components 0.718–0.828, each with some environment 0.02–0.21 worse; merging modularity communities
(resolution 2.5–10) by this linkage afterwards 0.822–0.866; average linkage from single planes at a threshold of 0.3 /
0.325 / 0.35 / 0.375 / 0.4 / 0.45 / 0.5: 0.876 / 0.876 / 0.877 / 0.880 / 0.877 / 0.869 / 0.858 (flat
over 0.3–0.4). 0.375 was the best, and no environment got worse by more than 0.001 (per set,
modularity → linkage: rect 0.843 → 0.922, l-shaped 0.923 → 0.963, eight-plane 0.838 → 0.838,
triangular 0.813 → 0.924, large-nonrect 0.774 → 0.905, non-manhattan 0.887 → 0.930, dense-office
0.802 → 0.921, mixed 0.748 → 0.842, R2V 0.815 → 0.857).

Re-tuned (``f3dsg tune``) for each shipped Sem-GAT. The narrow one (8 × 4 heads, 40 epochs) on the
k = 15 graph: 0.3 / 0.325 / 0.35 / 0.375 / 0.4 / 0.45 / 0.5 give 0.863 / 0.868 / 0.878 / 0.884 / 0.883
/ 0.878 / 0.870 (the same model trained for 30 epochs peaked at 0.45 with 0.885, and a rerun of that
at 0.45 with 0.876: the peak moves by a step or two from one training run to the next, the surface
stays flat around it). On the detection graph of k = 25 neighbours: 0.375 / 0.4 / 0.425 / 0.45 / 0.5
give 0.893 / 0.902 / 0.901 / 0.900 / 0.886, so 0.4. The shipped Sem-GAT, which max-pools its messages
over the neighbours, was best unweighted at k = 20 with 0.375 (0.904; k = 25 at 0.35–0.375: 0.906, within the tie).

Each pair's weight in the means falls with how much the MC passes disagree on it (``linkage_weights``),
chosen on 24 validation plans per environment + 112 R2V plans (``f3dsg tune``). With the former
32 / 48-wide Sem-GAT, at k = 25, ε = 0.002 and a threshold of 0.2 scored 0.928 room IoU against 0.919
for the best unweighted linkage (0.35): a disputed pair counts so little that the mean across two
clusters is set by the pairs the passes agree on, most of them near 0 or 1, so the best threshold fell.
The 64 / 96 Sem-GAT with input dropout disputed fewer pairs and wanted a softer weighting: at k = 20,
ε = 0.05 and 0.275 (0.935); at k = 15, ε = 0.02 and 0.35 (0.931) against 0.926 unweighted (0.4). The
shipped one, whose raw features are no longer dropped, is surer still and prefers a higher threshold
at the same ε = 0.05: at k = 25, 0.4 (0.950); at k = 15, 0.45 (0.943, unweighted 0.942); at k = 20,
0.45 (0.947); at k = 30, 0.35 (0.952).
"""

from __future__ import annotations

import heapq

import networkx as nx
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from f3dsg.errors import InvalidInputError

LINKAGE_THRESHOLD = 0.4
"""Least weighted mean P(same-room) over the proximity-graph pairs between two clusters for them to
merge, with the pairs weighted at ``SPREAD_FLOOR`` (chosen on validation, see above)."""
SPREAD_FLOOR = 0.05
"""ε of ``linkage_weights``, chosen with ``LINKAGE_THRESHOLD`` on validation."""


def linkage_weights(spread: np.ndarray, floor: float) -> np.ndarray:
    """Weights ``(P,)`` of the pairs in the linkage's means from the spread σ of each pair's P(same-room) over
    the MC passes: ``1 / (1 + σ/ε)``, proportional to ``1 / (σ + ε)``. A pair on which the passes agree
    counts fully; one they dispute (σ of 0.2 against ε = 0.02: a weight of 0.09) hardly moves a merge, so
    an opening or a reflex corner that the model is unsure about no longer decides one. ``ε = inf``: all 1."""
    return 1.0 / (1.0 + np.asarray(spread, dtype=float) / floor)


def linkage_rooms(pairs: np.ndarray, same_room: np.ndarray, threshold: float,
                  weights: np.ndarray | None = None) -> list[tuple[frozenset[int], float]]:
    """Average-linkage clusters of at least two nodes over the proximity-graph ``pairs (P, 2)`` with their
    MC-mean P(same-room) ``same_room (P,)``: merge the two clusters of highest mean P(same-room) over the
    pairs between them while it is at least ``threshold`` (ties: the lowest node ids first; the detector's
    is ``LINKAGE_THRESHOLD``, for weights from ``linkage_weights`` at ``SPREAD_FLOOR``). The means are
    weighted by ``weights (P,)`` (positive; default all 1). Each room's confidence is the weighted mean
    P(same-room) over the pairs inside it.

    Two clusters can only merge if some pair between them reaches ``threshold`` (a mean is at most its
    largest term), so clusters never grow beyond the connected components of those pairs: the pairs
    between components, most of a building's, are dropped before the heap sees them."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    same_room = np.asarray(same_room, dtype=float).reshape(-1)
    weights = np.ones(len(same_room)) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    if not len(pairs) == len(same_room) == len(weights):
        raise InvalidInputError(f"linkage needs one P(same-room) and one weight per pair, got {len(pairs)} pairs, "
                                f"{len(same_room)} probabilities and {len(weights)} weights")
    if not np.all(np.isfinite(weights) & (weights > 0)):
        raise InvalidInputError("linkage weights must be positive and finite")
    if len(pairs):
        strong = same_room >= threshold
        n = int(pairs.max()) + 1
        _, component = connected_components(coo_matrix((np.ones(strong.sum()), tuple(pairs[strong].T)), shape=(n, n)), directed=False)
        inside = component[pairs[:, 0]] == component[pairs[:, 1]]
        pairs, same_room, weights = pairs[inside], same_room[inside], weights[inside]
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
    out = [(frozenset(m), inner[a][0] / inner[a][1] if inner[a][1] else 0.0)
           for a, m in members.items() if len(m) >= 2]
    out.sort(key=lambda c: min(c[0]))
    return out


def room_communities(pairs: np.ndarray, confidence: np.ndarray, resolution: float = 1.0) -> list[tuple[frozenset[int], float]]:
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

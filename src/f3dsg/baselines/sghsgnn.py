"""SghsGnn rooms and walls on a plane set (``research/baselines_room_detection.md`` §3): two pairwise GNNs, then
cycle rules.

The graph links each plane to its ``KNN_NEIGHBOURS`` nearest by centre (``config/graph_reasoning.json``), both
directions of each pair, with the original inputs: per node the length and the normal (n_x, n_y), per edge the
least distance between the two segments and the relative position of the target's centre, each scaled from its
range (``LENGTH_RANGE`` …) to [0, 1]. These are world-frame features: a turned map is another input to SghsGnn,
which assumes, as S-Graphs does, that the walls run along x and y. The same-room and the same-wall model
(``models.sghsgnn``) each score every pair; a pair is positive above ``ROOM_LOGIT`` / ``WALL_LOGIT``.

Rooms (``GNNWrapper.cluster_rooms``): every simple cycle of 3 or 4 planes of the positive same-room pairs; the
node sets of the 4-cycles ranked by how many cycles give each, taken greedily while disjoint; then the 3-cycles
among the planes left. A 4-set is a room only with exactly 2 X and 2 Y planes (X: |n_x| ≥ |n_y|), centred by
S-Graphs' ``room_center``; a 3-set only as 2 parallel planes and one across, a corridor of the two parallel planes
at their mean; any other set is dropped, its planes still used. Walls: every positive same-wall pair whose planes
are both X or both Y, at the mean of their centres (which is where the centres projected onto the mid-plane
average to). Limitation, the method's own: a room is 4 planes or a corridor 2, so an L-shaped room (6 planes) is
never one room, and a room whose planes are split by the front end rarely closes a 4-cycle of its own.

Deviations: (1) the original thresholds a three-class model's same-room logit at −20, which passes nearly every
pair; with a binary model per concept (the paper's SghsGnn) the decision boundary, logit 0, is the threshold.
(2) The front end's map planes are the segments: the overlap filter and the splitting at intersections, which
turn a raw point cloud's extreme points into wall surfaces, are not repeated. (3) Rooms use all map planes, not
the latest keyframe window's.
"""

from __future__ import annotations

from collections import Counter

import networkx as nx
import numpy as np
import shapely
import torch

from f3dsg.baselines.sgraphs import PlaneSet, room_center
from f3dsg.concepts.detector import MIN_PLANES, make_concept
from f3dsg.concepts.location import Location
from f3dsg.geometry import segment_endpoints
from f3dsg.graph import PlaneGraph, knn_pairs, pair_graph
from f3dsg.models.sghsgnn import EDGE_FEATURES, NODE_FEATURES
from f3dsg.scene import ConceptGraph, Scene

KNN_NEIGHBOURS = 15
"""Neighbours per plane by centre: ``config/graph_reasoning.json``."""
LENGTH_RANGE = (1.0, 6.0)
"""Range (m) scaled to [0, 1] of the plane lengths: the original's normalisation."""
DISTANCE_RANGE = (0.0, 6.0)
"""Range (m) of the least distance between two segments."""
POSITION_RANGE = (-6.0, 6.0)
"""Range (m) of each coordinate of the relative centre position."""
ROOM_LOGIT = 0.0
"""A pair is same-room above this logit (deviation 1 of the module docstring)."""
WALL_LOGIT = 0.5
"""A pair is same-wall above this logit: ``config/same_wall_training.json``'s threshold."""
ROOM_SIZE, CORRIDOR_SIZE = 4, 3
"""Planes of the cycles that make rooms and corridors."""


def _scaled(values: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    low, high = bounds
    return (values - low) / (high - low)


def sghsgnn_graph(scene: Scene) -> PlaneGraph:
    """SghsGnn's input graph: ``x (N, 3)``, ``edge_index (2, 2P)`` (forward edges, then backward),
    ``edge_attr (2P, 3)``, ``pair_index (2, P)``, ``pair_edges (2, P)`` and ``plane_ids (N,)``, as
    ``graph.build_proximity_graph`` lays them out, so that ``graph.pair_labels`` labels it."""
    arrays = scene.arrays()
    ids, centroids = arrays["ids"], arrays["centroids"][:, :2]
    normals, lengths = arrays["normals"], arrays["lengths"]
    pairs = knn_pairs(centroids, KNN_NEIGHBOURS)
    lines = shapely.linestrings(segment_endpoints(centroids, normals, lengths)) if len(ids) else np.zeros(0)
    gaps = shapely.distance(lines[pairs[:, 0]], lines[pairs[:, 1]])
    src = np.concatenate([pairs[:, 0], pairs[:, 1]])
    dst = np.concatenate([pairs[:, 1], pairs[:, 0]])
    edges = np.column_stack(
        [_scaled(np.tile(gaps, 2), DISTANCE_RANGE), _scaled(centroids[dst] - centroids[src], POSITION_RANGE)]
    )
    nodes = np.column_stack([_scaled(lengths, LENGTH_RANGE), normals]).reshape(-1, NODE_FEATURES)
    return pair_graph(ids, nodes, pairs, edges.reshape(-1, EDGE_FEATURES))


def pair_logits(model, graph: PlaneGraph) -> np.ndarray:
    """One model's logits ``(P,)`` of the graph's pairs."""
    with torch.no_grad():
        return model.eval()(graph.x, graph.edge_index, graph.edge_attr, graph.pair_edges).numpy()


def sghsgnn_concepts(scene: Scene, room_model=None, wall_model=None) -> ConceptGraph:
    """SghsGnn's rooms (4 planes), corridors (2) and walls (2) of ``scene``, with the shipped models unless given;
    confidence 1 and the classic covariance (SghsGnn has no uncertainty)."""
    if len(scene.planes) < MIN_PLANES:
        return ConceptGraph()
    from f3dsg.models.loading import load_sghsgnn

    graph = sghsgnn_graph(scene)
    pairs = graph.pair_index.T.numpy()
    room_pairs = pairs[pair_logits(room_model or load_sghsgnn("room"), graph) > ROOM_LOGIT]
    wall_pairs = pairs[pair_logits(wall_model or load_sghsgnn("wall"), graph) > WALL_LOGIT]
    planes = PlaneSet.of(scene)
    rooms = [
        make_concept(k, [int(planes.ids[r]) for r in rows], 1.0, Location.classic(centre))
        for k, (rows, centre) in enumerate(cycle_rooms(room_pairs, planes))
    ]
    walls = [
        make_concept(
            k, [int(planes.ids[a]), int(planes.ids[b])], 1.0, Location.classic(planes.centroids[[a, b]].mean(0))
        )
        for k, (a, b) in enumerate(p for p in wall_pairs.tolist() if planes.axis[p[0]] == planes.axis[p[1]])
    ]
    return ConceptGraph(tuple(rooms), tuple(walls))


def ranked_cycles(positive: nx.Graph) -> dict[int, list[frozenset[int]]]:
    """The node sets of the simple 3- and 4-cycles of ``positive``, each size's sets most cycles first (then by
    their sorted nodes, so that the order is deterministic)."""
    counts: dict[int, Counter] = {CORRIDOR_SIZE: Counter(), ROOM_SIZE: Counter()}
    for cycle in nx.simple_cycles(positive, length_bound=ROOM_SIZE):
        if len(cycle) in counts:
            counts[len(cycle)][frozenset(cycle)] += 1
    return {size: sorted(found, key=lambda s: (-found[s], sorted(s))) for size, found in counts.items()}


def cycle_rooms(pairs: np.ndarray, planes: PlaneSet) -> list[tuple[list[int], np.ndarray]]:
    """Rooms and corridors ``(plane rows, centre (2,))`` from the positive same-room pairs ``(P, 2)`` (rows)."""
    positive = nx.Graph()
    positive.add_edges_from(pairs.tolist())
    cycles = ranked_cycles(positive)
    used: set[int] = set()
    found = []
    for size in (ROOM_SIZE, CORRIDOR_SIZE):
        for nodes in cycles[size]:
            if not used.isdisjoint(nodes):
                continue
            used |= nodes
            rows = sorted(nodes, key=lambda r: (planes.axis[r], planes.centroids[r, planes.axis[r]]))
            x_planes = [r for r in rows if planes.axis[r] == 0]
            if size == ROOM_SIZE and len(x_planes) == 2:
                found.append((rows, room_center(planes, rows)))
            elif size == CORRIDOR_SIZE and len(x_planes) in (1, 2):
                parallel = x_planes if len(x_planes) == 2 else [r for r in rows if planes.axis[r] == 1]
                found.append((parallel, planes.centroids[parallel].mean(0)))
    return found

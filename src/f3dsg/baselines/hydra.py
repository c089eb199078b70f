"""Hydra rooms on a plane set (``research/baselines_room_detection.md`` §1): places from the free space's
generalized Voronoi diagram, split where it narrows.

Hydra (MIT-SPARK/Hydra, ``RoomFinder::findRooms``, ``src/rooms/room_finder.cpp``) dilates the places graph: keeping
only edges wider than a distance d, it counts the components of at least ``MIN_COMPONENT_SIZE`` places, for every d
at which an edge joins (the filtration). In a window of d it takes the plateau threshold δ*: among the runs of
equal count that last at least ``PLATEAU_RATIO`` of the longest, the one with most components. The components of
the places and edges wider than δ* are the room seeds; every other place joins the seed it reaches by the widest
edge first; clusters of fewer than ``MIN_ROOM_SIZE`` places are dropped. A room's position is the mean of its
places (``room_position``). Hydra has no walls, and no planes: a plane here is an object that takes the room of
the place nearest to a point ``PLANE_OFFSET`` in front of it (the research note's proposal), so that a face is not
given to the room behind its wall.

Deviations from Hydra's configs, both for a 2-D diagram: ``PLACE_SPACING`` is 0.5 m, not 1.0–1.5 m, because
Hydra's counts (10 places) assume a 3-D diagram, several times denser than a 2-D skeleton (see its docstring), and
``NODE_MERGE_DISTANCE`` shrinks with it. An edge's weight is the least clearance along the skeleton between its
places, where Hydra takes it along the straight line between them: the two agree where the skeleton is straight.
"""

from __future__ import annotations

import heapq
from typing import Sequence

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree

from f3dsg.baselines.free_space import FreeSpace, skeleton_graph
from f3dsg.concepts.detector import MIN_PLANES, make_concept
from f3dsg.concepts.location import Location
from f3dsg.scene import ConceptGraph, Scene

GVD_MIN_DISTANCE = 0.2
"""Least clearance (m) of a diagram cell: the GVD ``min_distance_m`` of Hydra's ``config/datasets/habitat.yaml``
and uhumans2.yaml (0.2; uhumans2's Voronoi check asks 0.3)."""
PLACE_SPACING = 0.5
"""Spacing (m) of places along the diagram between junctions and ends. Hydra compresses its 3-D diagram at 1.0 m
(habitat.yaml) or 1.5 m (uhumans2.yaml, ``compression_distance_m``); there the diagram is a set of surfaces
through the room's height and a room gets tens of places, for which its counts (``MIN_COMPONENT_SIZE``,
``MIN_ROOM_SIZE``: 10) are set. A 2-D skeleton is one line of places: at 1.0 m a 4 m × 4 m room has about 6 and
no room of that size is ever found; at 0.5 m it has about 17."""
MIN_NODE_DISTANCE = 0.4
"""Places with less clearance (m) are dropped, their neighbours joined by the narrower of the two edges:
``min_node_distance_m`` (habitat.yaml, uhumans2.yaml)."""
MIN_EDGE_DISTANCE = 0.2
"""Edges whose least clearance (m) is below this are dropped: ``min_edge_distance_m`` (habitat.yaml; 0.25 in
uhumans2.yaml)."""
NODE_MERGE_DISTANCE = 0.3
"""Places joined by an edge shorter than this (m) are one place (``node_merge_distance_m``, 0.5 in habitat.yaml,
0.7 in uhumans2.yaml, scaled with ``PLACE_SPACING`` to 0.3 so that neighbouring samples stay apart)."""
MIN_DILATION = 0.5
"""Start (m) of the filtration window: ``min_dilation_m`` of the dataset configs (``room_finder_config.h`` says 0.1)."""
MAX_DILATION = 1.2
"""End (m, exclusive) of the filtration window: ``max_dilation_m`` of the dataset configs (header 0.7)."""
MIN_COMPONENT_SIZE = 10
"""Least places of a component counted in the filtration and of a seed: ``min_component_size`` (dataset configs)."""
MIN_ROOM_SIZE = 10
"""Least places of a room: ``min_room_size`` (dataset configs and header)."""
PLATEAU_RATIO = 0.25
"""A plateau must last this share of the longest one: ``plateau_ratio`` of the dataset configs but uhumans2 (0.15)."""
PLANE_OFFSET = 0.3
"""How far (m) in front of a plane its room is looked up: the research note's proposal."""


def hydra_concepts(scene: Scene, free: FreeSpace) -> ConceptGraph:
    """Hydra's rooms of ``scene`` in the free space ``free``: each room the planes whose nearest place (from
    ``PLANE_OFFSET`` in front of them) is one of its places, at the mean of its places (``room_position``), with
    the classic covariance and confidence 1; no walls. Rooms that get fewer than two planes are left out; fewer
    than two planes or no free space give an empty graph."""
    if len(scene.planes) < MIN_PLANES or free.empty:
        return ConceptGraph()
    places = places_graph(free)
    rooms = find_rooms(places)
    if not rooms:
        return ConceptGraph()
    room_of = {v: k for k, members in enumerate(rooms) for v in members}
    arrays = scene.arrays()
    members = plane_rooms(places, room_of, arrays["centroids"][:, :2], arrays["normals"])
    concepts = []
    for k, room in enumerate(rooms):
        planes = [int(arrays["ids"][i]) for i in np.flatnonzero(members == k)]
        if len(planes) >= MIN_PLANES:
            concepts.append(make_concept(len(concepts), planes, 1.0, Location.classic(room_position(places, room))))
    return ConceptGraph(tuple(concepts))


def places_graph(free: FreeSpace) -> nx.Graph:
    """Hydra's places from the free space: the diagram's vertices (``GVD_MIN_DISTANCE``, every ``PLACE_SPACING``)
    without those below ``MIN_NODE_DISTANCE`` and the edges below ``MIN_EDGE_DISTANCE``, places closer than
    ``NODE_MERGE_DISTANCE`` along an edge merged. Node and edge attributes as ``skeleton_graph``'s."""
    graph = skeleton_graph(free, GVD_MIN_DISTANCE, PLACE_SPACING)
    graph = without_narrow_places(graph, MIN_NODE_DISTANCE)
    graph.remove_edges_from([(u, v) for u, v, w in graph.edges(data="weight") if w < MIN_EDGE_DISTANCE])
    return merged_places(graph, NODE_MERGE_DISTANCE)


def without_narrow_places(graph: nx.Graph, least: float) -> nx.Graph:
    """``graph`` without the nodes of clearance below ``least``, each one's neighbours joined to each other by
    the narrower of their two edges (of parallel edges the wider kept), so that a path keeps its bottleneck."""
    out = graph.copy()
    for v in sorted(v for v, c in graph.nodes(data="clearance") if c < least):
        around = sorted(out[v])
        for a_index, a in enumerate(around):
            for b in around[a_index + 1 :]:
                weight = min(out.edges[v, a]["weight"], out.edges[v, b]["weight"])
                length = out.edges[v, a]["length"] + out.edges[v, b]["length"]
                if not out.has_edge(a, b) or out.edges[a, b]["weight"] < weight:
                    out.add_edge(a, b, weight=weight, length=length)
        out.remove_node(v)
    return nx.convert_node_labels_to_integers(out, ordering="sorted")


def merged_places(graph: nx.Graph, distance: float) -> nx.Graph:
    """Places joined by an edge shorter than ``distance`` (m) contracted into one: the widest of them (its position
    and clearance); between two merged places the widest edge is kept."""
    short = nx.Graph([(u, v) for u, v, length in graph.edges(data="length") if length < distance])
    group = {v: v for v in graph}
    for component in nx.connected_components(short):
        widest = max(sorted(component), key=lambda v: graph.nodes[v]["clearance"])
        group.update(dict.fromkeys(component, widest))
    out = nx.Graph()
    out.add_nodes_from((v, graph.nodes[v]) for v in sorted(set(group.values())))
    for u, v, data in graph.edges(data=True):
        a, b = group[u], group[v]
        if a != b and (not out.has_edge(a, b) or out.edges[a, b]["weight"] < data["weight"]):
            out.add_edge(a, b, **data)
    return nx.convert_node_labels_to_integers(out, ordering="sorted")


def filtration(places: nx.Graph, min_component_size: int = MIN_COMPONENT_SIZE) -> list[tuple[float, int]]:
    """Hydra's ``getGraphFiltration`` with all places present from the start: edges added in decreasing weight,
    after each the pair (its weight d, the number of components of at least ``min_component_size`` places),
    returned in increasing d (Hydra's order). Every edge gives an entry (the configs' ``dilation_diff_threshold_m``
    of −1 merges none)."""
    parent = {v: v for v in places}
    size = dict.fromkeys(places, 1)
    large = len(places) if min_component_size <= 1 else 0
    entries = []

    def root(v):
        while parent[v] != v:
            parent[v] = parent[parent[v]]
            v = parent[v]
        return v

    for u, v, weight in sorted(places.edges(data="weight"), key=lambda e: (-e[2], e[0], e[1])):
        a, b = root(u), root(v)
        if a != b:
            large -= (size[a] >= min_component_size) + (size[b] >= min_component_size)
            parent[b] = a
            size[a] += size[b]
            large += size[a] >= min_component_size
        entries.append((float(weight), large))
    return entries[::-1]


def plateau_threshold(
    entries: Sequence[tuple[float, int]],
    low: float = MIN_DILATION,
    high: float = MAX_DILATION,
    ratio: float = PLATEAU_RATIO,
) -> float | None:
    """δ* of Hydra's PLATEAU mode (``getTrimmedFiltration`` and ``getBestPlateau``, ``src/rooms/graph_filtration.cpp``)
    on a filtration in increasing d: the window runs from the first entry at or above ``low`` to the last below
    ``high`` (that one excluded, as Hydra does); runs of equal count last d_last − d_first; of the runs lasting at
    least ``ratio`` × the longest, the one with the most components (the lowest on ties) gives its first d.
    None when the window is empty."""
    start = next((i for i, (d, _) in enumerate(entries) if d >= low), len(entries))
    below = [i for i, (d, _) in enumerate(entries) if d < high]
    end = below[-1] if below else len(entries)
    if start >= end:
        return None
    runs = [[start, start]]
    for i in range(start + 1, end):
        if entries[i][1] == entries[runs[-1][0]][1]:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    lifetimes = [entries[last][0] - entries[first][0] for first, last in runs]
    threshold = ratio * max(lifetimes)
    best, most = 0, 0
    for k, ((first, _), lifetime) in enumerate(zip(runs, lifetimes)):
        if lifetime >= threshold and entries[first][1] > most:
            best, most = k, entries[first][1]
    return entries[runs[best][0]][0]


def seed_components(places: nx.Graph, threshold: float, min_component_size: int = MIN_COMPONENT_SIZE) -> list[set]:
    """Components of the places with clearance above ``threshold`` over the edges wider than it, of at least
    ``min_component_size`` places (Hydra's ``getBestComponents``)."""
    wide = nx.Graph()
    wide.add_nodes_from(v for v, c in places.nodes(data="clearance") if c > threshold)
    wide.add_edges_from((u, v) for u, v, w in places.edges(data="weight") if w > threshold and u in wide and v in wide)
    return [c for c in sorted(nx.connected_components(wide), key=min) if len(c) >= min_component_size]


def grown(places: nx.Graph, seeds: Sequence[set]) -> list[set]:
    """Hydra's NEIGHBORS clustering (``clusterGraphByNeighbors``, ``src/rooms/graph_clustering.cpp``): unlabelled
    places join a seed from a frontier that always takes the widest edge first; unreachable places stay out."""
    label = {v: k for k, seed in enumerate(seeds) for v in seed}
    frontier = [
        (-w, u if v in label else v, label[v] if v in label else label[u])
        for u, v, w in places.edges(data="weight")
        if (u in label) != (v in label)
    ]
    heapq.heapify(frontier)
    while frontier:
        _, v, k = heapq.heappop(frontier)
        if v in label:
            continue
        label[v] = k
        for u in places[v]:
            if u not in label:
                heapq.heappush(frontier, (-places.edges[v, u]["weight"], u, k))
    clusters = [set() for _ in seeds]
    for v, k in label.items():
        clusters[k].add(v)
    return clusters


def find_rooms(places: nx.Graph) -> list[set]:
    """Hydra's rooms as sets of places: filtration, plateau δ*, seeds, growth, clusters of at least
    ``MIN_ROOM_SIZE`` places. Empty when the window holds no filtration entry."""
    threshold = plateau_threshold(filtration(places))
    if threshold is None:
        return []
    return [c for c in grown(places, seed_components(places, threshold)) if len(c) >= MIN_ROOM_SIZE]


def room_position(places: nx.Graph, room: set) -> np.ndarray:
    """Hydra's ``getRoomPosition`` (``src/rooms/room_utilities.cpp``): the mean of the room's place positions,
    moved onto the edge of the nearest place's clearance disc when it lies in none of them."""
    positions = np.array([places.nodes[v]["position"] for v in sorted(room)])
    radii = np.array([places.nodes[v]["clearance"] for v in sorted(room)])
    mean = positions.mean(0)
    gaps = np.linalg.norm(positions - mean, axis=1) - radii
    if gaps.min() <= 0:
        return mean
    nearest = int(np.argmin(gaps))
    away = mean - positions[nearest]
    return positions[nearest] + radii[nearest] * away / np.linalg.norm(away)


def plane_rooms(places: nx.Graph, room_of: dict, centroids: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The room index of each plane ``(N,)`` (−1 for none): the room of the place nearest to ``c + PLANE_OFFSET·n``,
    for plane centroids ``(N, 2)`` and unit normals ``(N, 2)``; none when that place is in no room."""
    nodes = sorted(places)
    positions = np.array([places.nodes[v]["position"] for v in nodes])
    _, nearest = cKDTree(positions).query(centroids + PLANE_OFFSET * normals)
    return np.array([room_of.get(nodes[i], -1) for i in np.atleast_1d(nearest)], dtype=np.int64)

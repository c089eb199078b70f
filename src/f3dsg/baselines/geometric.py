"""The simple geometric rule (DESIGN.md §7): corners make rooms, facing pairs make walls.

Two planes are in one room when an end of one lies within ``CORNER_TOLERANCE`` of an end of the other
and they are not the two faces of a wall; rooms are the connected groups of at least two planes. Walls
are the antiparallel pairs one wall thickness apart that overlap (the same check as the learned
detector's). Perfect planes from a floor plan meet at their corners, so the rule does well on them; a
front end's planes (short, split, missing) leave corners open, which is what it is here to show.
"""

from __future__ import annotations

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree

from f3dsg.concepts.walls import THICKNESS_RANGE, wall_geometry
from f3dsg.concepts.detector import MIN_PLANES, make_concept
from f3dsg.concepts.location import Location
from f3dsg.geometry import segment_endpoints
from f3dsg.graph import near_pairs
from f3dsg.scene import ConceptGraph, Scene

CORNER_TOLERANCE = 0.05
"""Ends closer than this (m) meet at a corner: below the thinnest wall (0.08 m), so rooms do not leak."""


def geometric_concepts(scene: Scene) -> ConceptGraph:
    arrays = scene.arrays()
    ids, centroids = arrays["ids"], arrays["centroids"][:, :2]
    normals, lengths = arrays["normals"], arrays["lengths"]
    n = len(ids)
    if n < MIN_PLANES:
        return ConceptGraph()
    segments = segment_endpoints(centroids, normals, lengths)
    ends = np.concatenate([segments[:, 0], segments[:, 1]])
    owner = np.concatenate([np.arange(n), np.arange(n)])
    close = cKDTree(ends).query_pairs(CORNER_TOLERANCE, output_type="ndarray")
    corners = nx.Graph()
    corners.add_nodes_from(range(n))
    walls = []
    for a, b in {tuple(sorted((owner[p], owner[q]))) for p, q in close if owner[p] != owner[q]}:
        if wall_geometry(centroids, normals, lengths, a, b) is None:
            corners.add_edge(a, b)
    for a, b in near_pairs(centroids, normals, lengths, THICKNESS_RANGE[1]):
        fo = wall_geometry(centroids, normals, lengths, a, b)
        if fo is not None:
            walls.append(make_concept(len(walls), (int(ids[a]), int(ids[b])), 1.0, Location.classic(fo.centroid)))
    rooms = []
    for group in sorted(nx.connected_components(corners), key=min):
        if len(group) >= 2:
            index = sorted(group)
            planes = [int(ids[i]) for i in index]
            rooms.append(make_concept(len(rooms), planes, 1.0, Location.classic(centroids[index].mean(0))))
    return ConceptGraph(tuple(rooms), tuple(walls))

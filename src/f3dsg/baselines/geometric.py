"""The simple geometric rule (docs/method.md §2): corners make rooms, facing pairs make walls.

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

from f3dsg.concepts.detector import MIN_PLANES, DetectionSettings, make_concept, planes_at_their_means, validated_pairs
from f3dsg.concepts.walls import MIN_OVERLAP, THICKNESS_RANGE, wall_overlaps
from f3dsg.geometry import segment_endpoints
from f3dsg.graph import near_pairs, unique_pairs
from f3dsg.scene import ConceptGraph, Scene

CORNER_TOLERANCE = 0.05
"""Ends closer than this (m) meet at a corner: below the thinnest wall (0.08 m), so rooms do not leak."""
WALL_CHECK = DetectionSettings(wall_overlap=MIN_OVERLAP)
"""The learned detector's wall check, with faces that overlap as the ground truth asks (the detector's own least
overlap is tuned for Sem-GAT's same-wall pairs, which a facing pair alone is not)."""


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
    close = owner[cKDTree(ends).query_pairs(CORNER_TOLERANCE, output_type="ndarray")].reshape(-1, 2)
    touching = unique_pairs(np.sort(close[close[:, 0] != close[:, 1]], axis=1), n)
    two_faces, _ = wall_overlaps(centroids, normals, lengths, touching[:, 0], touching[:, 1])
    corners = nx.Graph()
    corners.add_nodes_from(range(n))
    corners.add_edges_from(touching[~two_faces].tolist())
    facing = near_pairs(centroids, normals, lengths, THICKNESS_RANGE[1])
    walls = [
        make_concept(k, wall.planes, 1.0, wall.location)
        for k, wall in enumerate(validated_pairs(arrays, facing, np.ones(len(facing)), WALL_CHECK))
    ]
    groups = [group for group in sorted(nx.connected_components(corners), key=min) if len(group) >= 2]
    rooms = [
        make_concept(k, planes, 1.0, where)
        for k, (planes, where) in enumerate(planes_at_their_means(ids, centroids, groups))
    ]
    return ConceptGraph(tuple(rooms), tuple(walls))

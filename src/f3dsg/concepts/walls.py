"""Walls: confident same-wall pairs that pass a geometric check.

Two planes are the two faces of one wall when their normals are antiparallel (within
``MAX_ANTIPARALLEL_DEG``), each lies behind the other (the normals face away from each other), the gap
between them is a plausible wall thickness, and they overlap along the wall by ``MIN_OVERLAP``.
"""

from __future__ import annotations

import math

import numpy as np

from f3dsg.floorplan.ground_truth import MIN_OVERLAP
from f3dsg.geometry import MAX_WALL_THICKNESS, FacingOverlap, facing_overlap

MAX_ANTIPARALLEL_DEG = 20.0
THICKNESS_RANGE = (0.02, MAX_WALL_THICKNESS)
"""Accepted gap between the two faces (m): thinner is one surface seen twice, thicker is not one wall."""


def wall_geometry(centroids: np.ndarray, normals: np.ndarray, lengths: np.ndarray, i: int, j: int) -> FacingOverlap | None:
    """The overlap of planes ``i`` and ``j`` if they can be the two faces of one wall, else None."""
    if normals[i] @ normals[j] > -math.cos(math.radians(MAX_ANTIPARALLEL_DEG)):
        return None
    fo = facing_overlap(centroids[i], normals[i], lengths[i], centroids[j], normals[j], lengths[j])
    back = facing_overlap(centroids[j], normals[j], lengths[j], centroids[i], normals[i], lengths[i])
    lo, hi = THICKNESS_RANGE
    if not (lo <= fo.gap <= hi and lo <= back.gap <= hi):
        return None
    if min(fo.overlap, back.overlap) < MIN_OVERLAP:
        return None
    return FacingOverlap(fo.overlap, fo.gap, 0.5 * (fo.centroid + back.centroid))


def validated_walls(pairs: np.ndarray, confidence: np.ndarray, centroids: np.ndarray, normals: np.ndarray,
                    lengths: np.ndarray) -> list[tuple[frozenset[int], float, np.ndarray]]:
    """``(planes, confidence, centroid)`` of each same-wall pair that passes the geometric check."""
    out = []
    for (i, j), q in zip(pairs.tolist(), confidence.tolist()):
        fo = wall_geometry(centroids, normals, lengths, i, j)
        if fo is not None:
            out.append((frozenset((i, j)), float(q), fo.centroid))
    return out

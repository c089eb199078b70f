"""Walls: confident same-wall pairs that pass a geometric check.

Two planes are the two faces of one wall when their normals are antiparallel (within
``MAX_ANTIPARALLEL_DEG``), they overlap along the wall by ``MIN_OVERLAP``, and the gap between them,
measured at the middle of the shared part (one behind the other along its normal), lies in
``THICKNESS_RANGE``.

The gap is measured where the two faces overlap, not at the planes' centroids: a front end's normals
are off by a few degrees, and at a centroid metres away along the wall that tilt alone moves the gap by
tens of centimetres (putting a thin wall's other face in front, a thick wall's beyond 0.5 m). On the
validation split (``scene_sets("val", 6)``: 6 plans per environment + the 112 R2V plans, Sem-GAT's MC
probabilities, τ_e 0.6, with the 32 / 48 Sem-GAT of that time; not re-measured since) the gap at
the overlap raised the wall plane-IoU over all sets from 0.920 to 0.965, and letting the gap go down to −0.1 m (position noise of 3–5 cm on
each face can turn a 0.1 m wall into a small negative gap) to 0.977 (``mixed`` 0.854 → 0.978,
``dense-office`` 0.902 → 0.987, R2V 0.931 → 0.954; no set worse). Chosen as the smallest magnitude at
the plateau: −0.05 m gave 0.977 (``mixed`` 0.974), −0.15 to −0.3 m the same as −0.1 m. Left as they were,
since they did not help there: a wider angle (30°: no change), a larger upper bound (0.6, 0.7 m: no
change) and a detector-only overlap threshold below ``MIN_OVERLAP`` (0.28 m: +0.003 overall, trading
missed walls for false ones, ``non-manhattan`` −0.005; 0.2 m: −0.002), which also keeps the check
exact on clean planes.
"""

from __future__ import annotations

import math

import numpy as np

from f3dsg.floorplan.ground_truth import MIN_OVERLAP
from f3dsg.geometry import MAX_WALL_THICKNESS, FacingOverlap, facing_overlap

MAX_ANTIPARALLEL_DEG = 20.0
MIN_GAP = -0.1
"""Least gap (m) between the two faces at their overlap: a thin wall's faces under position noise can come out
slightly in front of each other; two planes facing each other more than this apart are across free space."""
THICKNESS_RANGE = (MIN_GAP, MAX_WALL_THICKNESS)
"""Accepted gap between the two faces at the middle of their overlap (m); thicker is not one wall."""


def wall_overlaps(centroids: np.ndarray, normals: np.ndarray, lengths: np.ndarray, i: np.ndarray,
                  j: np.ndarray) -> tuple[np.ndarray, FacingOverlap]:
    """Which pairs ``(i[k], j[k])`` can be the two faces of one wall ``(K,)``, and how they overlap (a's
    overlap, the gap behind a, and the middle of the shared part halfway between the faces)."""
    ci, ni, li, cj, nj, lj = centroids[i], normals[i], lengths[i], centroids[j], normals[j], lengths[j]
    fo, back = facing_overlap(ci, ni, li, cj, nj, lj), facing_overlap(cj, nj, lj, ci, ni, li)
    facing = np.einsum("ij,ij->i", ni, nj)
    lo, hi = THICKNESS_RANGE
    with np.errstate(divide="ignore", invalid="ignore"):
        gap, back_gap = _gap_at_overlap(fo, ci, ni, cj, nj, facing), _gap_at_overlap(back, cj, nj, ci, ni, facing)
        ok = ((facing <= -math.cos(math.radians(MAX_ANTIPARALLEL_DEG)))
              & (np.minimum(fo.overlap, back.overlap) >= MIN_OVERLAP)
              & (lo <= gap) & (gap <= hi) & (lo <= back_gap) & (back_gap <= hi))
    return ok, FacingOverlap(fo.overlap, gap, 0.5 * (fo.centroid + back.centroid))


def _gap_at_overlap(fo: FacingOverlap, centroid_a, normal_a, centroid_b, normal_b, facing) -> np.ndarray:
    """How far b lies behind a along a's normal (m), at the middle of their shared part ``fo`` (in a's frame),
    per row; ``facing = normal_a · normal_b`` must be far from 0 where the result is used."""
    along_a = np.einsum("ij,ij->i", fo.centroid - centroid_a, normal_a)
    on_a = fo.centroid - normal_a * along_a[:, None]
    return np.einsum("ij,ij->i", on_a - centroid_b, normal_b) / facing


def validated_walls(pairs: np.ndarray, confidence: np.ndarray, centroids: np.ndarray, normals: np.ndarray,
                    lengths: np.ndarray) -> list[tuple[frozenset[int], float, np.ndarray]]:
    """``(planes, confidence, centroid)`` of each same-wall pair that passes the geometric check."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    ok, fo = wall_overlaps(centroids, normals, lengths, pairs[:, 0], pairs[:, 1])
    return [(frozenset((int(i), int(j))), float(q), c)
            for (i, j), q, c in zip(pairs[ok], np.asarray(confidence)[ok], fo.centroid[ok])]

"""Plane math in the horizontal map plane.

A vertical plane is a 2-D segment ``centroid ± length/2 · t`` with ``t = (−ny, nx)``; its normal
points into the free space the plane is seen from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def tangent(normal: np.ndarray) -> np.ndarray:
    """Unit direction along a plane, ``t = (−ny, nx)``; works on ``(2,)`` or ``(N, 2)`` normals."""
    normal = np.asarray(normal, dtype=float)
    return np.stack([-normal[..., 1], normal[..., 0]], axis=-1)


MAX_WALL_THICKNESS = 0.6
"""Two faces further apart than this (m) are never the two sides of one wall (real walls reach 0.6 m,
docs/method.md §2): the one bound shared by the ground truth, the proximity graph and the detector's wall check."""


def segment_endpoints(centroid: np.ndarray, normal: np.ndarray, length) -> np.ndarray:
    """Ends of plane segments: ``(2, 2)`` for one plane, ``(N, 2, 2)`` for ``(N, 2)`` centroids and normals."""
    centroid = np.asarray(centroid, dtype=float)[..., :2]
    half = 0.5 * np.asarray(length, dtype=float)[..., None] * tangent(np.asarray(normal, dtype=float)[..., :2])
    return np.stack([centroid - half, centroid + half], axis=-2)


def left_normal(direction: np.ndarray) -> np.ndarray:
    """Unit normal on the left of a direction of travel (into a counter-clockwise polygon)."""
    direction = np.asarray(direction, dtype=float)
    n = np.array([-direction[1], direction[0]])
    return n / np.linalg.norm(n)


@dataclass(frozen=True)
class FacingOverlap:
    """How two planes on the two faces of one wall overlap.

    ``overlap``: length along plane a shared with b's projection (m); ``separation``: how far apart along a
    they are where they share nothing (m, 0 where they overlap); ``gap``: distance of b behind a along a's
    normal (m, positive when b is behind a); ``centroid``: midpoint of the shared part (or of the space
    between their nearest ends), halfway between the two faces.
    """

    overlap: float | np.ndarray
    gap: float | np.ndarray
    centroid: np.ndarray
    separation: float | np.ndarray = 0.0


def facing_overlap(
    centroid_a: np.ndarray,
    normal_a: np.ndarray,
    length_a,
    centroid_b: np.ndarray,
    normal_b: np.ndarray,
    length_b,
) -> FacingOverlap:
    """Overlap of plane b projected onto plane a, in a's frame.

    One pair (centroids and normals ``(2,)``, scalar lengths: float fields) or K pairs row by row
    (``(K, 2)`` and ``(K,)``: fields ``(K,)`` and centroids ``(K, 2)``).
    """
    ca, na = np.asarray(centroid_a, dtype=float)[..., :2], np.asarray(normal_a, dtype=float)[..., :2]
    cb, nb = np.asarray(centroid_b, dtype=float)[..., :2], np.asarray(normal_b, dtype=float)[..., :2]
    ta = tangent(na)
    along_b = np.einsum("...ij,...j->...i", segment_endpoints(cb, nb, length_b) - ca[..., None, :], ta)
    half_a = 0.5 * np.asarray(length_a, dtype=float)
    lo = np.maximum(-half_a, along_b.min(axis=-1))
    hi = np.minimum(half_a, along_b.max(axis=-1))
    overlap = np.maximum(0.0, hi - lo)
    gap = -np.einsum("...i,...i->...", cb - ca, na)
    on_a = ca + ta * (0.5 * (lo + hi))[..., None]
    on_b = on_a - nb * np.einsum("...i,...i->...", on_a - cb, nb)[..., None]
    return FacingOverlap(overlap=overlap, gap=gap, centroid=0.5 * (on_a + on_b), separation=np.maximum(0.0, lo - hi))


def rotation_2d(angle: float) -> np.ndarray:
    """Counter-clockwise rotation matrix by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def ellipse_radius_squared(share: float) -> float:
    """The squared Mahalanobis radius of the ellipse that holds ``share`` of a 2-D normal's mass (the χ²
    quantile with two degrees of freedom, ``−2 ln(1 − share)``)."""
    return -2.0 * math.log1p(-share)

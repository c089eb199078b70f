"""The area centroid of the convex hull of planes' end points, with its exact Jacobians.

A geometric centroid that a room's open side or a face seen in part moves little: the Met-GNN's reference
point (it learns the offset from here), the report's geometric baseline, and, differentiated, part of the
learned factor's Jacobian. Where the hull has no area (one plane, collinear planes) it is the middle of the
two extreme end points, as shapely's centroid of that hull. Compiled (numba, float64): a factor linearises
it at every iSAM2 update.
"""

from __future__ import annotations

import numba
import numpy as np

from f3dsg.errors import InvalidInputError
from f3dsg.sorting import rows_of_sets

DEGENERATE_AREA = 1e-9
"""Twice a hull's area, relative to the square of its extent, at or under which it is taken as a segment (a
sliver that thin is rounding error, and its area centroid is ill-conditioned)."""


@numba.njit(cache=True)
def _cross(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


@numba.njit(cache=True)
def _hull(points):
    """Indices of the convex hull's vertices, counter-clockwise, collinear points left out (monotone chain)."""
    count = points.shape[0]
    order = np.argsort(points[:, 1], kind="mergesort")
    order = order[np.argsort(points[order, 0], kind="mergesort")]
    chain = np.empty(2 * count, dtype=np.int64)
    size = 0
    for sweep in range(2):
        start = size
        for step in range(count):
            i = order[step] if sweep == 0 else order[count - 1 - step]
            while size >= start + 2 and _cross(points[chain[size - 2]], points[chain[size - 1]], points[i]) <= 0.0:
                size -= 1
            chain[size] = i
            size += 1
        size -= 1  # the last point of each chain starts the other
    return chain[: max(size, 1)]


@numba.njit(cache=True)
def hull_centroid(centroids, normals, lengths):
    """Centroid ``(2,)`` of the hull of the end points ``p ∓ ℓ/2·t`` (``t = (−n_y, n_x)``) of planes ``(N, 2)``,
    ``(N, 2)``, ``(N,)``, and its Jacobians ``(N, 2, 2)`` with respect to each centroid and normal (lengths are
    fixed extents)."""
    count = centroids.shape[0]
    points = np.empty((2 * count, 2))
    for j in range(count):
        half = 0.5 * lengths[j]
        tx, ty = -normals[j, 1], normals[j, 0]
        points[2 * j, 0], points[2 * j, 1] = centroids[j, 0] - half * tx, centroids[j, 1] - half * ty
        points[2 * j + 1, 0], points[2 * j + 1, 1] = centroids[j, 0] + half * tx, centroids[j, 1] + half * ty
    vertices = _hull(points)
    m = len(vertices)
    origin = points[vertices[0]].copy()
    q = np.empty((m, 2))
    for i in range(m):
        q[i] = points[vertices[i]] - origin
    twice_area, sum_x, sum_y, extent = 0.0, 0.0, 0.0, 0.0
    for i in range(m):
        extent = max(extent, q[i, 0] ** 2 + q[i, 1] ** 2)
        k = (i + 1) % m
        c = q[i, 0] * q[k, 1] - q[k, 0] * q[i, 1]
        twice_area += c
        sum_x += (q[i, 0] + q[k, 0]) * c
        sum_y += (q[i, 1] + q[k, 1]) * c
    d_points = np.zeros((2 * count, 2, 2))
    if m < 3 or twice_area <= DEGENERATE_AREA * extent:
        first, last = vertices[0], 0  # the lexicographically least point starts the hull; find the greatest
        for i in range(2 * count):
            if points[i, 0] > points[last, 0] or (points[i, 0] == points[last, 0] and points[i, 1] > points[last, 1]):
                last = i
        centre = 0.5 * (points[first] + points[last])
        for v in (first, last):
            d_points[v, 0, 0] += 0.5
            d_points[v, 1, 1] += 0.5
    else:
        centre = origin + np.array([sum_x, sum_y]) / (3.0 * twice_area)
        scale = 1.0 / (3.0 * twice_area * twice_area)
        for i in range(m):
            after, before = q[(i + 1) % m], q[(i - 1) % m]
            c_here = q[i, 0] * after[1] - after[0] * q[i, 1]
            c_before = before[0] * q[i, 1] - q[i, 0] * before[1]
            x, y = q[i, 0], q[i, 1]
            d_sx_dx = c_here + c_before + (x + after[0]) * after[1] - (before[0] + x) * before[1]
            d_sx_dy = -(x + after[0]) * after[0] + (before[0] + x) * before[0]
            d_sy_dx = (y + after[1]) * after[1] - (before[1] + y) * before[1]
            d_sy_dy = c_here + c_before - (y + after[1]) * after[0] + (before[1] + y) * before[0]
            d_area_dx, d_area_dy = after[1] - before[1], before[0] - after[0]
            v = vertices[i]
            d_points[v, 0, 0] = scale * (d_sx_dx * twice_area - sum_x * d_area_dx)
            d_points[v, 0, 1] = scale * (d_sx_dy * twice_area - sum_x * d_area_dy)
            d_points[v, 1, 0] = scale * (d_sy_dx * twice_area - sum_y * d_area_dx)
            d_points[v, 1, 1] = scale * (d_sy_dy * twice_area - sum_y * d_area_dy)
    d_centroids = np.empty((count, 2, 2))
    d_normals = np.empty((count, 2, 2))
    for j in range(count):
        start, end = d_points[2 * j], d_points[2 * j + 1]
        d_centroids[j] = start + end
        # ∂(end − start)/∂n = ℓ·∂t/∂n with ∂t/∂n = [[0, −1], [1, 0]]
        difference = end - start
        for r in range(2):
            d_normals[j, r, 0] = 0.5 * lengths[j] * difference[r, 1]
            d_normals[j, r, 1] = -0.5 * lengths[j] * difference[r, 0]
    return centre, d_centroids, d_normals


def hull_centroids(centroids: np.ndarray, normals: np.ndarray, lengths: np.ndarray, batch: np.ndarray, sets: int):
    """``hull_centroid`` of each of ``sets`` plane sets ``(B, 2)``, the planes ``(N, 2)``, ``(N, 2)``, ``(N,)``
    grouped by ``batch (N,)``."""
    centroids, normals, lengths = (np.asarray(a, dtype=float) for a in (centroids, normals, lengths))
    out = np.empty((sets, 2))
    for b, rows in enumerate(rows_of_sets(batch, sets)):
        if not len(rows):
            raise InvalidInputError(f"plane set {b} has no planes, so no centroid")
        out[b] = hull_centroid(centroids[rows], normals[rows], lengths[rows])[0]
    return out

"""Plane variables and what a factor reads from them.

A plane variable is a ``gtsam.OrientedPlane3`` (unit normal n, distance d, the plane n·x + d = 0) with
three local coordinates: two on the normal's sphere (``Unit3`` basis B) and one on d. A factor also
needs where the plane was seen and how long it is, which (n, d) does not hold; those come from the
plane's observed extent, whose centroid is projected onto the current plane estimate:
``p = c − (n·c + d) n``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import gtsam
import numpy as np

from f3dsg.scene import Plane


def plane_variable(plane: Plane) -> gtsam.OrientedPlane3:
    """The observed plane as an ``OrientedPlane3`` whose normal points into the free space it was seen from."""
    n = np.asarray(plane.normal, dtype=float)
    return gtsam.OrientedPlane3(gtsam.Unit3(n), -float(n @ np.asarray(plane.centroid, dtype=float)))


@dataclass(frozen=True)
class PlaneExtents:
    """Observed centroids ``(N, 3)`` and lengths ``(N,)`` of a concept's planes, in factor order."""

    centroids: np.ndarray
    lengths: np.ndarray

    @classmethod
    def of(cls, planes: Sequence[Plane]) -> "PlaneExtents":
        return cls(np.array([p.centroid for p in planes], dtype=float).reshape(-1, 3),
                   np.array([p.length for p in planes], dtype=float))

    def __len__(self) -> int:
        return len(self.lengths)


def project_extents(planes: Sequence[gtsam.OrientedPlane3], extents: PlaneExtents):
    """Plane centroids ``(N, 2)`` and normals ``(N, 2)`` in the map's xy, as the current plane estimates
    place them, with their Jacobians ``(N, 2, 3)`` in each plane's local coordinates."""
    coefficients = np.array([p.planeCoefficients() for p in planes])
    n, d = coefficients[:, :3], coefficients[:, 3]
    basis = np.array([p.normal().basis() for p in planes])
    c = extents.centroids
    offset = (n * c).sum(1) + d
    projected = c[:, :2] - offset[:, None] * n[:, :2]
    # ∂p/∂n = −(offset·I + n cᵀ) and ∂p/∂d = −n, of which only the xy rows are needed
    d_centroid = np.empty((len(n), 2, 3))
    d_centroid[:, :, :2] = -(offset[:, None, None] * basis[:, :2] + n[:, :2, None] * (c[:, None, :] @ basis))
    d_centroid[:, :, 2] = -n[:, :2]
    d_normal = np.zeros((len(n), 2, 3))
    d_normal[:, :, :2] = basis[:, :2]
    return projected, n[:, :2], d_centroid, d_normal

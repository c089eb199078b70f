"""Plane variables and what a factor reads from them.

A plane variable is a ``gtsam.OrientedPlane3`` (unit normal n, distance d, the plane n·x + d = 0) with
three local coordinates: two on the normal's sphere (``Unit3`` basis B) and one on d. A factor also
needs where the plane was seen and how long it is, which (n, d) does not hold; those come from the
plane's observed extent, whose centroid is projected onto the current plane estimate:
``p = c − (n·c + d) n``. The centroid function reads the horizontal unit normal ``m = n_xy / |n_xy|``,
as the detector and the Met-GNN's training do (``Scene.arrays``): a plane that tilts keeps its footprint.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import gtsam
import numpy as np

from f3dsg.scene import Plane

QUARTER_TURN = np.array([[0.0, 1.0], [-1.0, 0.0]])
"""``m @ QUARTER_TURN = (−m_y, m_x)``."""


def plane_variable(plane: Plane) -> gtsam.OrientedPlane3:
    """The observed plane as an ``OrientedPlane3`` whose normal points into the free space it was seen from.

    d comes from the normal as ``Unit3`` keeps it (unit length): a normal that is only nearly unit would
    otherwise move the plane off its centroid, by (|n| − 1)·n̂·c (9 cm for |n| = 1.0009 at 100 m).
    """
    normal = gtsam.Unit3(np.asarray(plane.normal, dtype=float))
    return gtsam.OrientedPlane3(normal, -float(normal.point3() @ np.asarray(plane.centroid, dtype=float)))


@dataclass(frozen=True)
class PlaneExtents:
    """Observed centroids ``(N, 3)`` and lengths ``(N,)`` of a concept's planes, in factor order."""

    centroids: np.ndarray
    lengths: np.ndarray

    @classmethod
    def of(cls, planes: Sequence[Plane]) -> "PlaneExtents":
        return cls(
            np.array([p.centroid for p in planes], dtype=float).reshape(-1, 3),
            np.array([p.length for p in planes], dtype=float),
        )

    def __len__(self) -> int:
        return len(self.lengths)


@dataclass(frozen=True)
class Projection:
    """Observed extents on the current plane estimates: centroids ``(N, 2)`` and horizontal unit normals
    ``(N, 2)`` in the map's xy, with what the chain rule back to each plane's local coordinates needs."""

    centroids: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    """n·c + d of each observed centroid c."""
    horizontal: np.ndarray
    """n_xy of each plane, not renormalised, ``(N, 2)``."""
    basis: np.ndarray
    """xy rows of each normal's ``Unit3`` basis, ``(N, 2, 2)``."""
    tangents: np.ndarray
    """t = (−m_y, m_x) of each horizontal unit normal m, ``(N, 2)``."""
    tangents_on_basis: np.ndarray
    """tᵀB / |n_xy| of each plane, ``(N, 2)``: ∂m/∂v = t tᵀB / |n_xy|."""
    centroids_on_basis: np.ndarray
    """cᵀB of each observed centroid, ``(N, 2)``."""

    def pullback(self, d_centroids: np.ndarray, d_normals: np.ndarray) -> np.ndarray:
        """Jacobians ``(N, 2, 3)`` in each plane's local coordinates (B, then d) of a function whose Jacobians
        with respect to the projected centroids and horizontal unit normals are ``(N, 2, 2)`` each.

        With ``p = c − (n·c + d) n``: ``∂p/∂n = −((n·c + d) I + n cᵀ)``, ``∂p/∂d = −n``, ``∂n/∂v = B``; with
        ``m = n_xy / |n_xy|``: ``∂m/∂n_xy = (I − m mᵀ) / |n_xy| = t tᵀ / |n_xy|``.
        """
        along_normal = d_centroids @ self.horizontal[:, :, None]
        along_tangent = d_normals @ self.tangents[:, :, None]
        out = np.empty((len(self.offsets), 2, 3))
        out[:, :, :2] = along_tangent * self.tangents_on_basis[:, None, :]
        out[:, :, :2] -= self.offsets[:, None, None] * d_centroids @ self.basis
        out[:, :, :2] -= along_normal * self.centroids_on_basis[:, None, :]
        out[:, :, 2] = -along_normal[:, :, 0]
        return out


def project_extents(planes: Sequence[gtsam.OrientedPlane3], extents: PlaneExtents) -> Projection:
    """Where the current plane estimates put the observed centroids: ``p = c − (n·c + d) n``."""
    coefficients = np.array([p.planeCoefficients() for p in planes])
    n, d = coefficients[:, :3], coefficients[:, 3]
    basis = np.array([p.normal().basis() for p in planes])
    c = extents.centroids
    offsets = (n * c).sum(1) + d
    horizontal, xy_basis = n[:, :2], basis[:, :2]
    size = np.hypot(horizontal[:, 0], horizontal[:, 1])[:, None]
    m = horizontal / size
    t = m @ QUARTER_TURN
    return Projection(
        c[:, :2] - offsets[:, None] * horizontal,
        m,
        offsets,
        horizontal,
        xy_basis,
        t,
        (t[:, None, :] @ xy_basis)[:, 0] / size,
        (c[:, None, :] @ basis)[:, 0],
    )

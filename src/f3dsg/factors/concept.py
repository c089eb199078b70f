"""Concept factors as GTSAM ``CustomFactor``s: a room (N-ary) or wall (binary) tied to its planes.

Residual ``κ = ρ' − f(π_1, …, π_N)``: the concept's centroid variable ρ' (``Point2``) against the centroid
that its plane variables π_k (``OrientedPlane3``) imply, f being the Met-GNN (learned factor) or the
mean of the plane centroids (classic factor). Jacobians are exact: ``∂κ/∂ρ' = I`` and
``∂κ/∂π_k = −(∂f/∂p_k · ∂p_k/∂π_k + ∂f/∂n_k · ∂n_k/∂π_k)`` in π_k's local coordinates.

Modes (``FACTOR_MODES``): ``learned`` (Met-GNN, ``Σ = α·σ²/max(q, ε)``), ``semantic-only`` (Met-GNN,
σ² = 1: the paper's Ours-SF) and ``classic`` (mean of planes, ``CLASSIC_VARIANCE``·I: Ours-CF).
"""

from __future__ import annotations

from typing import Sequence

import gtsam
import numpy as np

from f3dsg.concepts.covariance import CLASSIC_VARIANCE, factor_covariance
from f3dsg.errors import InvalidInputError, checked_numbers
from f3dsg.factors.centroids import CentroidFunction
from f3dsg.factors.planes import PlaneExtents, project_extents
from f3dsg.scene import MAX_ID, Concept, ConceptGraph, Plane, Scene

FACTOR_MODES = ("learned", "semantic-only", "classic")
IDENTITY = np.eye(2)
"""∂κ/∂ρ'."""


def _key(letter: str, index: int, what: str) -> int:
    if not 0 <= index < MAX_ID:
        raise InvalidInputError(f"{what} id {index} cannot name a GTSAM variable (ids must lie in [0, 2**53))")
    return gtsam.symbol(letter, index)


def plane_key(plane_id: int) -> int:
    return _key("p", plane_id, "plane")


def room_key(room_id: int) -> int:
    return _key("r", room_id, "room")


def wall_key(wall_id: int) -> int:
    return _key("w", wall_id, "wall")


def checked_covariance(covariance, what: str) -> np.ndarray:
    """``covariance`` as a float array, refused unless it is a finite, symmetric, positive definite 2×2 matrix."""
    covariance = np.asarray(covariance, dtype=float)
    if (
        covariance.shape != (2, 2)
        or not np.all(np.isfinite(covariance))
        or not np.allclose(covariance, covariance.T)
        or np.linalg.eigvalsh(covariance).min() <= 0
    ):
        raise InvalidInputError(
            f"{what}'s covariance must be a positive definite 2x2 matrix, got {covariance.tolist()}"
        )
    return covariance


def centroid_factor(
    centroid: int, planes: Sequence[int], extents: PlaneExtents, function: CentroidFunction, covariance: np.ndarray
) -> gtsam.CustomFactor:
    """``κ = ρ' − f(planes)`` on the ``Point2`` key ``centroid`` and the ``OrientedPlane3`` keys ``planes``."""
    planes = [int(k) for k in planes]
    if not planes:
        raise InvalidInputError("a concept factor needs at least one plane; got an empty plane set")
    if len(planes) != len(extents):
        raise InvalidInputError(f"{len(planes)} plane keys but {len(extents)} plane extents")
    if len(set(planes)) != len(planes) or centroid in planes:
        raise InvalidInputError("a concept factor's keys must be distinct")
    covariance = checked_covariance(covariance, "a concept factor")
    lengths = extents.lengths

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list[np.ndarray] | None) -> np.ndarray:
        estimates = [values.atOrientedPlane3(k) for k in planes]
        projection = project_extents(estimates, extents)
        rho, d_centroids, d_normals = function(projection.centroids, projection.normals, lengths, jacobians is not None)
        if jacobians is not None:
            jacobians[0] = IDENTITY
            per_plane = -projection.pullback(d_centroids, d_normals)
            for k in range(len(planes)):
                jacobians[k + 1] = per_plane[k]
        return values.atPoint2(centroid) - rho

    return gtsam.CustomFactor(gtsam.noiseModel.Gaussian.Covariance(covariance), [centroid, *planes], error)


class ConceptFactors:
    """Makes the factor of one room or wall in a ``mode`` of ``FACTOR_MODES`` (the Met-GNNs loaded once)."""

    def __init__(
        self, mode: str = "learned", room_model=None, wall_model=None, classic_variance: float = CLASSIC_VARIANCE
    ) -> None:
        if mode not in FACTOR_MODES:
            raise InvalidInputError(f"unknown factor mode {mode!r} (expected one of {', '.join(FACTOR_MODES)})")
        self.mode, self.classic_variance = mode, classic_variance
        checked_numbers(self, ("classic_variance",))
        if mode == "classic":
            self.functions = {"room": CentroidFunction(), "wall": CentroidFunction()}
        else:
            from f3dsg.models.loading import load_met_gnn

            self.functions = {
                "room": CentroidFunction(room_model or load_met_gnn("room")),
                "wall": CentroidFunction(wall_model or load_met_gnn("wall")),
            }

    def covariance(self, concept: Concept) -> np.ndarray:
        """Σ of the mode: the concept's own (learned), from its confidence alone (semantic-only), or fixed."""
        if self.mode == "learned":
            return np.array(concept.covariance)
        if self.mode == "semantic-only":
            return factor_covariance(np.ones(2), concept.confidence)
        return self.classic_variance * np.eye(2)

    def factor(self, kind: str, concept: Concept, planes: Sequence[Plane]) -> gtsam.CustomFactor:
        """``κ = ρ' − f(planes)`` of a room or wall (``kind``) on its ``planes``, in the concept's plane order."""
        key = room_key(concept.id) if kind == "room" else wall_key(concept.id)
        return centroid_factor(
            key,
            [plane_key(p.id) for p in planes],
            PlaneExtents.of(planes),
            self.functions[kind],
            self.covariance(concept),
        )


def concept_factors(
    graph: ConceptGraph, scene: Scene, mode: str = "learned", room_model=None, wall_model=None
) -> list[gtsam.CustomFactor]:
    """One factor per room and wall of ``graph`` on the planes of ``scene`` (keys ``room_key``, ``wall_key``,
    ``plane_key``). ``learned`` uses each concept's covariance as the detector set it."""
    maker = ConceptFactors(mode, room_model, wall_model)
    graph.check_planes(scene)
    return [
        maker.factor(kind, concept, [scene.plane(p) for p in concept.planes])
        for kind, concepts in (("room", graph.rooms), ("wall", graph.walls))
        for concept in concepts
    ]

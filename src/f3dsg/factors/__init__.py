"""Factors for GTSAM: a concept's centroid variable tied to its plane variables by a learned or classic model."""

from f3dsg.concepts.covariance import ALPHA, CLASSIC_VARIANCE, EPSILON, MIN_VARIANCE, factor_covariance
from f3dsg.factors.centroids import CentroidFunction
from f3dsg.factors.concept import (
    FACTOR_MODES,
    ConceptFactors,
    centroid_factor,
    concept_factors,
    plane_key,
    room_key,
    wall_key,
)
from f3dsg.factors.planes import PlaneExtents, plane_variable, project_extents

__all__ = [
    "ALPHA",
    "CLASSIC_VARIANCE",
    "EPSILON",
    "FACTOR_MODES",
    "MIN_VARIANCE",
    "CentroidFunction",
    "ConceptFactors",
    "PlaneExtents",
    "centroid_factor",
    "concept_factors",
    "factor_covariance",
    "plane_key",
    "plane_variable",
    "project_extents",
    "room_key",
    "wall_key",
]

"""Concept (and factor) covariances: the Met-GNN's variance scaled by the semantic confidence, ``Σ = α·σ² / max(q, ε)``.

A confident concept with a certain centroid pulls hard; a doubtful one (low tracked confidence q) or an
uncertain one (large σ²) is down-weighted, never switched off entirely (ε bounds the weakening).

* ``ALPHA = 1``: the Met-GNN's σ² is already calibrated on the validation split (68 % of centroid errors
  within 1σ), so at q = 1 the factor's covariance is the expected squared error of its centroid; a SLAM
  evaluation may tune α (the paper's choice, 1e-4, was tuned on its own uncalibrated variances).
* ``EPSILON = 0.05``: a concept at q → 0 is weakened at most 20×.
* ``MIN_VARIANCE`` keeps the information matrix finite when the MC passes agree exactly.
* The semantic-only ablation sets σ² = 1; the classic factor uses ``CLASSIC_VARIANCE``·I whatever q.
"""

from __future__ import annotations

import math

import numpy as np

from f3dsg.errors import InvalidInputError

ALPHA = 1.0
EPSILON = 0.05
MIN_VARIANCE = 1e-6
"""Least variance (m²) per axis, 1 mm standard deviation."""
CLASSIC_VARIANCE = 1e-3
"""Variance (m²) per axis of the classic factor (the fixed covariance of S-Graphs-style factors)."""


def floored_variances(variance) -> tuple[float, float]:
    """``max(σ², MIN_VARIANCE)`` per axis of ``σ² (2,)`` as floats, checked: the part of a factor's variances that
    its confidence does not move, so a location computes it once (``concepts.location.Location``)."""
    values = np.asarray(variance, dtype=float).reshape(-1).tolist()
    if len(values) != 2 or not all(math.isfinite(v) and v >= 0 for v in values):
        raise InvalidInputError(f"the variance must be 2 finite non-negative values, got {values}")
    return max(values[0], MIN_VARIANCE), max(values[1], MIN_VARIANCE)


def weakened_variances(
    floored: tuple[float, float], confidence: float, alpha: float = ALPHA, epsilon: float = EPSILON
) -> tuple[float, float]:
    """``α·floored / max(q, ε)`` per axis, in scalar arithmetic: every concept of an online step is remade with its
    new tracked confidence q, and numpy's per-call cost on two numbers was a tenth of a 1,000-plane step."""
    if not 0.0 <= confidence <= 1.0:
        raise InvalidInputError(f"the confidence q must lie in [0, 1], got {confidence}")
    if not (alpha > 0 and epsilon > 0):
        raise InvalidInputError(f"alpha and epsilon must be positive, got alpha={alpha}, epsilon={epsilon}")
    weakening = max(confidence, epsilon)
    return alpha * floored[0] / weakening, alpha * floored[1] / weakening


def factor_variances(
    variance, confidence: float, alpha: float = ALPHA, epsilon: float = EPSILON
) -> tuple[float, float]:
    """The per-axis variances ``α·max(σ², MIN_VARIANCE) / max(q, ε)`` for ``σ² (2,)`` and a confidence q."""
    return weakened_variances(floored_variances(variance), confidence, alpha, epsilon)


def factor_covariance(variance, confidence: float, alpha: float = ALPHA, epsilon: float = EPSILON) -> np.ndarray:
    """``diag(factor_variances(…))``: the 2 × 2 covariance of a concept factor."""
    return np.diag(factor_variances(variance, confidence, alpha, epsilon))

"""Where a concept is: its centroid and the variance of that centroid, learned (Met-GNN) or classic.

``Locator`` runs the room and wall Met-GNNs over every community of a step in one batched
Monte-Carlo forward per concept type. The classic location is geometric — the mean of the plane
centroids for a room, the middle of the overlap for a wall — with the fixed ``CLASSIC_VARIANCE`` of
S-Graphs-style factors; it is what a detection step carries before it is located, and what the
geometric baseline reports.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from f3dsg.concepts.covariance import ALPHA, CLASSIC_VARIANCE, EPSILON, floored_variances, weakened_variances
from f3dsg.models.mc_dropout import MC_PASSES
from f3dsg.sorting import changed_rows


@dataclass(frozen=True)
class Location:
    """Centroid ``(2,)`` (m), per-axis variance ``(2,)`` (m²), and whether the covariance follows the confidence."""

    centroid: np.ndarray
    variance: np.ndarray
    learned: bool

    @classmethod
    def classic(cls, centroid: np.ndarray) -> "Location":
        """A geometric centroid ``(2,)`` with the fixed classic variance."""
        return cls(np.asarray(centroid, dtype=float), np.full(2, CLASSIC_VARIANCE), False)

    def variances(self, confidence: float, alpha: float = ALPHA, epsilon: float = EPSILON) -> tuple[float, float]:
        """The covariance's diagonal: ``α·σ²/max(q, ε)`` for a learned location, the fixed ``CLASSIC_VARIANCE`` for
        a classic one."""
        if self.learned:
            return weakened_variances(self.floored, confidence, alpha, epsilon)
        sx, sy = self.variance.tolist()
        return sx, sy

    @cached_property
    def floored(self) -> tuple[float, float]:
        """The variance floored and checked once (``covariance.floored_variances``): the concept of a location is
        remade at every step that its tracked confidence moves."""
        return floored_variances(self.variance)

    def covariance(self, confidence: float, alpha: float = ALPHA, epsilon: float = EPSILON) -> np.ndarray:
        """``diag(variances(…))``, 2 × 2."""
        return np.diag(self.variances(confidence, alpha, epsilon))


class Locator:
    """The room and wall Met-GNNs (the shipped ones by default), with M Monte-Carlo passes."""

    def __init__(self, room_model=None, wall_model=None, passes: int = MC_PASSES) -> None:
        from f3dsg.models.loading import load_met_gnn

        self.models = {"room": room_model or load_met_gnn("room"), "wall": wall_model or load_met_gnn("wall")}
        self.passes = passes

    def locate(
        self,
        kind: str,
        communities: list[np.ndarray],
        centroids: np.ndarray,
        normals: np.ndarray,
        lengths: np.ndarray,
        seed: int = 0,
    ) -> list[Location]:
        """Locations of ``communities`` (row indices into the plane arrays ``(N, 2)``, ``(N, 2)``, ``(N,)``)."""
        if not communities:
            return []
        rows = np.concatenate(communities)
        batch = np.repeat(np.arange(len(communities)), [len(c) for c in communities])
        mean, variance = self.models[kind].predict(
            centroids[rows], normals[rows], lengths[rows], batch, len(communities), self.passes, seed
        )
        return [Location(m, v, True) for m, v in zip(mean.numpy(), variance.numpy())]


class KnownLocations:
    """Each concept's Met-GNN location, kept from step to step while none of its planes moves: a concept's
    location depends on its planes' geometry alone (its passes do not depend on the other concepts'), so a
    concept whose planes kept their geometry keeps its location, the same numbers. A step compares the planes'
    geometry with the step before's in one vectorised pass; a concept with a plane that moved is located again."""

    def __init__(self) -> None:
        self.ids = np.zeros(0, dtype=np.int64)
        self.geometry = np.zeros((0, 5))
        self.moved: frozenset[int] = frozenset()
        """The planes that are new or whose geometry changed at this step."""
        self.located: dict[str, dict[frozenset[int], tuple]] = {"room": {}, "wall": {}}
        """Per concept type, each concept of the last step as located (``(planes, confidence, Location)``), by its
        planes."""

    def __len__(self) -> int:
        return sum(len(table) for table in self.located.values())

    def step(self, ids: np.ndarray, geometry: np.ndarray) -> None:
        """Note the planes ``ids`` that are new or whose ``geometry`` (rows of centroid, normal, length) changed
        since the last step."""
        ids = np.asarray(ids, dtype=np.int64)
        self.moved = frozenset(ids[changed_rows(ids, geometry, self.ids, self.geometry)].tolist())
        self.ids, self.geometry = ids.copy(), geometry.copy()

    def held(self, kind: str, concepts: list) -> list:
        """This step's ``concepts`` of ``kind`` (named tuples ``(planes, confidence, location)``) at the locations
        held for them, None where none holds: one with the planes and confidence of a concept of the last step is
        that concept (the same object), one with its planes at another confidence takes its location."""
        table, moved = self.located[kind], self.moved
        out = []
        for concept in concepts:
            planes, confidence, _ = concept
            was = table.get(planes)
            if was is None or not moved.isdisjoint(planes):
                out.append(None)
            else:
                out.append(was if was[1] == confidence else type(concept)(planes, confidence, was[2]))
        return out

    def keep(self, kind: str, located: list) -> None:
        """Keep this step's ``located`` concepts of ``kind``, and only these, for the next step."""
        self.located[kind] = {concept[0]: concept for concept in located}

"""The SLAM backend: iSAM2 over keyframes, plane landmarks and concept centroids.

Variables: keyframe k is ``Pose3`` X(k), map plane j the ``OrientedPlane3`` ``plane_key(j)``, a room or wall
its ``Point2`` ``room_key`` / ``wall_key``. Factors: a prior on X(0); ``BetweenFactorPose3`` odometry;
``OrientedPlane3Factor`` per plane measurement (Gaussian: GTSAM's Python binding of that factor takes no robust
model, and the association's χ² gate keeps outliers out); the concept factors of ``f3dsg.factors``.
Every factor carries a *tag* (what it stands for), so that it can be replaced or removed by what it means
rather than by iSAM2's slot index, which the backend reads from each update's result. A variable whose
last factor goes (a concept that vanished), or that is merged into another, gets a weak prior at its current
estimate first, so the system stays determined (``research/slam_eval_gtsam.md`` §3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable

import gtsam
import numpy as np

from f3dsg.factors.concept import plane_key

ORPHAN_SIGMA = 100.0
"""σ (m and rad) of the weak prior that keeps a variable without factors determined."""


def pose_key(keyframe: int) -> int:
    return gtsam.symbol("x", keyframe)


@dataclass(frozen=True)
class BackendSettings:
    """iSAM2 knobs: relinearise variables whose update exceeds ``relinearize_threshold`` at every step."""

    relinearize_threshold: float = 0.01
    start_sigma: float = 1e-4
    """σ of the prior on the first keyframe (the map frame is the robot's start)."""


class Backend:
    """iSAM2 with tagged factors; queue changes with ``add``/``remove``/``insert``, apply them with ``update``."""

    def __init__(self, settings: BackendSettings = BackendSettings()) -> None:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(settings.relinearize_threshold)
        params.relinearizeSkip = 1
        self.isam = gtsam.ISAM2(params)
        self.settings = settings
        self.slots: dict[Hashable, int] = {}
        self.keys_of: dict[Hashable, tuple[int, ...]] = {}
        self.factors_on: dict[int, set[Hashable]] = {}
        self.held: set[int] = set()
        """Variables that got a weak prior (once is enough)."""
        self._graph, self._values, self._tags, self._removals = gtsam.NonlinearFactorGraph(), gtsam.Values(), [], []
        self.estimate = gtsam.Values()

    def insert(self, key: int, value) -> None:
        """A new variable's initial value (``Pose3``, ``OrientedPlane3`` or a ``Point2`` as a 2-vector)."""
        self._values.insert(
            key, value if isinstance(value, (gtsam.Pose3, gtsam.OrientedPlane3)) else np.asarray(value, dtype=float)
        )

    def exists(self, key: int) -> bool:
        return self.isam.valueExists(key) or self._values.exists(key)

    def add(self, tag: Hashable, factor: gtsam.NonlinearFactor) -> None:
        if tag in self.slots or tag in self._tags:
            raise ValueError(f"factor {tag!r} is already in the graph")
        self._graph.add(factor)
        self._tags.append(tag)
        keys = tuple(factor.keys())
        self.keys_of[tag] = keys
        for key in keys:
            self.factors_on.setdefault(key, set()).add(tag)

    def remove(self, tag: Hashable) -> None:
        """Take a factor that is in iSAM2 out at the next update; a variable left without factors gets a weak prior."""
        if tag not in self.slots:
            raise ValueError(f"factor {tag!r} is not in iSAM2 (not added, already removed, or still queued)")
        self._removals.append(self.slots.pop(tag))
        for key in self.keys_of.pop(tag):
            self.factors_on[key].discard(tag)
            if not self.factors_on[key]:
                self.hold(key)

    def has(self, tag: Hashable) -> bool:
        return tag in self.slots or tag in self._tags

    def tags(self, prefix: str) -> list[Hashable]:
        """Tags of live factors whose tag is a tuple starting with ``prefix``."""
        return [t for t in (*self.slots, *self._tags) if isinstance(t, tuple) and t and t[0] == prefix]

    def hold(self, key: int) -> None:
        """A weak prior at the variable's current estimate, once: for a variable whose remaining factors no longer
        determine it (a merged plane keeps only concept factors until they are replaced)."""
        if key in self.held:
            return
        self.held.add(key)
        value = self.estimate if self.estimate.exists(key) else self._values
        if gtsam.Symbol(key).chr() == ord("p"):
            prior = _plane_prior(key, value.atOrientedPlane3(key))
        else:
            prior = gtsam.PriorFactorPoint2(key, value.atPoint2(key), gtsam.noiseModel.Isotropic.Sigma(2, ORPHAN_SIGMA))
        self._graph.add(prior)
        self._tags.append(("held", key))

    def update(self, iterations: int = 1) -> None:
        """Apply the queued changes in one iSAM2 update (plus ``iterations − 1`` relinearising ones)."""
        result = self.isam.update(self._graph, self._values, self._removals)
        for tag, slot in zip(self._tags, result.getNewFactorsIndices()):
            self.slots[tag] = int(slot)
        self._graph, self._values, self._tags, self._removals = gtsam.NonlinearFactorGraph(), gtsam.Values(), [], []
        for _ in range(iterations - 1):
            self.isam.update()
        self.estimate = self.isam.calculateEstimate()

    def pose(self, keyframe: int) -> gtsam.Pose3:
        return self.estimate.atPose3(pose_key(keyframe))

    def poses(self, count: int) -> np.ndarray:
        """Planar estimates ``(count, 3)`` (x, y, yaw) of keyframes 0 … count − 1."""
        out = np.empty((count, 3))
        for k in range(count):
            p = self.estimate.atPose3(pose_key(k))
            out[k] = (p.x(), p.y(), p.rotation().yaw())
        return out

    def plane(self, plane_id: int) -> gtsam.OrientedPlane3:
        return self.estimate.atOrientedPlane3(plane_key(plane_id))

    def point(self, key: int) -> np.ndarray:
        """The estimate ``(2,)`` of a ``Point2`` variable (a room's or a wall's centroid)."""
        return self.estimate.atPoint2(key)

    def pose_covariance(self, keyframe: int) -> np.ndarray:
        """Marginal covariance ``(6, 6)`` of a keyframe, in ``Pose3`` tangent order (rotation, translation)."""
        return self.isam.marginalCovariance(pose_key(keyframe))


def odometry_factor(keyframe: int, motion: gtsam.Pose3, sigmas: np.ndarray) -> gtsam.BetweenFactorPose3:
    """The measured motion from keyframe − 1 to keyframe, weighted by its drift σ (``OdometrySettings.sigmas``)."""
    return gtsam.BetweenFactorPose3(
        pose_key(keyframe - 1),
        pose_key(keyframe),
        motion,
        gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas, dtype=float)),
    )


def start_prior(pose: gtsam.Pose3, sigma: float) -> gtsam.PriorFactorPose3:
    return gtsam.PriorFactorPose3(pose_key(0), pose, gtsam.noiseModel.Isotropic.Sigma(6, sigma))


def plane_factor(
    keyframe: int, plane_id: int, measurement: np.ndarray, sigmas: np.ndarray
) -> gtsam.OrientedPlane3Factor:
    """A plane ``measurement`` (n, d) in keyframe's frame, σ (normal, normal, offset): isotropic on the normal,
    since the order of the ``Unit3`` tangent basis depends on the normal."""
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas, dtype=float))
    return gtsam.OrientedPlane3Factor(
        np.asarray(measurement, dtype=float), noise, pose_key(keyframe), plane_key(plane_id)
    )


def _plane_prior(key: int, plane: gtsam.OrientedPlane3) -> gtsam.CustomFactor:
    """A weak prior on a plane variable: the error vector to ``plane`` with its exact Jacobian."""
    target = gtsam.OrientedPlane3(plane.planeCoefficients())

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians) -> np.ndarray:
        h = np.zeros((3, 3), order="F")
        e = values.atOrientedPlane3(key).errorVector(target, h, None)
        if jacobians is not None:
            jacobians[0] = h
        return e

    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(3, ORPHAN_SIGMA), [key], error)

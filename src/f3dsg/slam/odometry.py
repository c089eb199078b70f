"""Wheel odometry between keyframes, with the drift of a real one.

The true motion from keyframe k−1 to k, in the frame of k−1, is (dx, dy, dθ). The measured one adds
independent Gaussian noise: σ = ``translation`` · distance on x and y, σ = ``heading_per_metre`` · distance
+ ``rotation`` · |dθ| on the heading, and tight noise (``tight``) on z, roll and pitch, which a wheeled robot
barely moves in. Each σ is floored at ``tight`` so that a keyframe taken on the spot still has a proper
noise model. The same σ, as a ``Pose3`` noise model, weighs the odometry factor of the backend.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gtsam
import numpy as np

from f3dsg.errors import checked_numbers


@dataclass(frozen=True)
class OdometrySettings:
    """Drift of the odometry (``research/slam_eval_gtsam.md`` §5): shares of the motion, and rad per m."""

    translation: float = 0.02
    heading_per_metre: float = math.radians(1.0)
    rotation: float = 0.02
    tight: float = 1e-3
    """σ (m and rad) of z, roll and pitch, and the floor of every other σ."""

    def __post_init__(self) -> None:
        checked_numbers(self, ("translation", "heading_per_metre", "rotation"), strict=False)
        checked_numbers(self, ("tight",))

    def sigmas(self, motion: np.ndarray) -> np.ndarray:
        """``(6,)`` σ in ``Pose3`` tangent order (roll, pitch, yaw, x, y, z) of a motion (dx, dy, dθ)."""
        distance = math.hypot(motion[0], motion[1])
        heading = self.heading_per_metre * distance + self.rotation * abs(motion[2])
        planar = self.translation * distance
        return np.maximum([self.tight, self.tight, heading, planar, planar, self.tight], self.tight)


def pose3(pose: np.ndarray) -> gtsam.Pose3:
    """A planar pose (x, y, yaw) as a ``Pose3`` on the floor."""
    return gtsam.Pose3(gtsam.Rot3.Yaw(float(pose[2])), np.array([pose[0], pose[1], 0.0]))


def relative_motion(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """(dx, dy, dθ) of ``after`` in the frame of ``before`` (both (x, y, yaw))."""
    c, s = math.cos(before[2]), math.sin(before[2])
    dx, dy = after[0] - before[0], after[1] - before[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, math.remainder(after[2] - before[2], math.tau)])


def measure_odometry(poses: np.ndarray, settings: OdometrySettings, rng: np.random.Generator) -> list[gtsam.Pose3]:
    """Measured motions between consecutive keyframes ``(K, 3)``: K − 1 noisy ``Pose3``s."""
    out = []
    for before, after in zip(poses[:-1], poses[1:]):
        motion = relative_motion(before, after)
        roll, pitch, yaw, x, y, z = rng.normal(0.0, settings.sigmas(motion))
        rotation = gtsam.Rot3.Ypr(motion[2] + yaw, pitch, roll)
        out.append(gtsam.Pose3(rotation, np.array([motion[0] + x, motion[1] + y, z])))
    return out

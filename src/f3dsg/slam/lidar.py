"""A 2-D scanning LiDAR, ray-cast against the wall surfaces of a floor plan with its openings open.

Each surface in range is intersected with the beams inside the angle it spans from the sensor, all pairs at
once (the two cross products that solve ``p + t·u = a + s·(b − a)``); the nearest hit is the return. The
range gets Gaussian noise; a share of the beams is dropped, and so is every beam that hits nothing within ``max_range``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from f3dsg.errors import InvalidInputError, checked_numbers
from f3dsg.slam.world import NO_FACE, World


@dataclass(frozen=True)
class LidarSettings:
    """A SICK LMS1xx-like scanner (``research/slam_eval_gtsam.md`` §5); lengths in m, angles in rad."""

    field_of_view: float = math.tau
    resolution: float = math.radians(0.5)
    max_range: float = 20.0
    min_range: float = 0.05
    range_noise: float = 0.02
    """Standard deviation of each range (m)."""
    dropout: float = 0.01
    """Share of beams that return nothing."""
    height: float = 0.5
    """Height (m) of the scan plane above the floor: the z of every scan point."""

    def __post_init__(self) -> None:
        checked_numbers(self, ("field_of_view", "resolution", "max_range", "height"))
        checked_numbers(self, ("min_range", "range_noise", "dropout"), strict=False)
        if self.field_of_view > math.tau + 1e-9:
            raise InvalidInputError(f"lidar field_of_view must be at most 2π (360°), got {self.field_of_view!r}")
        if not self.min_range < self.max_range:
            raise InvalidInputError(f"lidar min_range must be below max_range, got {self.min_range!r}")
        if not self.dropout < 1.0:
            raise InvalidInputError(f"lidar dropout must lie in [0, 1), got {self.dropout!r}")

    @property
    def bearings(self) -> np.ndarray:
        """Beam angles (rad) in the sensor frame, counter-clockwise, centred on the x axis."""
        count = max(1, int(round(self.field_of_view / self.resolution)))
        if self.field_of_view >= math.tau - 1e-9:
            return -math.pi + self.resolution * np.arange(count)
        return -0.5 * self.field_of_view + self.field_of_view * np.arange(count) / max(count - 1, 1)


@dataclass(frozen=True)
class Scan:
    """One scan in the sensor frame: ``bearings (B,)`` rad and ``ranges (B,)`` m (nan: no return), and for
    evaluation only the true hit ``faces (B,)`` (``NO_FACE`` where none) and true ``hits (B, 2)`` in the map."""

    bearings: np.ndarray
    ranges: np.ndarray
    faces: np.ndarray
    hits: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.ranges)

    def points(self) -> np.ndarray:
        """Returns as ``(N, 2)`` points in the sensor frame, in beam order."""
        keep = self.valid
        r, a = self.ranges[keep], self.bearings[keep]
        return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def cast(world: World, pose: np.ndarray, bearings: np.ndarray, max_range: float) -> tuple[np.ndarray, np.ndarray]:
    """True ranges ``(B,)`` (inf where nothing is hit within ``max_range``) and the index of the surface hit
    ``(B,)`` (-1 for none) of beams from ``pose`` (x, y, yaw) at evenly spaced ``bearings`` (sensor frame).

    Each surface in range is tested only against the beams inside the angle it spans from the sensor, so the
    work follows the beam–surface pairs that can meet, not all beams times all surfaces.
    """
    origin = np.asarray(pose[:2], dtype=float)
    bearings = np.asarray(bearings, dtype=float)
    count = len(bearings)
    ranges, hit = np.full(count, np.inf), np.full(count, -1, dtype=np.int64)
    a, b = world.surfaces[:, 0], world.surfaces[:, 1]
    index = np.nonzero(_distance_to_segments(origin, a, b) <= max_range)[0]
    if not len(index) or not count:
        return ranges, hit
    step = (bearings[-1] - bearings[0]) / (count - 1) if count > 1 else math.tau
    full_circle = count * step >= math.tau - 1e-9
    first = bearings[0] + pose[2]
    start = np.arctan2(a[index, 1] - origin[1], a[index, 0] - origin[0])
    span = (
        np.remainder(np.arctan2(b[index, 1] - origin[1], b[index, 0] - origin[0]) - start + math.pi, math.tau) - math.pi
    )
    low = np.remainder(np.where(span < 0, start + span, start) - first, math.tau)  # angle from the first beam
    lo = np.ceil(low / step - 1e-9).astype(np.int64)
    hi = np.floor((low + np.abs(span)) / step + 1e-9).astype(np.int64)
    sizes = np.maximum(hi - lo + 1, 0)
    surface = np.repeat(np.arange(len(index)), sizes)
    beam = np.repeat(lo, sizes) + np.arange(int(sizes.sum())) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    beam = np.remainder(beam, count) if full_circle else beam
    inside = (beam >= 0) & (beam < count)
    beam, surface = beam[inside], surface[inside]
    angles = first + step * beam
    u = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    e = b[index[surface]] - a[index[surface]]
    w = a[index[surface]] - origin
    denominator = u[:, 0] * e[:, 1] - u[:, 1] * e[:, 0]  # u × e
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / denominator  # (w × e) / (u × e)
        s = (w[:, 0] * u[:, 1] - w[:, 1] * u[:, 0]) / denominator  # (w × u) / (u × e)
    valid = (np.abs(denominator) > 1e-12) & (t > 1e-9) & (t <= max_range) & (s >= -1e-9) & (s <= 1.0 + 1e-9)
    beam, surface, t = beam[valid], surface[valid], t[valid]
    if not len(beam):
        return ranges, hit
    order = np.lexsort((t, beam))
    beam, surface, t = beam[order], surface[order], t[order]
    nearest = np.r_[True, beam[1:] != beam[:-1]]
    ranges[beam[nearest]] = t[nearest]
    hit[beam[nearest]] = index[surface[nearest]]
    return ranges, hit


def _distance_to_segments(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    e = b - a
    s = np.clip(np.einsum("ij,ij->i", point - a, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-18), 0.0, 1.0)
    return np.linalg.norm(a + s[:, None] * e - point, axis=1)


def scan(world: World, pose: np.ndarray, settings: LidarSettings, rng: np.random.Generator) -> Scan:
    """A noisy scan from ``pose`` (x, y, yaw): ranges with noise, dropped beams and misses as nan."""
    bearings = settings.bearings
    true, surface = cast(world, pose, bearings, settings.max_range)
    noise = (
        rng.normal(0.0, settings.range_noise, size=len(bearings)) if settings.range_noise else np.zeros(len(bearings))
    )
    dropped = rng.random(len(bearings)) < settings.dropout
    ranges = true + noise
    ranges[dropped | ~np.isfinite(true) | (ranges < settings.min_range) | (ranges > settings.max_range)] = np.nan
    faces = np.where(surface >= 0, world.surface_faces[np.maximum(surface, 0)], NO_FACE)
    faces[~np.isfinite(ranges)] = NO_FACE
    angles = pose[2] + bearings
    hits = np.asarray(pose[:2]) + np.where(np.isfinite(true), true, 0.0)[:, None] * np.stack(
        [np.cos(angles), np.sin(angles)], 1
    )
    return Scan(bearings, ranges, faces, hits)

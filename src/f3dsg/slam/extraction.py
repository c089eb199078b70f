"""Line segments from a 2-D scan by split-and-merge, each one a vertical plane seen from the sensor.

1. *Breakpoints* (Borges and Aldon's adaptive rule): consecutive returns more than
   ``r·sin Δφ / sin(λ − Δφ) + breakpoint_noise`` apart, or more than ``max_missing_beams`` beams apart, lie
   on different surfaces; λ = ``breakpoint_angle`` is the most grazing incidence still read as one surface.
2. *Split*: a run of points is cut at the point farthest from the chord between its ends while that point is
   more than ``split_distance`` off it (iterative end-point fit).
3. *Merge*: neighbouring pieces whose joint total-least-squares line keeps every point within
   ``merge_distance``, and their root-mean-square distance within ``max_rms``, are one piece again.
4. *Fit*: a total-least-squares line per piece; its extent is the span of its points along the line. Pieces
   shorter than ``min_length`` or with fewer than ``min_points`` points are dropped. The normal points
   towards the sensor, so the two faces of one wall are two planes with opposite normals. A piece whose points
   scatter round its line by more than ``max_rms`` (1.5σ: one bent round a corner) is dropped.

5. *Bridge*: two pieces that follow each other round the sensor on one line (normals within
   ``bridge_angle``, each within ``bridge_offset`` of the other's line), less than ``bridge_gap`` apart, with
   every beam between them passing through that line (a door), are one segment: the ground truth keeps a face
   interrupted by a door as one plane (docs/method.md §2). Pieces of two rooms' faces on one line, apart by a
   partition wall, are never seen through one gap, so they stay two planes; nor are pieces on either side of a
   junction, where a wall seen through the gap runs on from its end, more than a wall's thickness beyond the line.

The fit's uncertainty (range noise σ over the points' spread) becomes the plane measurement's noise:
σ_α² = σ² / Σ s_i² for the normal's angle and σ_d² = σ² / N + (s̄ σ_α)² for the offset, s the points'
positions along the line and s̄ that of their mean from the foot of the sensor's perpendicular, each floored
(``normal_sigma_floor``, ``offset_sigma_floor``) for what the model leaves out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from f3dsg.errors import InvalidInputError, checked_count, checked_numbers
from f3dsg.floorplan.ground_truth import MERGE_GAP
from f3dsg.geometry import MAX_WALL_THICKNESS

BRIDGE_LOOKAHEAD = 6
"""How many pieces further round the sensor the other side of a door is looked for."""


@dataclass(frozen=True)
class ExtractionSettings:
    """Thresholds of the extraction (m, rad); the defaults suit a 2 cm range noise at 0.5° resolution."""

    split_distance: float = 0.06
    """Largest distance of a point from its piece's chord before the piece is cut (3σ of the 2 cm range noise)."""
    merge_distance: float = 0.1
    """Largest distance of a point from the joint line of two neighbouring pieces that are joined again (5σ):
    a straight wall cut by the noise is one piece again, a corner is not."""
    breakpoint_angle: float = math.radians(10.0)
    breakpoint_noise: float = 0.06
    max_missing_beams: int = 2
    min_length: float = 0.3
    min_points: int = 10
    max_rms: float = 0.03
    """Largest root-mean-square distance of a piece's points from its line (1.5σ): a piece bent round a corner
    that the split missed is dropped, not fitted."""
    bridge_angle: float = math.radians(2.0)
    bridge_offset: float = 0.05
    bridge_gap: float = MERGE_GAP
    normal_sigma_floor: float = math.radians(0.5)
    offset_sigma_floor: float = 0.01

    def __post_init__(self) -> None:
        checked_numbers(
            self,
            (
                "split_distance",
                "merge_distance",
                "breakpoint_angle",
                "breakpoint_noise",
                "min_length",
                "max_rms",
                "bridge_angle",
                "bridge_offset",
                "bridge_gap",
                "normal_sigma_floor",
                "offset_sigma_floor",
            ),
        )
        if not self.breakpoint_angle < math.pi / 2:
            raise InvalidInputError(f"extraction breakpoint_angle must be below 90°, got {self.breakpoint_angle!r}")
        checked_count(self.max_missing_beams, "extraction max_missing_beams", least=0)
        checked_count(self.min_points, "extraction min_points", least=2)


@dataclass(frozen=True)
class Segment:
    """A line seen in one scan, in the sensor frame: the middle of its extent ``centroid (2,)``, unit ``normal
    (2,)`` towards the sensor, ``length``, ``ends (2, 2)``, the measurement σ of its normal angle and offset,
    and ``beams``, the scan's beam indices of its points."""

    centroid: np.ndarray
    normal: np.ndarray
    length: float
    ends: np.ndarray
    normal_sigma: float
    offset_sigma: float
    beams: np.ndarray

    @property
    def offset(self) -> float:
        """d of the line n·x + d = 0 (positive: the sensor is on the normal's side)."""
        return float(-self.normal @ self.centroid)

    @property
    def measurement(self) -> np.ndarray:
        """The vertical plane (n_x, n_y, 0, d) in the sensor's frame, as ``OrientedPlane3`` coefficients."""
        return np.array([self.normal[0], self.normal[1], 0.0, self.offset])

    @property
    def sigmas(self) -> np.ndarray:
        """σ of the measurement in ``OrientedPlane3``'s local coordinates (the normal's two, then d)."""
        return np.array([self.normal_sigma, self.normal_sigma, self.offset_sigma])


def extract_segments(
    ranges: np.ndarray, bearings: np.ndarray, range_noise: float, settings: ExtractionSettings = ExtractionSettings()
) -> list[Segment]:
    """Segments of one scan: ``ranges (B,)`` m (nan: no return) at evenly spaced ``bearings (B,)`` rad."""
    beams = np.nonzero(np.isfinite(ranges))[0]
    if len(beams) < settings.min_points:
        return []
    r, a = ranges[beams], bearings[beams]
    points = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    step = (bearings[-1] - bearings[0]) / (len(bearings) - 1)
    full_circle = len(bearings) * step >= math.tau - 1e-9
    runs = _runs(points, r, beams, step, len(bearings), full_circle, settings)
    pieces = [
        piece for run in runs for piece in _merged(points, _split(points, run, settings.split_distance), settings)
    ]
    fitted = [(piece, _fit(points[piece], beams[piece], range_noise, settings)) for piece in pieces]
    fitted = [(piece, segment) for piece, segment in fitted if segment is not None]
    return [segment for _, segment in _bridged(points, fitted, ranges, bearings, range_noise, full_circle, settings)]


def _bridged(points, fitted, ranges, bearings, range_noise, full_circle, settings):
    """``(piece, segment)`` pairs on one line with a door between them, joined (rule 5). The next piece on the
    line may come after pieces seen through the door, which lie beyond the line."""
    out = list(fitted)
    k = 0
    while k < len(out):
        for step in range(1, min(BRIDGE_LOOKAHEAD, len(out) - 1) + 1):
            j = k + step
            if j >= len(out) and not full_circle:
                break
            j %= len(out)
            joint = _bridge(points, *out[k], *out[j], [seg for _, seg in out], ranges, bearings, range_noise, settings)
            if joint is not None:
                out[k] = joint
                del out[j]
                k -= int(j < k)
                break
        else:
            k += 1
    return out


def _bridge(points, piece_a, a: "Segment", piece_b, b: "Segment", others, ranges, bearings, range_noise, settings):
    """The joint segment of ``a`` and the piece ``b`` that follows it round the sensor, or None; ``others``
    are the scan's segments, among which a wall running on from an end of the gap, away beyond the line,
    makes it a junction of two spaces rather than a door in one wall."""
    if a.normal @ b.normal < math.cos(settings.bridge_angle):
        return None
    if (
        abs(a.normal @ b.centroid + a.offset) > settings.bridge_offset
        or abs(b.normal @ a.centroid + b.offset) > settings.bridge_offset
    ):
        return None
    direction = np.array([-a.normal[1], a.normal[0]])
    along_a, along_b = a.ends @ direction, b.ends @ direction
    gap = max(along_b.min() - along_a.max(), along_a.min() - along_b.max())
    if not 0.0 < gap < settings.bridge_gap:
        return None
    between = np.arange(a.beams[-1] + 1, b.beams[0] + (0 if b.beams[0] > a.beams[-1] else len(ranges))) % len(ranges)
    u = np.stack([np.cos(bearings[between]), np.sin(bearings[between])], axis=1)
    facing = u @ a.normal
    with np.errstate(divide="ignore", invalid="ignore"):
        to_line = np.where(facing < 0, a.offset / -facing, np.inf)
    through = ~np.isfinite(ranges[between]) | (ranges[between] > to_line + 3.0 * range_noise)
    if not through.all():
        return None
    gap_ends = np.array(
        [
            a.ends[np.argmax(along_a * np.sign(along_b.mean() - along_a.mean()))],
            b.ends[np.argmax(along_b * np.sign(along_a.mean() - along_b.mean()))],
        ]
    )
    for other in others:
        behind = -(other.ends @ a.normal + a.offset)  # how far beyond a's line each end lies
        near = (
            np.linalg.norm(other.ends[:, None, :] - gap_ends[None, :, :], axis=2).min(axis=1)
            < 2 * settings.bridge_offset
        )
        if np.any(near & (behind.max() > MAX_WALL_THICKNESS)):
            return None
    joint = np.r_[piece_a, piece_b]
    segment = _fit(points[joint], np.r_[a.beams, b.beams], range_noise, settings)
    return None if segment is None else (joint, segment)


def _runs(points, ranges, beams, step, count, full_circle, settings) -> list[np.ndarray]:
    """Index runs of points on one surface each, split at breakpoints (wrapping round a full circle)."""
    gap_beams = np.diff(beams)
    distance = np.linalg.norm(np.diff(points, axis=0), axis=1)
    if full_circle:
        gap_beams = np.r_[gap_beams, beams[0] + count - beams[-1]]
        distance = np.r_[distance, np.linalg.norm(points[0] - points[-1])]
    angle = np.minimum(gap_beams * step, settings.breakpoint_angle * 0.99)
    near = np.minimum(ranges, np.roll(ranges, -1))[: len(angle)]
    reach = near * np.sin(angle) / np.sin(settings.breakpoint_angle - angle) + settings.breakpoint_noise
    breaks = (gap_beams > settings.max_missing_beams + 1) | (distance > reach)
    order = np.arange(len(points))
    if full_circle and breaks.any():
        first = int(np.nonzero(breaks)[0][0]) + 1  # start right after a break, so no run wraps unseen
        order, breaks = np.roll(order, -first), np.roll(breaks, -first)
    cut = np.nonzero(breaks[: len(order) - 1])[0] + 1
    return [run for run in np.split(order, cut) if len(run) >= settings.min_points]


def _split(points: np.ndarray, run: np.ndarray, threshold: float) -> list[np.ndarray]:
    """Iterative end-point fit: cut runs at the point farthest from their chord while it is off by more than
    ``threshold``; the cut point ends one piece and starts the next."""
    pieces, todo = [], [run]
    while todo:
        current = todo.pop()
        if len(current) < 3:
            pieces.append(current)
            continue
        start, end = points[current[0]], points[current[-1]]
        chord = end - start
        size = np.linalg.norm(chord)
        offsets = points[current] - start
        if size < 1e-9:
            far = np.linalg.norm(offsets, axis=1)
        else:
            far = np.abs(offsets[:, 0] * chord[1] - offsets[:, 1] * chord[0]) / size
        k = int(np.argmax(far[1:-1])) + 1
        if far[k] <= threshold:
            pieces.append(current)
            continue
        todo += [current[k:], current[: k + 1]]
    return sorted(pieces, key=lambda piece: int(np.nonzero(run == piece[0])[0][0]))


def _line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Total-least-squares line: the points' mean, unit direction, and each point's distance from the line."""
    mean = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - mean, full_matrices=False)
    direction = vt[0]
    normal = np.array([-direction[1], direction[0]])
    return mean, direction, np.abs((points - mean) @ normal)


def _merged(points: np.ndarray, pieces: list[np.ndarray], settings: ExtractionSettings) -> list[np.ndarray]:
    """Neighbouring pieces joined while their joint line keeps their points within ``merge_distance`` (and
    their scatter within ``max_rms``)."""
    out: list[np.ndarray] = []
    for piece in pieces:
        if out and len(out[-1]) + len(piece) >= 3:
            joint = np.unique(np.r_[out[-1], piece])
            order = np.r_[out[-1], piece[~np.isin(piece, out[-1])]]
            residuals = _line(points[joint])[2]
            if residuals.max() <= settings.merge_distance and math.sqrt(np.mean(residuals**2)) <= settings.max_rms:
                out[-1] = order
                continue
        out.append(piece)
    return out


def _fit(points: np.ndarray, beams: np.ndarray, range_noise: float, settings: ExtractionSettings) -> Segment | None:
    if len(points) < settings.min_points:
        return None
    mean, direction, residuals = _line(points)
    if math.sqrt(np.mean(residuals**2)) > settings.max_rms:
        return None
    along = (points - mean) @ direction
    lo, hi = float(along.min()), float(along.max())
    if hi - lo < settings.min_length:
        return None
    normal = np.array([-direction[1], direction[0]])
    if normal @ mean > 0:  # towards the sensor at the origin
        normal, direction, along, lo, hi = -normal, -direction, -along, -hi, -lo
    centroid = mean + 0.5 * (lo + hi) * direction
    spread = float(np.sum((along - along.mean()) ** 2))
    normal_sigma = max(range_noise / math.sqrt(max(spread, 1e-12)), settings.normal_sigma_floor)
    foot = float(mean @ direction)  # position of the mean along the line from the sensor's foot point
    offset_sigma = max(
        math.sqrt(range_noise**2 / len(points) + (foot * normal_sigma) ** 2), settings.offset_sigma_floor
    )
    ends = np.stack([mean + lo * direction, mean + hi * direction])
    return Segment(centroid, normal, hi - lo, ends, normal_sigma, offset_sigma, beams)

"""The plane front end: which map plane each new segment is, the map planes' extents, and merges.

*Association.* A segment measured at keyframe k is compared with every map plane through its innovation
in k's frame, ν = (Δα, Δd) between the measured and the predicted normal angle and offset, with covariance
S = R + R_map + J P Jᵀ: R the segment's fit noise, R_map a floor for the map plane's own uncertainty,
P the predicted pose's marginal covariance (yaw, x, y) and J = ∂(α, d)/∂(yaw, x, y). It may be that plane
when νᵀS⁻¹ν is within the χ² ``gate`` and the segment overlaps the plane's extent along the wall by at least
``min_overlap`` (or half its own length, if shorter); of those, the one it overlaps most wins (then the
smallest νᵀS⁻¹ν), otherwise it starts a new plane. The χ² test cannot tell apart the faces of two rooms on
one wall line, a partition's thickness apart; the overlap can, so a segment that only continues a plane
starts a new one.

*Extents.* A map plane's centroid and length come from the ends of all its segments, placed by the current
pose estimates and projected on the current plane estimate; a 2-D LiDAR measures no height.

*Merges.* Map planes that have converged onto one (normals within ``merge_angle``, offsets within
``merge_offset``, extents overlapping by ``min_overlap``) become the oldest of them, and so does a shorter plane
that lies on a longer one: both its ends within ``merge_offset`` of the longer's line, at least half of it (and
``min_overlap``) on the longer's extent, normals within ``lie_on_angle``. A short plane's normal is a few scan
points' (a wall end, a corner), so it comes out degrees off the surface it is part of and never converges; its
segments then shape the merged plane's extent but measure no more (their tilt would bend the surface and, through
it, the poses that see it).

*Provenance, for evaluation only.* Each segment counts the ground-truth faces its points hit; a map plane's
face is the majority of its points. No method reads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely

from f3dsg.errors import checked_numbers
from f3dsg.geometry import segment_endpoints, tangent
from f3dsg.slam.extraction import Segment
from f3dsg.slam.world import NO_FACE

FRONT_END_VERSION = 3
"""Revision of the association and the merges, raised whenever they change a robot run's map: caches of robot
runs key on it. 2: a shorter plane merges into a longer one it lies on. 3: that shorter plane's segments then
shape the extent only."""


@dataclass(frozen=True)
class FrontEndSettings:
    gate: float = 9.21
    """χ² bound of the innovation (2 degrees of freedom, 99 %)."""
    min_overlap: float = 0.1
    """Least overlap (m) along a wall of a segment with the map plane it joins, and of two planes that merge."""
    map_normal_sigma: float = math.radians(1.0)
    map_offset_sigma: float = 0.03
    merge_angle: float = math.radians(2.0)
    merge_offset: float = 0.05
    lie_on_angle: float = math.radians(15.0)
    """Most angle between the normals of a shorter plane and the longer one it lies on, for them to merge."""

    def __post_init__(self) -> None:
        checked_numbers(
            self,
            (
                "gate",
                "min_overlap",
                "map_normal_sigma",
                "map_offset_sigma",
                "merge_angle",
                "merge_offset",
                "lie_on_angle",
            ),
        )


class _Rows:
    """A growing array of ``(2, 2)`` rows (appends in amortised constant time, read as one array)."""

    def __init__(self) -> None:
        self.data, self.count = np.empty((64, 2, 2)), 0

    def append(self, row: np.ndarray) -> None:
        if self.count == len(self.data):
            self.data = np.concatenate([self.data, np.empty_like(self.data)])
        self.data[self.count] = row
        self.count += 1

    def view(self) -> np.ndarray:
        return self.data[: self.count]


@dataclass
class PlaneMap:
    """Map planes as the segments that measured them: per segment its keyframe, its index in that keyframe's
    scan, its plane, its ends ``(2, 2)`` in the keyframe's frame and as last placed in the map, and (for
    evaluation only) the faces its points hit and its points' true ends in the map."""

    keyframe: list[int] = field(default_factory=list)
    index: list[int] = field(default_factory=list)
    plane: list[int] = field(default_factory=list)
    ends: _Rows = field(default_factory=_Rows)
    placed: _Rows = field(default_factory=_Rows)
    true_ends: list[np.ndarray] = field(default_factory=list)
    faces: list[dict[int, int]] = field(default_factory=list)
    members: dict[int, list[int]] = field(default_factory=dict)
    """Positions of each plane's segments."""
    next_id: int = 0

    def add(
        self,
        keyframe: int,
        index: int,
        plane: int,
        segment: Segment,
        pose: np.ndarray,
        faces: np.ndarray,
        hits: np.ndarray,
    ) -> None:
        """Record segment ``index`` of a keyframe at ``pose`` (x, y, yaw) as a measurement of ``plane``."""
        self.keyframe.append(keyframe)
        self.index.append(index)
        self.plane.append(plane)
        self.ends.append(segment.ends)
        self.placed.append(placed(segment.ends, pose))
        self.true_ends.append(hits[[segment.beams[0], segment.beams[-1]]])
        values, counts = np.unique(faces[segment.beams], return_counts=True)
        self.faces.append(dict(zip(values.tolist(), counts.tolist())))
        self.members.setdefault(plane, []).append(len(self.plane) - 1)
        self.next_id = max(self.next_id, plane + 1)

    def ids(self) -> np.ndarray:
        return np.array(sorted(self.members), dtype=np.int64)

    def place(self, poses: np.ndarray) -> None:
        """Place every segment by the keyframe estimates ``poses (K, 3)``."""
        at = poses[np.asarray(self.keyframe, dtype=np.int64)]
        self.placed.data[: self.placed.count] = placed(self.ends.view(), at)

    def extents(self, ids: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Extent ``lo, hi (N,)`` of each plane of ``ids (N,)`` (sorted) along t = (−n_y, n_x) of its world
        ``normals (N, 2)``: the span of its placed segments' ends."""
        lo, hi = np.full(len(ids), np.inf), np.full(len(ids), -np.inf)
        if not self.plane:
            return lo, hi
        row = np.searchsorted(ids, np.asarray(self.plane))
        t = tangent(normals)[row]
        along = np.einsum("mki,mi->mk", self.placed.view(), t)
        np.minimum.at(lo, row, along.min(axis=1))
        np.maximum.at(hi, row, along.max(axis=1))
        return lo, hi

    def merge(self, into: int, other: int) -> list[int]:
        """Segments of ``other`` become segments of ``into``; returns their positions in the map."""
        moved = self.members.pop(other)
        for m in moved:
            self.plane[m] = into
        self.members[into] = sorted(self.members[into] + moved)
        return moved

    def face_of(self, plane: int) -> int:
        """The ground-truth face most of a plane's points hit (evaluation only)."""
        votes: dict[int, int] = {}
        for m in self.members.get(plane, ()):
            for face, count in self.faces[m].items():
                votes[face] = votes.get(face, 0) + count
        return max(votes, key=lambda f: (votes[f], f)) if votes else NO_FACE


def placed(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Points ``(…, P, 2)`` of a keyframe's frame placed in the map by its planar ``pose (…, 3)`` (x, y, yaw)."""
    pose = np.asarray(pose, dtype=float)
    c, s = np.cos(pose[..., 2])[..., None], np.sin(pose[..., 2])[..., None]
    x, y = points[..., 0], points[..., 1]
    return np.stack([c * x - s * y + pose[..., None, 0], s * x + c * y + pose[..., None, 1]], axis=-1)


@dataclass(frozen=True)
class MapPlanes:
    """Current map planes as arrays: ``ids (N,)``, world unit ``normals (N, 2)``, ``offsets (N,)`` (n·x + d = 0),
    extents ``lo, hi (N,)`` along t = (−n_y, n_x)."""

    ids: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @property
    def centroids(self) -> np.ndarray:
        """Middle of each extent on its line ``(N, 2)``."""
        t = tangent(self.normals)
        return -self.offsets[:, None] * self.normals + 0.5 * (self.lo + self.hi)[:, None] * t

    @property
    def lengths(self) -> np.ndarray:
        return self.hi - self.lo


def associate(
    segments: list[Segment], pose: np.ndarray, covariance: np.ndarray, planes: MapPlanes, settings: FrontEndSettings
) -> list[int | None]:
    """The map plane id each segment measured from ``pose`` (x, y, yaw) is, or None for a new plane.

    ``covariance (3, 3)``: the pose's marginal covariance in (yaw, x, y), x and y in the robot's frame."""
    if not segments or not len(planes.ids):
        return [None] * len(segments)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rotation = np.array([[c, -s], [s, c]])
    predicted_normals = planes.normals @ rotation  # Rᵀn per plane, (N, 2)
    predicted_offsets = planes.offsets + planes.normals @ pose[:2]
    predicted_angles = np.arctan2(predicted_normals[:, 1], predicted_normals[:, 0])
    t_world = tangent(planes.normals)
    out: list[int | None] = []
    for segment in segments:
        d_angle = (
            np.remainder(math.atan2(segment.normal[1], segment.normal[0]) - predicted_angles + math.pi, math.tau)
            - math.pi
        )
        d_offset = segment.offset - predicted_offsets
        # S = R + R_map + J P Jᵀ with J = [[-1, 0, 0], [0, n_x, n_y]] in (yaw, x, y)
        s_aa = segment.normal_sigma**2 + settings.map_normal_sigma**2 + covariance[0, 0]
        s_dd = (
            segment.offset_sigma**2
            + settings.map_offset_sigma**2
            + np.einsum("ni,ij,nj->n", predicted_normals, covariance[1:, 1:], predicted_normals)
        )
        s_ad = -predicted_normals @ covariance[0, 1:]
        determinant = s_aa * s_dd - s_ad**2
        distance = (d_angle**2 * s_dd - 2 * d_angle * d_offset * s_ad + d_offset**2 * s_aa) / determinant
        ends = segment.ends @ rotation.T + pose[:2]
        along = ends @ t_world.T  # (2, N)
        overlap = np.minimum(along.max(axis=0), planes.hi) - np.maximum(along.min(axis=0), planes.lo)
        candidates = (
            (distance <= settings.gate)
            & (np.abs(d_angle) < math.pi / 2)
            & (overlap >= min(settings.min_overlap, 0.5 * segment.length))
        )
        if not candidates.any():
            out.append(None)
            continue
        index = np.nonzero(candidates)[0]
        out.append(int(planes.ids[index[np.lexsort((distance[index], -overlap[index]))[0]]]))
    return out


def converged_pairs(planes: MapPlanes, settings: FrontEndSettings) -> tuple[list[tuple[int, int]], list[int]]:
    """Pairs ``(older, newer)`` of map plane ids that lie on one another (``merge_angle``, ``merge_offset``,
    extents overlapping by ``min_overlap``) or of which the shorter lies on the longer (``lie_on_angle``; the
    module docstring), oldest first, and the ids of the shorter planes of the pairs that merge only by lying on
    the longer (sorted): their segments shape the extent only. Candidates are the pairs whose segments come within
    ``merge_offset`` of each other (an R-tree query), so the cost follows the planes that are close."""
    if len(planes.ids) < 2:
        return [], []
    centroids, t = planes.centroids, tangent(planes.normals)
    half = 0.5 * planes.lengths
    ends = segment_endpoints(centroids, planes.normals, planes.lengths)
    segments = shapely.linestrings(ends)
    i, j = shapely.STRtree(segments).query(segments, predicate="dwithin", distance=settings.merge_offset)
    i, j = i[i < j], j[i < j]
    cos = np.einsum("ki,ki->k", planes.normals[i], planes.normals[j])
    # distance of each plane's extent middle from the other's line, and the overlap on the other's line
    off_ij = np.abs(np.einsum("ki,ki->k", centroids[i], planes.normals[j]) + planes.offsets[j])
    off_ji = np.abs(np.einsum("ki,ki->k", centroids[j], planes.normals[i]) + planes.offsets[i])
    along_ij = np.einsum("ki,ki->k", centroids[i], t[j])
    along_ji = np.einsum("ki,ki->k", centroids[j], t[i])
    overlap_ij = np.minimum(along_ij + half[i], planes.hi[j]) - np.maximum(along_ij - half[i], planes.lo[j])
    overlap_ji = np.minimum(along_ji + half[j], planes.hi[i]) - np.maximum(along_ji - half[j], planes.lo[i])
    converged = (
        (cos > math.cos(settings.merge_angle))
        & (np.maximum(off_ij, off_ji) < settings.merge_offset)
        & (np.minimum(overlap_ij, overlap_ji) >= settings.min_overlap)
    )
    short = np.where(planes.lengths[i] <= planes.lengths[j], i, j)
    long = np.where(short == i, j, i)
    # how far the shorter one's ends lie from the longer one's line, and how much of it lies on the longer one
    off_ends = np.abs(np.einsum("kpi,ki->kp", ends[short], planes.normals[long]) + planes.offsets[long][:, None])
    along = np.einsum("kpi,ki->kp", ends[short], t[long])
    shared = np.minimum(along.max(axis=1), planes.hi[long]) - np.maximum(along.min(axis=1), planes.lo[long])
    lying = (
        ~converged
        & (cos > math.cos(settings.lie_on_angle))
        & (off_ends.max(axis=1) < settings.merge_offset)
        & (shared >= np.maximum(settings.min_overlap, 0.5 * planes.lengths[short]))
    )
    close = converged | lying
    pairs = sorted(
        (int(min(planes.ids[a], planes.ids[b])), int(max(planes.ids[a], planes.ids[b])))
        for a, b in zip(i[close], j[close])
    )
    return pairs, sorted(set(planes.ids[short[lying]].tolist()))

"""Corruption profiles: planes as a SLAM front end delivers them, not as the floor plan draws them.

Applied in this order per plane: dropout, partial occlusion, splitting into collinear pieces with gaps,
then independent noise on every piece's normal and position; finally ids are renumbered in random
order. The ground truth follows the planes: a room keeps its surviving pieces; a ground-truth wall (two
faces that overlap on the plan) is each pair of pieces of its two faces that were seen on the part of the
faces where they overlap (their true extents, before noise, reach into it), whether or not the pieces still
overlap each other: the overlap is judged on the plan, so a wall seen in part is still a wall (docs/method.md §2),
and its centroid stays the plan's.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from f3dsg.errors import InvalidInputError, checked_seed
from f3dsg.floorplan.ground_truth import MIN_FACE_LENGTH, reaches, wall_region
from f3dsg.geometry import rotation_2d, tangent
from f3dsg.scene import GroundTruth, GroundTruthRoom, GroundTruthWall, Plane, Scene

NORMAL_NOISE_LENGTH = 2.0
"""Plane length (m) up to which the full normal noise applies."""


@dataclass(frozen=True)
class CorruptionProfile:
    """Knobs of the front-end model; probabilities are per plane, noise values are standard deviations."""

    position_noise: float = 0.0
    """Centroid noise along the normal and along the plane (m)."""
    normal_noise: float = 0.0
    """Rotation noise of the normal about z (rad) of a plane up to ``NORMAL_NOISE_LENGTH`` long; a longer
    plane is fitted to more points, so its noise shrinks as ``NORMAL_NOISE_LENGTH / length``."""
    dropout: float = 0.0
    """Probability that a plane is never observed."""
    occlusion: float = 0.0
    """Probability that a plane longer than 1 m is seen only in part (40–90 % of it, shifted)."""
    split: float = 0.0
    """Probability that a plane is seen as 2–3 collinear pieces separated by gaps."""
    split_gap: tuple[float, float] = (0.1, 0.5)
    """Range of the gaps between split pieces (m)."""
    shuffle_ids: bool = False
    """Renumber planes in random order (models an unordered front end)."""

    def __post_init__(self) -> None:
        for name in ("dropout", "occlusion", "split"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise InvalidInputError(f"corruption {name} must lie in [0, 1), got {value!r}")
        for name in ("position_noise", "normal_noise"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0):
                raise InvalidInputError(f"corruption {name} must be a non-negative number")
        lo, hi = self.split_gap
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
            raise InvalidInputError(f"corruption split_gap must be a range 0 <= lo <= hi, got {self.split_gap!r}")


PROFILES: dict[str, CorruptionProfile] = {
    "none": CorruptionProfile(),
    "frontend": CorruptionProfile(
        position_noise=0.03,
        normal_noise=math.radians(2.0),
        dropout=0.10,
        occlusion=0.25,
        split=0.15,
        shuffle_ids=True,
    ),
    "heavy": CorruptionProfile(
        position_noise=0.05,
        normal_noise=math.radians(3.0),
        dropout=0.15,
        occlusion=0.35,
        split=0.25,
        shuffle_ids=True,
    ),
}
"""Named profiles: ``frontend`` is the default evaluation setting; ``heavy`` is used by ``mixed``."""


def corruption_profile(name: str) -> CorruptionProfile:
    if name not in PROFILES:
        raise InvalidInputError(f"unknown corruption profile {name!r} (choose from {', '.join(PROFILES)})")
    return PROFILES[name]


@dataclass(frozen=True)
class _Piece:
    """An observed piece of a true plane, before noise: its source plane and 2-D extent."""

    source: int
    centroid: np.ndarray
    normal: np.ndarray
    length: float
    z: float
    height: float | None


def _observe(plane: Plane, profile: CorruptionProfile, rng: np.random.Generator) -> list[_Piece]:
    centroid = np.asarray(plane.centroid[:2])
    normal = plane.normal_2d
    t = tangent(normal)
    lo, hi = -0.5 * plane.length, 0.5 * plane.length
    if rng.random() < profile.dropout:
        return []
    if plane.length > 1.0 and rng.random() < profile.occlusion:
        seen = plane.length * rng.uniform(0.4, 0.9)
        lo = lo + rng.uniform(0.0, plane.length - seen)
        hi = lo + seen
    intervals = [(lo, hi)]
    if rng.random() < profile.split:
        intervals = _split_interval(lo, hi, int(rng.integers(2, 4)), profile.split_gap, rng)
    return [
        _Piece(plane.id, centroid + t * 0.5 * (a + b), normal, b - a, plane.centroid[2], plane.height)
        for a, b in intervals
    ]


def _split_interval(lo: float, hi: float, pieces: int, gap: tuple[float, float], rng: np.random.Generator):
    """Cut [lo, hi] into pieces of at least ``MIN_FACE_LENGTH`` with gaps between; unchanged if too short."""
    gaps = rng.uniform(gap[0], gap[1], size=pieces - 1)
    free = (hi - lo) - gaps.sum() - pieces * MIN_FACE_LENGTH
    if free <= 0:
        return [(lo, hi)]
    shares = rng.dirichlet(np.ones(pieces)) * free + MIN_FACE_LENGTH
    out, start = [], lo
    for k in range(pieces):
        out.append((start, start + shares[k]))
        start += shares[k] + (gaps[k] if k < pieces - 1 else 0.0)
    return out


def _span(piece: _Piece, t: np.ndarray) -> tuple[float, float]:
    """A piece's true extent along ``t``."""
    middle = float(piece.centroid @ t)
    return middle - 0.5 * piece.length, middle + 0.5 * piece.length


def corrupt(scene: Scene, profile: CorruptionProfile | str, seed: int | np.random.Generator = 0) -> Scene:
    """The scene as a front end would see it under ``profile``, with ground truth carried along."""
    if isinstance(profile, str):
        name, profile = profile, corruption_profile(profile)
    else:
        name = "custom"
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(checked_seed(seed))
    pieces = [piece for plane in scene.planes for piece in _observe(plane, profile, rng)]
    order = rng.permutation(len(pieces)) if profile.shuffle_ids else np.arange(len(pieces))
    new_ids = {k: int(order[k]) for k in range(len(pieces))}

    planes = []
    for k, piece in enumerate(pieces):
        sigma = profile.normal_noise * min(1.0, NORMAL_NOISE_LENGTH / piece.length)
        normal = rotation_2d(rng.normal(0.0, sigma)) @ piece.normal if sigma else piece.normal
        shift = rng.normal(0.0, profile.position_noise, size=2) if profile.position_noise else np.zeros(2)
        centroid = piece.centroid + shift[0] * piece.normal + shift[1] * tangent(piece.normal)
        planes.append(
            Plane(
                new_ids[k], (centroid[0], centroid[1], piece.z), (normal[0], normal[1], 0.0), piece.length, piece.height
            )
        )
    planes.sort(key=lambda p: p.id)

    meta = {**scene.meta, "corruption": {"profile": name, **asdict(profile)}}
    if scene.ground_truth is None:
        return Scene(tuple(planes), None, meta)
    by_source: dict[int, list[int]] = {}
    for k, piece in enumerate(pieces):
        by_source.setdefault(piece.source, []).append(k)
    rooms = []
    for room in scene.ground_truth.rooms:
        members = tuple(sorted(new_ids[k] for p in room.planes for k in by_source.get(p, [])))
        if members:
            rooms.append(GroundTruthRoom(room.id, members, room.centroid, room.polygon))
    walls = []
    for wall in scene.ground_truth.walls:
        region = wall_region(scene.plane(wall.planes[0]), scene.plane(wall.planes[1]))
        on_a, on_b = (
            [k for k in by_source.get(face, []) if reaches(_span(pieces[k], region[0]), region)] for face in wall.planes
        )
        walls += [((new_ids[ka], new_ids[kb]), wall.centroid) for ka in on_a for kb in on_b]
    walls.sort(key=lambda w: w[0])
    gt_walls = tuple(GroundTruthWall(i, pair, c) for i, (pair, c) in enumerate(walls))
    return Scene(tuple(planes), GroundTruth(tuple(rooms), gt_walls), meta)

"""Planes, scenes and concept graphs, with validation and the versioned JSON formats.

Formats (docs/method.md §11): ``f3dsg.scene/1`` (planes and optional ground truth) and ``f3dsg.graph/1``
(detected rooms and walls with centroids, covariances and confidences).
"""

from __future__ import annotations

import itertools
import json
import math
import numbers
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from f3dsg.errors import InvalidInputError
from f3dsg.files import write_text
from f3dsg.geometry import segment_endpoints
from f3dsg.sorting import rows_of_ids

SCENE_FORMAT = "f3dsg.scene/1"
GRAPH_FORMAT = "f3dsg.graph/1"
CONCEPT_KINDS = ("room", "wall")
MAX_COORDINATE = 1.0e5
"""Largest coordinate or length accepted (m): anything bigger is a unit or parsing mistake."""
MIN_LENGTH = 1.0e-3
"""Shortest plane length or height accepted (m): a shorter plane is a degenerate fit, not a surface."""
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048}
"""Length units, in metres, that a plan may be drawn in (``read_floorplan(..., scale=UNITS["mm"])``) and that
``check_metres`` names for a plane set that is not in metres."""
PLAUSIBLE_PLANE_LENGTH = (0.05, 50.0)
"""Median plane length (m) of a plane set in metres: wall faces run from 0.3 m to tens of metres (``check_metres``)."""
TYPICAL_PLANE_LENGTH = 2.0
"""The median plane length (m) that the unit guess of an implausible plane set aims for."""
UNIT_TOLERANCE = 1.0e-3
MAX_NORMAL_Z = 0.2
"""Planes are vertical: a normal with a larger z component is rejected."""
STOREY_GAP = 1.5
"""Least leap (m) between the sorted centroid heights of the planes that starts a new storey (``Scene.storeys``):
S-Graphs' ``floor_vertical_threshold``, the rise that starts a new floor there. One storey's planes sit 0.5–2 m up
(a full wall at half its height, a railing lower), two storeys' about a storey height (~3 m) apart."""
MIN_STOREY_PLANES = 4
"""Fewest planes on either side of a storey break: a stray plane or two at an odd height stay on the storey next to
them, where a room of theirs can still be found, rather than become a storey of their own with no room at all."""
TALL_PLANE = 3 * STOREY_GAP
"""Height (m) above which a plane may rise through storeys (a stairwell's or an atrium's wall): its centroid marks no
storey, and it goes to the storey its bottom stands on."""


def checked_kind(kind: str) -> str:
    """``kind`` if it is one of ``CONCEPT_KINDS``, else an ``InvalidInputError`` that names them."""
    if kind not in CONCEPT_KINDS:
        raise InvalidInputError(f"unknown concept kind {kind!r} (expected one of {', '.join(CONCEPT_KINDS)})")
    return kind


def _real(value: Any) -> bool:
    """Only real numbers: ``float()`` would also take strings and booleans. (A Python float, the common case,
    is told first: the ABC check costs more than the rest of a concept's checks, made at every online step.)"""
    return type(value) is float or (isinstance(value, numbers.Real) and not isinstance(value, bool))


def _vector(value: Any, size: int, what: str) -> tuple[float, ...]:
    sequence = isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.ndim == 1)
    if not sequence or not all(_real(v) for v in value):
        raise InvalidInputError(f"{what} must be a list of {size} numbers, got {value!r}")
    if len(value) != size:
        raise InvalidInputError(f"{what} must have {size} values, got {len(value)}")
    try:
        out = tuple(float(v) for v in value)
    except OverflowError:
        raise InvalidInputError(f"{what} has an absurd value (> {MAX_COORDINATE:g} m)") from None
    if not all(math.isfinite(v) for v in out):
        raise InvalidInputError(f"{what} has a non-finite value: {list(out)}")
    if any(abs(v) > MAX_COORDINATE for v in out):
        raise InvalidInputError(f"{what} has an absurd value (> {MAX_COORDINATE:g} m): {list(out)}")
    return out


def _number(value: Any, what: str, positive: bool = False) -> float:
    if not _real(value):
        raise InvalidInputError(f"{what} must be a number, got {value!r}")
    try:
        out = float(value)
    except OverflowError:
        raise InvalidInputError(f"{what} is absurdly large") from None
    if not math.isfinite(out):
        raise InvalidInputError(f"{what} is not finite: {value!r}")
    if positive and out <= 0.0:
        raise InvalidInputError(f"{what} must be positive, got {out:g}")
    if abs(out) > MAX_COORDINATE:
        raise InvalidInputError(f"{what} is absurdly large: {out:g}")
    return out


def _at_least(value: Any, least: float, what: str) -> float:
    out = _number(value, what, positive=True)
    if out < least:
        raise InvalidInputError(f"{what} {out:g} m is shorter than {least:g} m: a degenerate plane")
    return out


MAX_ID = 2**53
"""Ids must stay below this in magnitude: exact in JSON numbers and in int64 arrays."""


def _identifier(value: Any, what: str) -> int:
    if type(value) is not int and (isinstance(value, bool) or not isinstance(value, (int, np.integer))):
        raise InvalidInputError(f"{what} must be an integer, got {value!r}")
    if abs(int(value)) >= MAX_ID:
        raise InvalidInputError(f"{what} {value} is out of range (|id| < 2**53)")
    return int(value)


def _unique_ids(ids: Iterable[int], what: str) -> None:
    seen: set[int] = set()
    for i in ids:
        if i in seen:
            raise InvalidInputError(f"duplicate {what} id {i}")
        seen.add(i)


def _plane_refs(planes: Any, known: set[int] | None, what: str) -> tuple[int, ...]:
    if not isinstance(planes, (list, tuple)):
        raise InvalidInputError(f"{what}: 'planes' must be a list of plane ids")
    label = f"{what} plane id"
    out = tuple(_identifier(p, label) for p in planes)
    if len(set(out)) != len(out):
        raise InvalidInputError(f"{what} lists a plane twice: {list(out)}")
    if known is not None:
        missing = [p for p in out if p not in known]
        if missing:
            raise InvalidInputError(f"{what} refers to unknown plane ids {missing}")
    return out


@dataclass(frozen=True)
class Plane:
    """A vertical planar surface seen from one side (docs/method.md §1)."""

    id: int
    centroid: tuple[float, float, float]
    normal: tuple[float, float, float]
    length: float
    height: float | None = None

    def __post_init__(self) -> None:
        pid = _identifier(self.id, "plane id")
        what = f"plane {pid}"
        object.__setattr__(self, "id", pid)
        object.__setattr__(self, "centroid", _vector(self.centroid, 3, f"{what} centroid"))
        normal = _vector(self.normal, 3, f"{what} normal")
        norm = math.sqrt(sum(v * v for v in normal))
        if abs(norm - 1.0) > UNIT_TOLERANCE:
            raise InvalidInputError(f"{what} normal is not a unit vector (norm {norm:.6g})")
        if abs(normal[2]) > MAX_NORMAL_Z:
            raise InvalidInputError(f"{what} normal {list(normal)} is not horizontal: planes are vertical")
        object.__setattr__(self, "normal", normal)
        object.__setattr__(self, "length", _at_least(self.length, MIN_LENGTH, f"{what} length"))
        if self.height is not None:
            object.__setattr__(self, "height", _at_least(self.height, MIN_LENGTH, f"{what} height"))

    @property
    def normal_2d(self) -> np.ndarray:
        """The horizontal unit normal (the normal's x, y, renormalised)."""
        n = np.array(self.normal[:2])
        return n / np.linalg.norm(n)

    @property
    def segment(self) -> np.ndarray:
        """The plane's 2-D segment, ``(2, 2)``."""
        return segment_endpoints(np.array(self.centroid), self.normal_2d, self.length)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "id": self.id,
            "centroid": list(self.centroid),
            "normal": list(self.normal),
            "length": self.length,
        }
        if self.height is not None:
            out["height"] = self.height
        return out

    @classmethod
    def from_dict(cls, data: Any, index: int) -> "Plane":
        _require(data, ("id", "centroid", "normal", "length"), f"planes[{index}]")
        return cls(data["id"], data["centroid"], data["normal"], data["length"], data.get("height"))


@dataclass(frozen=True)
class GroundTruthRoom:
    """A room from the floor plan: its planes, the area centroid of its free space (holes such as columns
    left out) and the outline of that free space (the holes are not kept)."""

    id: int
    planes: tuple[int, ...]
    centroid: tuple[float, float]
    polygon: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        rid = _identifier(self.id, "room id")
        what = f"ground-truth room {rid}"
        object.__setattr__(self, "id", rid)
        object.__setattr__(self, "planes", _plane_refs(self.planes, None, what))
        object.__setattr__(self, "centroid", _vector(self.centroid, 2, f"{what} centroid"))
        if not isinstance(self.polygon, (list, tuple)) or len(self.polygon) < 3:
            raise InvalidInputError(f"{what} polygon needs at least 3 points")
        poly = tuple(_vector(p, 2, f"{what} polygon point") for p in self.polygon)
        object.__setattr__(self, "polygon", poly)

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "planes": list(self.planes),
            "centroid": list(self.centroid),
            "polygon": [list(p) for p in self.polygon],
        }


@dataclass(frozen=True)
class GroundTruthWall:
    """Two planes on opposite faces of one wall footprint, and the midpoint of their overlap."""

    id: int
    planes: tuple[int, int]
    centroid: tuple[float, float]

    def __post_init__(self) -> None:
        wid = _identifier(self.id, "wall id")
        what = f"ground-truth wall {wid}"
        object.__setattr__(self, "id", wid)
        planes = _plane_refs(self.planes, None, what)
        if len(planes) != 2:
            raise InvalidInputError(f"{what} must have exactly 2 planes, got {len(planes)}")
        object.__setattr__(self, "planes", planes)
        object.__setattr__(self, "centroid", _vector(self.centroid, 2, f"{what} centroid"))

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "planes": list(self.planes), "centroid": list(self.centroid)}


@dataclass(frozen=True)
class GroundTruth:
    """Rooms and walls of a scene as defined by docs/method.md §2."""

    rooms: tuple[GroundTruthRoom, ...] = ()
    walls: tuple[GroundTruthWall, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "rooms", tuple(self.rooms))
        object.__setattr__(self, "walls", tuple(self.walls))
        _unique_ids((r.id for r in self.rooms), "ground-truth room")
        _unique_ids((w.id for w in self.walls), "ground-truth wall")

    def to_dict(self) -> dict[str, Any]:
        return {"rooms": [r.to_dict() for r in self.rooms], "walls": [w.to_dict() for w in self.walls]}

    @classmethod
    def from_dict(cls, data: Any) -> "GroundTruth":
        if not isinstance(data, dict):
            raise InvalidInputError("'ground_truth' must be an object")
        rooms, walls = data.get("rooms", []), data.get("walls", [])
        if not isinstance(rooms, list) or not isinstance(walls, list):
            raise InvalidInputError("ground_truth 'rooms' and 'walls' must be lists")
        out_rooms = []
        for i, r in enumerate(rooms):
            _require(r, ("id", "planes", "centroid", "polygon"), f"ground_truth.rooms[{i}]")
            out_rooms.append(GroundTruthRoom(r["id"], r["planes"], r["centroid"], r["polygon"]))
        out_walls = []
        for i, w in enumerate(walls):
            _require(w, ("id", "planes", "centroid"), f"ground_truth.walls[{i}]")
            out_walls.append(GroundTruthWall(w["id"], w["planes"], w["centroid"]))
        return cls(tuple(out_rooms), tuple(out_walls))


def _require(data: Any, keys: Sequence[str], what: str) -> None:
    if not isinstance(data, dict):
        raise InvalidInputError(f"{what} must be an object")
    for key in keys:
        if key not in data:
            raise InvalidInputError(f"{what} has no '{key}'")


def _plane_arrays(planes: Sequence[Plane]) -> dict[str, np.ndarray]:
    """``Scene.arrays`` of ``planes``, read-only."""
    n = len(planes)

    def flat(values, width: int = 1, dtype=float) -> np.ndarray:  # fromiter: twice as fast as nested lists
        return np.fromiter(itertools.chain.from_iterable(values) if width > 1 else values, dtype, n * width)

    normals = flat([p.normal for p in planes], 3).reshape(n, 3)[:, :2]
    arrays = {
        "ids": flat([p.id for p in planes], dtype=np.int64),
        "centroids": flat([p.centroid for p in planes], 3).reshape(n, 3),
        "normals": normals / np.linalg.norm(normals, axis=1, keepdims=True).clip(1e-12),
        "lengths": flat([p.length for p in planes]),
    }
    return _read_only(arrays)


def _read_only(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``arrays`` made read-only, as every stage of a step shares a scene's."""
    for array in arrays.values():
        array.flags.writeable = False
    return arrays


@dataclass(frozen=True)
class Scene:
    """The planes a SLAM backend mapped, optionally with ground-truth rooms and walls."""

    planes: tuple[Plane, ...]
    ground_truth: GroundTruth | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "planes", tuple(self.planes))
        _unique_ids((p.id for p in self.planes), "plane")
        if self.ground_truth is not None:
            known = {p.id for p in self.planes}
            for r in self.ground_truth.rooms:
                _plane_refs(r.planes, known, f"ground-truth room {r.id}")
            for w in self.ground_truth.walls:
                _plane_refs(w.planes, known, f"ground-truth wall {w.id}")

    def plane(self, plane_id: int) -> Plane:
        """The plane with id ``plane_id`` (``KeyError`` if none)."""
        return self._by_id[plane_id]

    @cached_property
    def _by_id(self) -> dict[int, Plane]:
        return {p.id: p for p in self.planes}

    def arrays(self) -> dict[str, np.ndarray]:
        """Planes as arrays: ``ids (N,)``, ``centroids (N, 3)``, horizontal unit ``normals (N, 2)``,
        ``lengths (N,)``; made once per scene and read-only, since every stage of a step reads them."""
        return dict(self._arrays)

    @cached_property
    def _arrays(self) -> dict[str, np.ndarray]:
        return _plane_arrays(self.planes)

    def reuse_arrays(self, before: "Scene") -> None:
        """Make this scene's ``arrays`` from ``before``'s where both hold the same plane object (the same row values),
        reading only the other planes: an online step's plane set is mostly the step before's planes, and reading
        5,000 planes into arrays took 4–7 ms a step. Nothing changes where the arrays are made already, ``before``'s
        are not, or the two share no plane (``before`` may have none)."""
        if "_arrays" in self.__dict__ or "_arrays" not in before.__dict__:
            return
        planes, old, kept = self.planes, before.planes, before._arrays
        ids = np.fromiter((p.id for p in planes), np.int64, len(planes))
        was = rows_of_ids(kept["ids"], ids)
        same = np.fromiter((r >= 0 and p is old[r] for p, r in zip(planes, was.tolist())), bool, len(planes))
        if not same.any():
            return
        fresh = np.flatnonzero(~same)
        made = _plane_arrays([planes[k] for k in fresh.tolist()])
        arrays = {name: values[np.where(same, was, 0)] for name, values in kept.items()}
        for name, values in arrays.items():
            values[fresh] = made[name]
        self.__dict__["_arrays"] = _read_only(arrays)

    def storeys(self) -> tuple["Scene", ...]:
        """``_storeys``, made once per scene (every stage of a detection step asks); a scene on one storey is
        returned as it is (with its ground truth), not kept in its own cache: that cycle left each step's plane set
        to the cyclic collector (2–3 MB a scene on 5,000 planes)."""
        return self._storeys or (self,)

    @cached_property
    def _storeys(self) -> tuple["Scene", ...]:
        """The planes split into storeys, bottom up, each keeping the scene's order of its planes: a storey breaks
        wherever the sorted centroid heights leap by more than ``STOREY_GAP`` with at least ``MIN_STOREY_PLANES``
        on either side and no plane's vertical extent (its ``height`` about its centroid) across the leap (a 4 m
        lobby wall above its railings), halfway up the leap. Planes taller than ``TALL_PLANE`` mark no break and go
        with the storey of their bottom. Rooms and walls are found in 2-D, where a building's storeys lie on top of
        each other, so detection runs storey by storey. Empty for a scene on one storey."""
        z = self._arrays["centroids"][:, 2]
        if not len(z) or z.max() - z.min() <= STOREY_GAP:
            return ()
        heights = np.fromiter((p.height or 0.0 for p in self.planes), float, len(z))
        tall = heights > TALL_PLANE
        marking, half = z[~tall], 0.5 * heights[~tall]
        order = np.argsort(marking, kind="stable")
        marking, bottom, top = marking[order], (marking - half)[order], (marking + half)[order]
        lowest = np.argsort(bottom, kind="stable")
        highest_top = np.maximum.accumulate(top[lowest])  # of the extents that start lowest
        starting = np.searchsorted(bottom[lowest], marking[:-1], side="right")  # extents starting at or below
        spanned = highest_top[np.maximum(starting - 1, 0)] >= marking[1:]
        cuts, below = [], 0
        for k in np.flatnonzero((np.diff(marking) > STOREY_GAP) & ~spanned).tolist():
            if k + 1 - below >= MIN_STOREY_PLANES and len(marking) - k - 1 >= MIN_STOREY_PLANES:
                cuts.append(0.5 * (marking[k] + marking[k + 1]))
                below = k + 1
        if not cuts:
            return ()
        storey = np.searchsorted(cuts, np.where(tall, z - 0.5 * heights, z))
        return tuple(self.subset(np.flatnonzero(storey == k)) for k in range(len(cuts) + 1))

    def subset(self, rows: np.ndarray, meta: dict[str, Any] | None = None) -> "Scene":
        """The scene of the planes at ``rows`` (in that order; no ground truth), its ``arrays`` cut from this
        scene's, not read from the planes again."""
        rows = np.asarray(rows, dtype=np.int64)
        out = Scene(tuple(self.planes[r] for r in rows.tolist()), None, {} if meta is None else meta)
        out.__dict__["_arrays"] = _read_only({name: values[rows] for name, values in self._arrays.items()})
        return out

    def transformed(self, angle: float, translation: Sequence[float]) -> "Scene":
        """The scene after a rigid motion in the plane: rotation by ``angle`` (rad), then ``translation``."""
        c, s = math.cos(angle), math.sin(angle)
        tx, ty = float(translation[0]), float(translation[1])

        def point(xy):
            return (c * xy[0] - s * xy[1] + tx, s * xy[0] + c * xy[1] + ty)

        def direction(v):
            return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])

        planes = tuple(
            Plane(p.id, (*point(p.centroid), p.centroid[2]), direction(p.normal), p.length, p.height)
            for p in self.planes
        )
        gt = self.ground_truth
        if gt is not None:
            gt = GroundTruth(
                tuple(
                    GroundTruthRoom(r.id, r.planes, point(r.centroid), tuple(point(q) for q in r.polygon))
                    for r in gt.rooms
                ),
                tuple(GroundTruthWall(w.id, w.planes, point(w.centroid)) for w in gt.walls),
            )
        return Scene(planes, gt, dict(self.meta))

    def summary(self) -> dict[str, Any]:
        """Counts a person checks first: planes, rooms, walls, and rooms by their number of planes."""
        out: dict[str, Any] = {"planes": len(self.planes)}
        if self.ground_truth is not None:
            by_size: dict[int, int] = {}
            for r in self.ground_truth.rooms:
                by_size[len(r.planes)] = by_size.get(len(r.planes), 0) + 1
            out["rooms"] = len(self.ground_truth.rooms)
            out["walls"] = len(self.ground_truth.walls)
            out["rooms_by_planes"] = dict(sorted(by_size.items()))
        return out

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"format": SCENE_FORMAT, "planes": [p.to_dict() for p in self.planes]}
        if self.ground_truth is not None:
            out["ground_truth"] = self.ground_truth.to_dict()
        if self.meta:
            out["meta"] = self.meta
        return out

    @classmethod
    def from_dict(cls, data: Any) -> "Scene":
        _check_format(data, SCENE_FORMAT)
        planes = data.get("planes")
        if not isinstance(planes, list):
            raise InvalidInputError("scene has no 'planes' list")
        gt = data.get("ground_truth")
        meta = data.get("meta", {})
        if not isinstance(meta, dict):
            raise InvalidInputError("'meta' must be an object")
        return cls(
            tuple(Plane.from_dict(p, i) for i, p in enumerate(planes)),
            None if gt is None else GroundTruth.from_dict(gt),
            meta,
        )


@dataclass(frozen=True)
class Concept:
    """A detected room or wall: its planes, centroid, 2×2 covariance and confidence in [0, 1]."""

    id: int
    planes: tuple[int, ...]
    centroid: tuple[float, float]
    covariance: tuple[tuple[float, float], tuple[float, float]]
    confidence: float

    def __post_init__(self) -> None:
        cid = _identifier(self.id, "concept id")
        what = f"concept {cid}"
        object.__setattr__(self, "id", cid)
        object.__setattr__(self, "planes", _plane_refs(self.planes, None, what))
        if not self.planes:
            raise InvalidInputError(f"{what} has no planes: a room or wall is made of planes")
        object.__setattr__(self, "centroid", _vector(self.centroid, 2, f"{what} centroid"))
        self._set_belief(self.covariance, self.confidence)

    def _set_belief(self, covariance: Any, confidence: Any) -> None:
        """Check and set the covariance (2 × 2, symmetric, positive semi-definite) and the confidence in [0, 1]."""
        what = f"concept {self.id}"
        if not isinstance(covariance, (list, tuple)) or len(covariance) != 2:
            raise InvalidInputError(f"{what} covariance must be a 2x2 matrix")
        cov = tuple(_vector(row, 2, f"{what} covariance row") for row in covariance)
        (a, b), (c, d) = cov
        if abs(b - c) > 1e-9 * max(1.0, abs(a), abs(b), abs(c), abs(d)):
            raise InvalidInputError(f"{what} covariance is not symmetric")
        if 0.5 * (a + d) - math.hypot(0.5 * (a - d), b) < -1e-12:  # the least eigenvalue of a 2x2 matrix
            raise InvalidInputError(f"{what} covariance is not positive semi-definite")
        object.__setattr__(self, "covariance", cov)
        conf = _number(confidence, f"{what} confidence")
        if not 0.0 <= conf <= 1.0:
            raise InvalidInputError(f"{what} confidence must lie in [0, 1], got {conf:g}")
        object.__setattr__(self, "confidence", conf)

    def believed(self, variances: tuple[float, float], confidence: float) -> "Concept":
        """This concept (its id, planes and centroid, already checked) with the covariance ``diag(variances)`` and
        another confidence: an online step remakes hundreds of concepts whose tracked confidence alone moved, so
        plain floats in range are told by comparisons alone, anything else by the checks of a new concept."""
        out = object.__new__(Concept)
        sx, sy = variances
        covariance = ((sx, 0.0), (0.0, sy))
        plain = type(sx) is float and type(sy) is float and type(confidence) is float
        if plain and 0.0 <= sx <= MAX_COORDINATE and 0.0 <= sy <= MAX_COORDINATE and 0.0 <= confidence <= 1.0:
            out.__dict__.update(self.__dict__, covariance=covariance, confidence=confidence)
        else:
            out.__dict__.update(self.__dict__)
            out._set_belief(covariance, confidence)
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "planes": list(self.planes),
            "centroid": list(self.centroid),
            "covariance": [list(r) for r in self.covariance],
            "confidence": self.confidence,
        }

    @classmethod
    def from_dict(cls, data: Any, what: str) -> "Concept":
        _require(data, ("id", "planes", "centroid", "covariance", "confidence"), what)
        return cls(data["id"], data["planes"], data["centroid"], data["covariance"], data["confidence"])


@dataclass(frozen=True)
class ConceptGraph:
    """Rooms and walls detected over a set of planes (walls have exactly two planes)."""

    rooms: tuple[Concept, ...] = ()
    walls: tuple[Concept, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "rooms", tuple(self.rooms))
        object.__setattr__(self, "walls", tuple(self.walls))
        _unique_ids((r.id for r in self.rooms), "room")
        _unique_ids((w.id for w in self.walls), "wall")
        for w in self.walls:
            if len(w.planes) != 2:
                raise InvalidInputError(f"wall {w.id} must have exactly 2 planes, got {len(w.planes)}")

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "format": GRAPH_FORMAT,
            "rooms": [r.to_dict() for r in self.rooms],
            "walls": [w.to_dict() for w in self.walls],
        }
        if self.meta:
            out["meta"] = self.meta
        return out

    @classmethod
    def from_dict(cls, data: Any) -> "ConceptGraph":
        _check_format(data, GRAPH_FORMAT)
        rooms, walls = data.get("rooms", []), data.get("walls", [])
        if not isinstance(rooms, list) or not isinstance(walls, list):
            raise InvalidInputError("graph 'rooms' and 'walls' must be lists")
        meta = data.get("meta", {})
        if not isinstance(meta, dict):
            raise InvalidInputError("'meta' must be an object")
        return cls(
            tuple(Concept.from_dict(r, f"rooms[{i}]") for i, r in enumerate(rooms)),
            tuple(Concept.from_dict(w, f"walls[{i}]") for i, w in enumerate(walls)),
            meta,
        )

    def check_planes(self, scene: Scene) -> None:
        """Raise when the graph refers to planes that the scene does not have."""
        known = {p.id for p in scene.planes}
        for kind, concepts in (("room", self.rooms), ("wall", self.walls)):
            for c in concepts:
                _plane_refs(c.planes, known, f"{kind} {c.id}")


def _check_format(data: Any, expected: str) -> None:
    if not isinstance(data, dict):
        raise InvalidInputError(f'expected a JSON object with "format": "{expected}"')
    found = data.get("format")
    if found != expected:
        raise InvalidInputError(f"unsupported format {found!r} (expected {expected!r})")


def read_json(path: str | Path) -> Any:
    """Parse a JSON file; an unreadable, empty or malformed file raises ``InvalidInputError`` naming the file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InvalidInputError(f"{path}: no such file") from None
    except OSError as err:
        raise InvalidInputError(f"{path}: cannot read it ({err.strerror or err})") from None
    except UnicodeDecodeError:
        raise InvalidInputError(f"{path}: not a UTF-8 text file") from None
    if not text.strip():
        raise InvalidInputError(f"{path}: file is empty")
    constants = []  # NaN and infinities seen: only then is the data walked to say where they are

    def constant(name: str) -> _NotANumber:
        constants.append(name)
        return _NotANumber(name)

    try:
        data = json.loads(text, parse_constant=constant, parse_int=_parse_int, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as err:
        raise InvalidInputError(f"{path}: not valid JSON ({err.msg} at line {err.lineno})") from None
    except InvalidInputError as err:
        raise InvalidInputError(f"{path}: {err}") from None
    except RecursionError:
        raise InvalidInputError(f"{path}: JSON is nested too deeply to read") from None
    try:
        where = _first_constant(data) if constants else None
    except RecursionError:
        raise InvalidInputError(f"{path}: JSON is nested too deeply to read") from None
    if where is not None:
        name, at = where
        raise InvalidInputError(f"{path}: JSON contains {name} at {at or 'the top'}, which is not a number")
    return data


class _NotANumber(str):
    """What JSON's NaN, Infinity and -Infinity parse to, so that the error can say where they are."""


def _first_constant(data: Any, at: str = "") -> tuple[str, str] | None:
    """The first NaN or infinity in ``data`` and where: ``planes[3] (id 7).centroid[0]``."""
    if isinstance(data, _NotANumber):
        return str(data), at
    items = []
    if isinstance(data, dict):
        items = [(f"{at}.{key}" if at else str(key), value) for key, value in data.items()]
    elif isinstance(data, list):
        items = [
            (f"{at}[{k}]" + (f" (id {value['id']!r})" if isinstance(value, dict) and "id" in value else ""), value)
            for k, value in enumerate(data)
        ]
    for where, value in items:
        found = _first_constant(value, where)
        if found is not None:
            return found
    return None


def _parse_int(digits: str) -> int:
    """``int``, but an integer past Python's digit limit is bad input, not a ``ValueError`` with advice for coders."""
    try:
        return int(digits)
    except ValueError:
        size = len(digits.lstrip("-"))
        raise InvalidInputError(f"JSON contains an integer with {size} digits, too many to read") from None


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object as a dict; a repeated key is an error, since ``json`` would silently keep the last value."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise InvalidInputError(f"JSON object has the key {key!r} twice")
        out[key] = value
    return out


def json_ready(data: Any) -> Any:
    """``data`` with each non-finite float as text (``"nan"``, ``"inf"``, ``"-inf"``), which strict JSON cannot hold:
    for reports and grids, where a ratio over nothing or an infinite setting is a result, not bad data."""
    if isinstance(data, float) and not math.isfinite(data):
        return str(data)
    if isinstance(data, dict):
        return {key: json_ready(value) for key, value in data.items()}
    if isinstance(data, (list, tuple)):
        return [json_ready(value) for value in data]
    return data


def write_json(data: Any, path: str | Path) -> None:
    """Strict JSON (no NaN), written whole or not at all (``files.write_atomically``)."""
    write_text(path, json.dumps(data, indent=1, allow_nan=False) + "\n")


def read_scene(path: str | Path) -> Scene:
    """A scene file, its planes in metres (``check_metres``)."""
    return _with_path(path, _scene_in_metres)


def _scene_in_metres(data: Any) -> Scene:
    scene = Scene.from_dict(data)
    check_metres(scene)
    return scene


def read_graph(path: str | Path) -> ConceptGraph:
    return _with_path(path, lambda data: ConceptGraph.from_dict(data))


def _with_path(path: str | Path, parse):
    data = read_json(path)
    try:
        return parse(data)
    except InvalidInputError as err:
        raise InvalidInputError(f"{path}: {err}") from None


def write_scene(scene: Scene, path: str | Path) -> None:
    write_json(scene.to_dict(), path)


def write_graph(graph: ConceptGraph, path: str | Path) -> None:
    write_json(graph.to_dict(), path)


def plausible_units(plausible, measure: float, typical: float) -> list[str]:
    """The names of ``UNITS`` whose metres per unit ``plausible`` accepts, the one that makes ``measure`` (in the
    file's units) nearest ``typical`` metres first: the unit guess of a plan or a plane set not in metres."""
    fits = [name for name, metres in UNITS.items() if plausible(metres)]
    return sorted(fits, key=lambda name: abs(math.log(measure * UNITS[name] / typical)))


def check_metres(scene: Scene) -> None:
    """Refuse a plane set whose median plane length is implausible in metres, naming the unit it looks like: a map in
    millimetres would otherwise be detected at a thousand times the scale the networks learned, and fail only when
    its covariances come out absurd."""
    if len(scene.planes) < 3:
        return
    median = float(np.median(scene.arrays()["lengths"]))
    low, high = PLAUSIBLE_PLANE_LENGTH
    if low <= median <= high:
        return
    fits = plausible_units(lambda metres: low <= median * metres <= high, median, TYPICAL_PLANE_LENGTH)
    if fits:
        others = f" (or {', '.join(fits[1:])})" if len(fits) > 1 else ""
        fix = f"it looks like {fits[0]}{others}: multiply every centroid, length and height by {UNITS[fits[0]]:g}"
    else:
        fix = "no unit that f3dsg knows makes it plausible"
    raise InvalidInputError(
        f"the planes are {median:.3g} long at the median, implausible in metres (a wall face is {low:g} to {high:g} m):"
        f" {fix}; f3dsg reads plane sets in metres"
    )

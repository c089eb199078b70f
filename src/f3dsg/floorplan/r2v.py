"""Importer for the R2V vector annotations of real LIFULL HOME'S floor plans (1,279 Japanese apartments).

Source: ``art-programmer/FloorplanTransformation`` (Liu et al., ICCV 2017, MIT licence), folder
``data/floorplan_representation/<2 hex>/<2 hex>/<28 hex>/<NNNN>.txt``. Each line is
``x_min y_min x_max y_max category dump1 dump2`` (tab-separated, image pixels, y down):

- ``wall``: a wall centreline from (x_min, y_min) to (x_max, y_max), no thickness; walls run
  straight through doors. For the few non-axis walls the two points are the real endpoints (not
  sorted), so they are read as a segment, never as a box.
- ``door``: an opening segment on a wall line.
- room labels (:data:`ROOM_CATEGORIES`): a box somewhere inside the room (the text label), not its
  extent; its centre names the free-space cell that contains it.
- icons and junction points (:data:`IGNORED_CATEGORIES`): not used, except toilets and bathtubs,
  whose sizes help to find the scale.

Conversion (every constant below is documented where it is defined):

- **scale** (m/px), per plan, from three size cues whose physical size barely varies: the lower
  quartile of the door lengths, the long side of the toilet icons and of the bathtub icons. Each cue
  gives an m/px estimate; the plan's scale is their median (:func:`estimate_scale`). A fixed m/px is
  useless here: the source images differ in resolution (wall extents from 127 to 1,897 px). Door
  lengths alone are erratic (their coefficient of variation within a plan is 0.46 in the median:
  hinged doors, sliding doors and balcony windows are all ``door``). Over the dataset the cues agree
  pairwise to a log-standard deviation of 0.18–0.20 (about 12–15 % error each, so about 8 % for their
  median); 1,176 plans have all three cues, 102 fewer, one none (it falls back to its wall extent).
  The ratios between the three assumed sizes are the dataset's median ratios; their common level is
  set so that the median restroom is 0.91 m wide between wall centrelines (the 910 mm module of
  Japanese construction) and the median bedroom is 6.0 jō (9.7 m² at 1.62 m²/jō, the commonest size in
  Japanese listings). The result: median bathroom 1.37 × 1.80 m between centrelines (a unit bath),
  plan extents 6.2 / 9.1 / 13.2 m (5th / 50th / 95th percentile), floor area inside the rooms
  17 / 36 / 70 m² (studios to three-bedroom flats).
- **frame**: x to the right, y flipped (image y down → map y up, so the frame stays right-handed),
  origin at the bottom-left corner of the walls' bounding box.
- **walls** get one assumed thickness :data:`WALL_THICKNESS`; wall ends that stop short of, or
  overshoot, another wall by less than :data:`SNAP_TOLERANCE` are moved onto it before buffering
  (:func:`snap_wall_ends`), so that rooms close.
- **doors** become :class:`Opening` regions across the wall (``Opening.on_centreline``); **labels**
  become small :class:`Room` boxes (side :data:`LABEL_BOX`) around the label centre.

``derive_scene`` (the one ground-truth definition) then turns the plan into planes and GT rooms
and walls. A plan is **rejected** (:class:`R2VPlanError`, an :class:`InvalidInputError` with a short
``reason``) when its file is malformed (the message names the file and line), when it has no walls,
no room labels or no enclosed room, and (by default) when a room's walls leave it open to the outside
(:func:`import_r2v_plan`). :func:`import_r2v_dataset` does this for the whole set (or one split) and
reports what was imported and what was rejected, and why. Over the 1,279 plans: 1,267 imported, 12
rejected (all open to the outside), about 15 ms per plan.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

from f3dsg.errors import InvalidInputError
from f3dsg.floorplan.ground_truth import MERGE_GAP, derive_scene, free_space
from f3dsg.floorplan.model import PLAUSIBLE_EXTENT, Floorplan, Opening, Room, Wall, wall_footprint
from f3dsg.scene import Scene

R2V_ENV_VAR = "F3DSG_R2V_DIR"
"""Environment variable naming the dataset folder (the one holding ``data/floorplan_representation``)."""
R2V_DIRNAME = "r2v-lifull-annotations"
R2V_PLANS_SUBDIR = Path("data") / "floorplan_representation"
R2V_SOURCE = "r2v-lifull"

ROOM_CATEGORIES = frozenset(
    {
        "bedroom",
        "living_room",
        "kitchen",
        "bathroom",
        "restroom",
        "washing_room",
        "corridor",
        "closet",
        "balcony",
        "entrance",
        "PS",
        "stairs",
        "office",
        "dining_room",
        "laundry_room",
    }
)
"""Categories whose box is a room label (a point inside the room)."""
IGNORED_CATEGORIES = frozenset({"washing_basin", "toilet", "bathtub", "cooking_counter", "special", "point"})
"""Icons (bounding boxes of fixtures) and ``point`` (zero-size marks): not walls, doors or rooms.
Any category outside these, ``wall``, ``door`` and :data:`ROOM_CATEGORIES` rejects the plan."""

WALL_THICKNESS = 0.12
"""Assumed thickness (m) of every wall: R2V draws centrelines only. Japanese apartment partitions are
about 0.1–0.15 m. Thicker walls shrink pipe spaces and shallow closets below ``MIN_ROOM_AREA``: over
the dataset, 0.10 / 0.12 / 0.15 m leave 918 / 994 / 1,127 labels in such small cells and give
10,864 / 10,769 / 10,601 GT rooms; leaks between rooms do not change (81)."""

DOOR_QUANTILE = 25.0
"""Percentile of a plan's door lengths used as the door size cue. R2V ``door`` segments include wide
sliding and balcony openings, so the median is erratic; the lower quartile is a hinged door."""
DOOR_WIDTH = 0.70
"""Width (m) that the lower-quartile door of a plan is assumed to have (a Japanese interior door leaf)."""
MIN_DOORS = 3
"""A plan needs at least this many doors for the door cue."""
TOILET_LENGTH = 0.75
"""Long side (m) of a toilet icon's box (a Western toilet with its tank, about 0.7–0.8 m). In the data
the lower-quartile door is 0.93 times the toilet's long side (median over plans): 0.70 / 0.93."""
BATHTUB_LENGTH = 1.20
"""Long side (m) of a bathtub icon's box (Japanese unit-bath tubs, about 1.1–1.4 m). In the data the
lower-quartile door is 0.58 times the bathtub's long side (median over plans): 0.70 / 0.58."""
FALLBACK_EXTENT = 9.1
"""When a plan has no size cue: its larger wall extent (px) is mapped to this many metres, the median
extent of the plans scaled by their cues."""

SNAP_TOLERANCE = 0.3
"""Wall ends within this distance (m) of another wall are extended (or trimmed) onto it before buffering
(:func:`snap_wall_ends`). A gap this narrow is never a passage; buffering alone closes gaps up to the
wall thickness. Over all 1,279 plans (none rejected), 0.3 m against no snapping moves 2,995 of
61,000 wall ends, and: labels of rooms open to the outside 31 → 18, GT rooms that mix an enclosed
room's label with a living-space label (walls missing between them) 96 → 83, GT rooms 10,823 →
10,857, about 65 more 4-plane rooms. 0.45 m removes hardly any more leaks but loses planes and
leaves more rooms unlabelled."""


LABEL_BOX = 0.2
"""Side (m) of the square room polygon placed at a label's centre: only its position matters."""

SPLIT_FRACTIONS = (("train", 80), ("val", 10), ("test", 10))
"""Split of plan ids by ``int(sha256(id)[:8 hex]) % 100``: < 80 train, < 90 val, else test."""

_FIELDS_MIN, _FIELDS_MAX = 5, 7
MAX_PIXEL = 1.0e5
"""The largest pixel coordinate (absolute) of a line: the R2V images are a few thousand pixels across."""
_PLAN_ID = re.compile(r"^[0-9a-f]{32}/\d{4}$")


class R2VPlanError(InvalidInputError):
    """A plan that cannot give a sensible scene; ``reason`` is a short category for the report."""

    def __init__(self, message: str, reason: str):
        super().__init__(message)
        self.reason = reason


# ----------------------------------------------------------------------------------------------------
# Finding the dataset


def _repo_root() -> Path:
    """Repository root from this file's location (``<root>/src/f3dsg/floorplan/r2v.py``)."""
    return Path(__file__).resolve().parents[3]


def _candidate_roots() -> list[tuple[str, Path]]:
    out = []
    env = os.environ.get(R2V_ENV_VAR)
    if env:
        out.append((f"${R2V_ENV_VAR}", Path(env).expanduser()))
    out.append(("the working directory", Path.cwd().parent / "shared" / "realdata" / R2V_DIRNAME))
    out.append(("the repository", _repo_root().parent / "shared" / "realdata" / R2V_DIRNAME))
    return out


def _plans_dir(root: str | Path) -> Path:
    """The folder holding ``<2 hex>/<2 hex>/<28 hex>/<NNNN>.txt``: ``root`` itself or its ``data/...``."""
    root = Path(root)
    nested = root / R2V_PLANS_SUBDIR
    return nested if nested.is_dir() else root


def find_r2v_root(required: bool = True) -> Path | None:
    """The R2V dataset folder: ``$F3DSG_R2V_DIR``, else ``<cwd>/../shared/realdata/r2v-lifull-annotations``,
    else ``<repository root>/../shared/realdata/r2v-lifull-annotations``.

    A candidate counts when it holds ``data/floorplan_representation``. When ``$F3DSG_R2V_DIR`` is set
    but wrong, that is an error (even with ``required=False``: a typo should not silently skip).
    Without a hit, raise :class:`InvalidInputError` naming the places tried, or return ``None`` when
    not ``required``.
    """
    tried = []
    for what, path in _candidate_roots():
        if (path / R2V_PLANS_SUBDIR).is_dir():
            return path
        if what.startswith("$"):
            raise InvalidInputError(
                f"{R2V_ENV_VAR}={path} does not hold the R2V dataset (no {R2V_PLANS_SUBDIR} folder in it)"
            )
        tried.append(f"{path} ({what})")
    if not required:
        return None
    raise InvalidInputError(
        "R2V dataset not found; looked in "
        + "; ".join(tried)
        + f". Set {R2V_ENV_VAR} to the folder that holds {R2V_PLANS_SUBDIR}"
    )


def r2v_plan_id(path: str | Path) -> str | None:
    """``'<32 hex>/<NNNN>'`` from a plan file's last three folders and its name, or None off the layout."""
    path = Path(path)
    parts = path.parts[-4:]
    if len(parts) == 4:
        plan_id = f"{parts[0]}{parts[1]}{parts[2]}/{path.stem}"
        if _PLAN_ID.match(plan_id):
            return plan_id
    return None


def r2v_plan_ids(root: str | Path) -> list[str]:
    """All plan ids under ``root`` (the dataset folder or its ``data/floorplan_representation``), sorted."""
    plans = _plans_dir(root)
    if not plans.is_dir():
        raise InvalidInputError(f"{root}: not a folder")
    ids = []
    for p in plans.glob("*/*/*/*.txt"):
        plan_id = r2v_plan_id(p)
        if plan_id is not None:
            ids.append(plan_id)
    if not ids:
        raise InvalidInputError(f"{plans}: no R2V plan files (<2 hex>/<2 hex>/<28 hex>/<NNNN>.txt) found")
    return sorted(ids)


def r2v_plan_path(root: str | Path, plan_id: str) -> Path:
    """The ``.txt`` file of a plan id under ``root``."""
    if not _PLAN_ID.match(plan_id):
        raise InvalidInputError(f"not an R2V plan id: {plan_id!r} (expected '<32 hex>/<NNNN>')")
    digest, number = plan_id.split("/")
    return _plans_dir(root) / digest[:2] / digest[2:4] / digest[4:] / f"{number}.txt"


def r2v_split(plan_id: str) -> str:
    """``'train'``, ``'val'`` or ``'test'`` for a plan id, fixed forever by a hash of the id.

    ``bucket = int(sha256(plan_id.encode("utf-8")).hexdigest()[:8], 16) % 100``: buckets 0–79 are
    train, 80–89 val, 90–99 test. It never depends on file order or on which other plans exist.
    """
    bucket = int(hashlib.sha256(plan_id.encode("utf-8")).hexdigest()[:8], 16) % 100
    upper = 0
    for name, share in SPLIT_FRACTIONS:
        upper += share
        if bucket < upper:
            return name
    raise AssertionError("split fractions must sum to 100")


# ----------------------------------------------------------------------------------------------------
# Parsing


@dataclass(frozen=True)
class R2VItem:
    """One annotation line in pixels: ``(x1, y1) → (x2, y2)`` and its category; ``line`` is 1-based."""

    x1: float
    y1: float
    x2: float
    y2: float
    category: str
    line: int

    @property
    def length(self) -> float:
        return math.hypot(self.x2 - self.x1, self.y2 - self.y1)

    @property
    def long_side(self) -> float:
        return max(abs(self.x2 - self.x1), abs(self.y2 - self.y1))


def parse_r2v(path: str | Path) -> list[R2VItem]:
    """The annotation lines of one plan file, validated.

    A line has 5 to 7 whitespace-separated fields: four finite pixel coordinates, a category, and the
    two unused ``dump`` fields (a few real lines lack the last one). Blank lines are skipped. An empty
    file, a wrong field count, a coordinate that is not a finite number (text, NaN, inf) or beyond
    ``MAX_PIXEL``, or an unknown category raises :class:`R2VPlanError` naming the file and the line.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise R2VPlanError(f"{path}: no such file", "missing file") from None
    except UnicodeDecodeError:
        raise R2VPlanError(f"{path}: not a UTF-8 text file", "malformed file") from None
    known = ROOM_CATEGORIES | IGNORED_CATEGORIES | {"wall", "door"}
    items = []
    for number, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        where = f"{path}: line {number}"
        if not _FIELDS_MIN <= len(fields) <= _FIELDS_MAX:
            raise R2VPlanError(
                f"{where}: expected {_FIELDS_MIN}–{_FIELDS_MAX} fields "
                "'x_min y_min x_max y_max category [dump1 [dump2]]', "
                f"got {len(fields)}",
                "malformed line",
            )
        coords = []
        for k, value in enumerate(fields[:4]):
            try:
                v = float(value)
            except ValueError:
                raise R2VPlanError(f"{where}: field {k + 1} is not a number: {value!r}", "malformed line") from None
            if not math.isfinite(v):
                raise R2VPlanError(f"{where}: field {k + 1} is not finite: {value!r}", "malformed line")
            if abs(v) > MAX_PIXEL:
                raise R2VPlanError(
                    f"{where}: field {k + 1} is an absurd pixel coordinate: {value!r} (> {MAX_PIXEL:g})",
                    "malformed line",
                )
            coords.append(v)
        category = fields[4]
        if category not in known:
            raise R2VPlanError(f"{where}: unknown category {category!r}", "unknown category")
        items.append(R2VItem(*coords, category, number))
    if not items:
        raise R2VPlanError(f"{path}: file is empty", "empty file")
    return items


# ----------------------------------------------------------------------------------------------------
# Scale


def scale_cues(items: Iterable[R2VItem]) -> dict[str, float]:
    """m/px estimates of one plan from its doors, toilets and bathtubs (only the cues it has)."""
    items = list(items)
    doors = [it.length for it in items if it.category == "door" and it.length > 0]
    toilets = [it.long_side for it in items if it.category == "toilet" and it.long_side > 0]
    tubs = [it.long_side for it in items if it.category == "bathtub" and it.long_side > 0]
    cues = {}
    if len(doors) >= MIN_DOORS:
        cues["door"] = DOOR_WIDTH / float(np.percentile(doors, DOOR_QUANTILE))
    if toilets:
        cues["toilet"] = TOILET_LENGTH / float(np.median(toilets))
    if tubs:
        cues["bathtub"] = BATHTUB_LENGTH / float(np.median(tubs))
    return cues


def estimate_scale(items: Iterable[R2VItem]) -> tuple[float, str, dict[str, float]]:
    """``(metres_per_pixel, rule, cues)``: the median of the cues, or the extent fallback without any."""
    items = list(items)
    cues = scale_cues(items)
    if cues:
        return float(np.median(list(cues.values()))), "cues", cues
    walls = [it for it in items if it.category == "wall"]
    xs = [v for it in walls for v in (it.x1, it.x2)]
    ys = [v for it in walls for v in (it.y1, it.y2)]
    extent = max(max(xs) - min(xs), max(ys) - min(ys)) if walls else 0.0
    if extent <= 0:
        raise R2VPlanError("walls have no extent, so the plan has no scale", "no walls")
    return FALLBACK_EXTENT / extent, "extent fallback", cues


# ----------------------------------------------------------------------------------------------------
# Geometry


def snap_wall_ends(lines: list[LineString], tolerance: float) -> tuple[list[LineString], int]:
    """Close small gaps at wall ends before buffering: returns the new centrelines and the ends moved.

    Every end of every wall (``tolerance`` in m; positions are from the original lines, so the order
    of walls does not matter):

    1. **extend**: if the ray from the end, along its wall and away from it, meets another wall within
       ``tolerance`` (on it, or within ``tolerance`` past its ends) and nothing blocks the way, the end
       moves there. An end that already touches another wall blocks its ray only where it joins that
       wall's interior (a T) or crosses it, not where the two meet end to end (an L corner whose
       neighbour is a little off, the common case in R2V).
    2. **join**: otherwise, a free end (touching no other wall) with a collinear wall ahead, whose
       nearer end lies within ``tolerance``, moves along its line to that end.
    3. **trim**: otherwise, a free end that overshoots a crossing wall by at most ``tolerance`` is
       cut back onto it.
    """
    if tolerance <= 0 or len(lines) < 2:
        return lines, 0
    coords = [np.asarray(line.coords, dtype=float)[[0, -1]] for line in lines]
    tree = shapely.STRtree(lines)
    out = [c.copy() for c in coords]
    moved = 0
    for i, (a, b) in enumerate(coords):
        for end in (0, 1):
            p, q = (a, b) if end == 0 else (b, a)
            direction = (p - q) / np.linalg.norm(p - q)
            point = Point(p)
            near = [int(j) for j in tree.query(point, predicate="dwithin", distance=tolerance) if j != i]
            touching = [j for j in near if lines[j].distance(point) <= _EPS]
            target = _extend(p, direction, near, coords, tolerance)
            if target is None and not touching:
                target = _join(p, direction, near, coords, tolerance)
                if target is None:
                    target = _trim(p, direction, near, coords, min(tolerance, 0.5 * lines[i].length))
            if target is not None and np.linalg.norm(target - p) > _EPS:
                out[i][end] = target
                moved += 1
    return [LineString(c) for c in out], moved


_EPS = 1e-6


def _ray(p, direction, c, d):
    """Where the line through ``p`` along ``direction`` meets the line c–d: ``(s, u)`` with the hit at
    ``p + s·direction = c + u·(d − c)``, or None when parallel."""
    e = d - c
    denom = direction[0] * e[1] - direction[1] * e[0]
    if abs(denom) < 1e-9 * np.linalg.norm(e):
        return None
    w = c - p
    s = (w[0] * e[1] - w[1] * e[0]) / denom
    u = (w[0] * direction[1] - w[1] * direction[0]) / denom
    return s, u


def _ray_hits(p, direction, near, coords):
    """``(s, u, length)`` for each nearby wall that the ray ``p + s·direction`` meets at ``c + u·(d − c)``."""
    for j in near:
        c, d = coords[j]
        hit = _ray(p, direction, c, d)
        if hit is not None:
            yield hit[0], hit[1], np.linalg.norm(d - c)


def _extend(p, direction, near, coords, tolerance):
    best = None
    for s, u, length in _ray_hits(p, direction, near, coords):
        inside = _EPS / length < u < 1 - _EPS / length
        if abs(s) <= _EPS:
            if inside:
                return None  # a T or a crossing: the end is closed already
            continue  # an L corner: the neighbour does not block the ray
        slack = tolerance / length
        if _EPS < s <= tolerance and -slack <= u <= 1 + slack and (best is None or s < best[0]):
            best = (s, p + s * direction)
    return None if best is None else best[1]


def _join(p, direction, near, coords, tolerance):
    best = None
    for j in near:
        c, d = coords[j]
        e = d - c
        if abs(direction[0] * e[1] - direction[1] * e[0]) > 1e-9 * np.linalg.norm(e):
            continue  # not parallel
        for other in (c, d):
            ahead = float((other - p) @ direction)
            off_line = abs(float(direction[0] * (other - p)[1] - direction[1] * (other - p)[0]))
            if _EPS < ahead <= tolerance and off_line <= _EPS and (best is None or ahead < best[0]):
                best = (ahead, other)
    return None if best is None else best[1]


def _trim(p, direction, near, coords, tolerance):
    best = None
    for s, u, _ in _ray_hits(p, direction, near, coords):
        if -tolerance <= s < -_EPS and 0.0 <= u <= 1.0 and (best is None or s > best[0]):
            best = (s, p + s * direction)
    return None if best is None else best[1]


def read_r2v(
    path: str | Path,
    *,
    thickness: float = WALL_THICKNESS,
    metres_per_pixel: float | None = None,
    enlarge: float = 1.0,
    snap_tolerance: float = SNAP_TOLERANCE,
    plan_id: str | None = None,
) -> Floorplan:
    """One R2V plan file → :class:`Floorplan` in metres (see the module docstring for the rules).

    ``metres_per_pixel`` overrides the estimated scale. ``enlarge`` draws the plan that many times as large as at
    that scale with each door as wide as there (about its midpoint): larger rooms, not wider doors, since a
    larger flat's doors are a door's width. Zero-length wall or door segments (6 in the dataset) carry no
    geometry and are left out, counted in ``meta['zero_length_segments']``.
    Raises :class:`R2VPlanError` (an :class:`InvalidInputError`) naming the file, and the line where one
    is to blame, for malformed files and for plans without walls or room labels.

    ``meta`` (it travels into the scene): ``source``, ``plan_id``, ``split``, ``metres_per_pixel`` (as drawn,
    ``enlarge`` included), ``enlarged``, ``scale_rule`` (of the scale before ``enlarge``: ``'cues'``,
    ``'extent fallback'`` or ``'given'``), ``scale_cues`` (m/px per cue),
    ``origin_px`` (the pixel at the map origin: map = ((x − x0)·s, (y0 − y)·s)), ``wall_thickness``,
    ``snap_tolerance``, ``snapped_wall_ends``, ``doors_off_wall`` (doors whose midpoint is more than half
    a wall thickness from every wall centreline: kept, but they cut no wall), ``label_lines`` (the file
    line of each room label, in the order of ``rooms``) and, when there are any, ``zero_length_segments``.
    """
    path = Path(path)
    if not (math.isfinite(thickness) and thickness > 0):
        raise InvalidInputError(f"wall thickness must be positive, got {thickness!r}")
    if not (math.isfinite(enlarge) and enlarge > 0):
        raise InvalidInputError(f"enlarge must be positive, got {enlarge!r}")
    items = parse_r2v(path)
    plan_id = plan_id or r2v_plan_id(path) or path.stem
    zero = Counter(it.category for it in items if it.category in ("wall", "door") and it.length == 0)
    walls_px = [it for it in items if it.category == "wall" and it.length > 0]
    doors_px = [it for it in items if it.category == "door" and it.length > 0]
    labels_px = [it for it in items if it.category in ROOM_CATEGORIES]
    if not walls_px:
        raise R2VPlanError(f"{path}: no wall segments", "no walls")
    if not labels_px:
        raise R2VPlanError(f"{path}: no room labels", "no room labels")
    if metres_per_pixel is None:
        try:
            scale, rule, cues = estimate_scale(items)
        except R2VPlanError as err:
            raise R2VPlanError(f"{path}: {err}", err.reason) from None
    else:
        if not (math.isfinite(metres_per_pixel) and metres_per_pixel > 0):
            raise InvalidInputError(f"metres_per_pixel must be positive, got {metres_per_pixel!r}")
        scale, rule, cues = float(metres_per_pixel), "given", {}
    scale *= enlarge
    _check_extent(path, walls_px, scale)
    x0 = min(min(it.x1, it.x2) for it in walls_px)
    y0 = max(max(it.y1, it.y2) for it in walls_px)

    def to_map(x: float, y: float) -> tuple[float, float]:
        return ((x - x0) * scale, (y0 - y) * scale)

    def segment(it: R2VItem) -> LineString:
        return LineString([to_map(it.x1, it.y1), to_map(it.x2, it.y2)])

    lines, snapped = snap_wall_ends([segment(it) for it in walls_px], snap_tolerance)
    walls = tuple(Wall(wall_footprint(line, thickness), line, thickness) for line in lines)
    doors = [shapely.affinity.scale(segment(it), 1 / enlarge, 1 / enlarge, origin="centroid") for it in doors_px]
    openings = [Opening.on_centreline(line, thickness) for line in doors]
    centrelines = shapely.union_all(lines)
    off_wall = sum(o.line.interpolate(0.5, normalized=True).distance(centrelines) > 0.5 * thickness for o in openings)
    rooms = []
    half = 0.5 * LABEL_BOX
    for it in labels_px:
        cx, cy = to_map(0.5 * (it.x1 + it.x2), 0.5 * (it.y1 + it.y2))
        rooms.append(Room(shapely.box(cx - half, cy - half, cx + half, cy + half), it.category))
    meta: dict[str, Any] = {
        "source": R2V_SOURCE,
        "plan_id": plan_id,
        "split": r2v_split(plan_id),
        "metres_per_pixel": scale,
        "enlarged": enlarge,
        "scale_rule": rule,
        "scale_cues": cues,
        "origin_px": [x0, y0],
        "wall_thickness": thickness,
        "snap_tolerance": snap_tolerance,
        "snapped_wall_ends": snapped,
        "doors_off_wall": off_wall,
        "label_lines": [it.line for it in labels_px],
    }
    if zero:
        meta["zero_length_segments"] = dict(sorted(zero.items()))
    return Floorplan(walls, tuple(openings), tuple(rooms), meta=meta)


def _check_extent(path: Path, walls: list[R2VItem], scale: float) -> None:
    """Refuse walls that reach farther than a building at the plan's scale, naming the farthest one's line."""
    ends = np.array([(it.x1, it.y1, it.x2, it.y2) for it in walls]).reshape(-1, 2, 2)
    extent = float(np.max(ends.reshape(-1, 2).max(0) - ends.reshape(-1, 2).min(0))) * scale
    if extent <= PLAUSIBLE_EXTENT[1]:
        return
    offset = np.abs(ends - np.median(ends.reshape(-1, 2), axis=0)).max(axis=(1, 2))
    far = walls[int(np.argmax(offset))]
    raise R2VPlanError(
        f"{path}: line {far.line}: the walls span {extent:.3g} m at {scale:.3g} m/px, more than a building "
        f"({PLAUSIBLE_EXTENT[1] / 1000:g} km); this wall lies {offset.max():.3g} px from the plan's middle",
        "implausible extent",
    )


# ----------------------------------------------------------------------------------------------------
# Labels against the derived rooms


def label_rooms(plan: Floorplan, scene: Scene) -> list[int | None]:
    """For each room label of ``plan`` (in order), the GT room of ``scene`` it names, or None.

    The room whose polygon overlaps the label's box most (a label in no room's polygon names none).
    GT polygons are outer rings, so unlike ``derive_scene``'s ``meta['room_labels']`` (which matches the
    cells themselves) a label inside a room enclosed by another room may name the outer one.
    """
    if scene.ground_truth is None or not scene.ground_truth.rooms:
        return [None] * len(plan.rooms)
    rooms = list(scene.ground_truth.rooms)
    polygons = [shapely.Polygon(r.polygon) for r in rooms]
    tree = shapely.STRtree(polygons)
    out: list[int | None] = []
    for room in plan.rooms:
        best, best_area = None, 0.0
        for k in tree.query(room.polygon):
            area = polygons[int(k)].intersection(room.polygon).area
            if area > best_area:
                best, best_area = rooms[int(k)].id, area
        out.append(best)
    return out


ENCLOSED_CATEGORIES = frozenset({"bathroom", "restroom", "closet", "PS", "balcony"})
"""Rooms that always have walls of their own (a door is an opening, not a gap)."""
LIVING_CATEGORIES = frozenset(
    {"bedroom", "living_room", "kitchen", "dining_room", "office", "corridor", "entrance", "stairs"}
)
"""Rooms that are often open to each other (an LDK, an entrance hall open to its corridor)."""


def _leaking(labels: set[str]) -> bool:
    """A cell that holds an enclosed room's label and a living-space label: walls are missing there."""
    return bool(labels & ENCLOSED_CATEGORIES) and bool(labels & LIVING_CATEGORIES)


ENVELOPE_GAP = MERGE_GAP
"""Gaps in the walls narrower than this (m) are closed when finding a plan's envelope (the walls'
morphological closing by half of it, holes filled): the GT definition's door width, so a gap that a
door would fill but no wall does is a missing wall."""


def label_places(plan: Floorplan, hits: list[int | None]) -> list[str]:
    """For each room label: ``'room'`` (it names a GT room, see :func:`label_rooms`), else where its
    centre falls: ``'wall'`` material; a ``'small cell'`` (a free-space cell below ``MIN_ROOM_AREA``,
    typically a pipe space or a shallow closet); the outside cell but within the plan's envelope
    (:data:`ENVELOPE_GAP`), ``'open'``: a room whose walls leave a gap to the outside; or the outside
    cell beyond the envelope, ``'beyond'``: a stray label or a void (a stairwell) that is no room."""
    places = ["room" if hit is not None else "" for hit in hits]
    if all(places):
        return places
    walls = plan.walls_union()
    _, outside = free_space(walls)
    radius = 0.5 * ENVELOPE_GAP
    # simplify: collinear vertices left by the union make GEOS divide by zero in a mitred buffer
    closed = walls.simplify(1e-6).buffer(radius, join_style="mitre").buffer(-radius, join_style="mitre")
    envelope = shapely.union_all([Polygon(g.exterior) for g in getattr(closed, "geoms", [closed]) if not g.is_empty])
    for k, room in enumerate(plan.rooms):
        if places[k]:
            continue
        centre = room.polygon.centroid
        if walls.covers(centre):
            places[k] = "wall"
        elif any(g.covers(centre) for g in outside):
            places[k] = "open" if envelope.covers(centre) else "beyond"
        else:
            places[k] = "small cell"
    return places


def _counts(values: Iterable[str]) -> dict[str, int]:
    return dict(sorted(Counter(values).items()))


def plan_stats(plan: Floorplan, scene: Scene) -> dict[str, Any]:
    """Counts for the dataset report: planes, GT rooms and walls, and how the labels fall on the rooms.

    ``labels_outside``: labels that name no GT room, and ``labels_outside_where`` where they fall
    (:func:`label_places`) and ``labels_outside_categories`` what they are;
    ``rooms_unlabelled``: GT rooms that no label falls in; ``rooms_multilabel``: GT rooms holding labels
    of two or more different categories (an open LDK, or rooms that leak into each other);
    ``rooms_leaking``: GT rooms holding the label of an :data:`ENCLOSED_CATEGORIES` room and of a
    :data:`LIVING_CATEGORIES` room (a bathroom in the kitchen's cell: the annotation misses a wall).
    """
    gt = scene.ground_truth
    hits = label_rooms(plan, scene)
    by_room: dict[int, set[str]] = {}
    for room, hit in zip(plan.rooms, hits):
        if hit is not None:
            by_room.setdefault(hit, set()).add(room.label or "")
    rooms = gt.rooms if gt else ()
    return {
        "wall_segments": len(plan.walls),
        "doors": len(plan.openings),
        "doors_off_wall": int(plan.meta.get("doors_off_wall", 0)),
        "zero_length_segments": sum(plan.meta.get("zero_length_segments", {}).values()),
        "snapped_wall_ends": int(plan.meta.get("snapped_wall_ends", 0)),
        "scale_rule": plan.meta.get("scale_rule"),
        "labels": len(plan.rooms),
        "planes": len(scene.planes),
        "rooms": len(rooms),
        "gt_walls": len(gt.walls) if gt else 0,
        "room_plane_counts": [len(r.planes) for r in rooms],
        "room_areas": [float(shapely.Polygon(r.polygon).area) for r in rooms],
        "labels_outside": sum(h is None for h in hits),
        "labels_outside_where": _counts(p for p in label_places(plan, hits) if p != "room"),
        "labels_outside_categories": _counts(r.label or "" for r, h in zip(plan.rooms, hits) if h is None),
        "rooms_unlabelled": sum(r.id not in by_room for r in rooms),
        "rooms_multilabel": sum(len(v) > 1 for v in by_room.values()),
        "rooms_leaking": sum(_leaking(v) for v in by_room.values()),
        "room_labels_by_id": {str(k): sorted(v) for k, v in by_room.items()},
    }


# ----------------------------------------------------------------------------------------------------
# The whole dataset


@dataclass(frozen=True)
class R2VFailure:
    """A rejected plan: a short ``reason`` (for counting) and the full ``message``."""

    reason: str
    message: str


@dataclass
class R2VImportReport:
    """Result of :func:`import_r2v_dataset`: a scene or a failure for every plan asked for."""

    root: Path
    split: str | None
    plan_ids: list[str]
    scenes: dict[str, Scene] = field(default_factory=dict)
    failures: dict[str, R2VFailure] = field(default_factory=dict)
    stats: dict[str, dict[str, Any]] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """Totals: plans, imported, rejected by reason; the rest (planes, rooms by plane count, GT walls,
        wall segments, labels outside rooms, ...) over the imported plans."""
        stats = [self.stats[i] for i in self.scenes]
        by_planes = Counter(n for s in stats for n in s["room_plane_counts"])
        times = sorted(self.seconds.values())
        return {
            "plans": len(self.plan_ids),
            "imported": len(self.scenes),
            "rejected": len(self.failures),
            "rejected_by_reason": dict(sorted(Counter(f.reason for f in self.failures.values()).items())),
            "planes": sum(s["planes"] for s in stats),
            "rooms": sum(s["rooms"] for s in stats),
            "rooms_by_plane_count": {str(k): by_planes[k] for k in sorted(by_planes)},
            "gt_walls": sum(s["gt_walls"] for s in stats),
            "wall_segments": sum(s["wall_segments"] for s in stats),
            "doors": sum(s["doors"] for s in stats),
            "doors_off_wall": sum(s["doors_off_wall"] for s in stats),
            "zero_length_segments_dropped": sum(s["zero_length_segments"] for s in stats),
            "snapped_wall_ends": sum(s["snapped_wall_ends"] for s in stats),
            "scale_rules": dict(sorted(Counter(s["scale_rule"] for s in stats).items())),
            "labels": sum(s["labels"] for s in stats),
            "labels_outside_rooms": sum(s["labels_outside"] for s in stats),
            "labels_outside_rooms_where": _total(s["labels_outside_where"] for s in stats),
            "labels_outside_rooms_categories": _total(s["labels_outside_categories"] for s in stats),
            "rooms_unlabelled": sum(s["rooms_unlabelled"] for s in stats),
            "rooms_multilabel": sum(s["rooms_multilabel"] for s in stats),
            "rooms_leaking": sum(s["rooms_leaking"] for s in stats),
            "plans_with_leaking_rooms": sum(s["rooms_leaking"] > 0 for s in stats),
            "seconds_per_plan_median": float(np.median(times)) if times else 0.0,
            "seconds_total": float(sum(times)),
        }


def _total(counts: Iterable[dict[str, int]]) -> dict[str, int]:
    out: Counter[str] = Counter()
    for c in counts:
        out.update(c)
    return dict(sorted(out.items()))


OPEN_CATEGORIES = frozenset({"balcony"})
"""Rooms that may be open to the outside (a balcony without a railing drawn): their labels in the
outside cell do not reject a plan."""


def import_r2v_plan(
    path: str | Path,
    plan_id: str | None = None,
    *,
    reject_open: bool = True,
    reject_leaking: bool = False,
    **options: Any,
) -> tuple[Floorplan, Scene]:
    """One plan file → ``(floorplan, scene)`` via :func:`read_r2v` and ``derive_scene``.

    Rejected (:class:`R2VPlanError`) besides what :func:`read_r2v` rejects:

    - ``'no enclosed rooms'``: the walls enclose no room;
    - ``'open to the outside'`` (with ``reject_open``, the default): a room label other than a
      balcony's lies in the outside cell but within the plan's envelope (``'open'`` in
      :func:`label_places`). The walls leave that room open, so it is no GT room and the faces around
      it are no planes, though a robot would see them. Labels beyond the envelope (stray labels,
      stairwell voids) do not reject a plan; they count as labels outside rooms;
    - ``'leaking rooms'`` (with ``reject_leaking``): a GT room holds an enclosed room's label and a
      living-space label (see :func:`plan_stats`): walls are missing between them.
    """
    plan = read_r2v(path, plan_id=plan_id, **options)
    scene = derive_scene(plan)
    if scene.ground_truth is None or not scene.ground_truth.rooms:
        raise R2VPlanError(f"{path}: the walls enclose no room", "no enclosed rooms")
    hits = label_rooms(plan, scene)
    if reject_open and any(h is None for h in hits):
        lines = plan.meta.get("label_lines", [None] * len(plan.rooms))
        open_rooms = [
            f"{room.label} (line {line})"
            for room, place, line in zip(plan.rooms, label_places(plan, hits), lines)
            if place == "open" and room.label not in OPEN_CATEGORIES
        ]
        if open_rooms:
            raise R2VPlanError(
                f"{path}: rooms open to the outside (their walls leave a gap under {ENVELOPE_GAP:g} m): "
                + ", ".join(open_rooms),
                "open to the outside",
            )
    if reject_leaking:
        by_room: dict[int, set[str]] = {}
        for room, hit in zip(plan.rooms, hits):
            if hit is not None:
                by_room.setdefault(hit, set()).add(room.label or "")
        leaking = sorted("+".join(sorted(v)) for v in by_room.values() if _leaking(v))
        if leaking:
            raise R2VPlanError(
                f"{path}: walls missing between rooms: one room holds {', '.join(leaking)}", "leaking rooms"
            )
    return plan, scene


def import_r2v_dataset(
    root: str | Path | None = None,
    split: str | None = None,
    progress: bool = True,
    *,
    reject_open: bool = True,
    reject_leaking: bool = False,
    **options: Any,
) -> R2VImportReport:
    """Import every plan of the dataset (or of one split) into scenes, collecting failures with reasons.

    ``root`` defaults to :func:`find_r2v_root`; ``split`` is ``'train'``, ``'val'``, ``'test'`` or None
    for all; ``reject_open`` and ``reject_leaking`` go to :func:`import_r2v_plan`, ``options`` to
    :func:`read_r2v`.
    Nothing is dropped silently: each id ends in ``report.scenes`` or ``report.failures`` (a plan that
    raises anything but :class:`InvalidInputError` is a bug and propagates). Shows a tqdm progress bar
    unless ``progress`` is False.
    """
    from tqdm import tqdm

    if split not in (None, *(name for name, _ in SPLIT_FRACTIONS)):
        raise InvalidInputError(f"unknown split {split!r}: expected 'train', 'val' or 'test'")
    root = find_r2v_root() if root is None else Path(root)
    ids = [i for i in r2v_plan_ids(root) if split is None or r2v_split(i) == split]
    report = R2VImportReport(Path(root), split, ids)
    for plan_id in tqdm(ids, desc=f"R2V {split or 'all'}", unit="plan", disable=not progress):
        start = time.perf_counter()
        try:
            plan, scene = import_r2v_plan(
                r2v_plan_path(root, plan_id),
                plan_id,
                reject_open=reject_open,
                reject_leaking=reject_leaking,
                **options,
            )
        except R2VPlanError as err:
            report.failures[plan_id] = R2VFailure(err.reason, str(err))
        except InvalidInputError as err:
            report.failures[plan_id] = R2VFailure("invalid plan", str(err))
        else:
            report.scenes[plan_id] = scene
            report.stats[plan_id] = plan_stats(plan, scene)
        report.seconds[plan_id] = time.perf_counter() - start
    return report

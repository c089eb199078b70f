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
  gives an m/px estimate; the plan's scale is their median (:func:`estimate_scale`). A plan with no
  cue falls back to mapping its wall extent to the dataset's median extent. A fixed m/px is useless
  here: the source images differ in resolution (wall extents from 127 to 1,897 px).
- **frame**: x to the right, y flipped (image y down → map y up, so the frame stays right-handed),
  origin at the bottom-left corner of the walls' bounding box.
- **walls** get one assumed thickness :data:`WALL_THICKNESS`; loose wall ends closer than
  :data:`SNAP_TOLERANCE` to another wall are extended onto it before buffering
  (:func:`snap_wall_ends`), so that rooms close.
- **doors** become :class:`Opening` regions across the wall; **labels** become small
  :class:`Room` boxes (side :data:`LABEL_BOX`) around the label centre.

``derive_scene`` (the one ground-truth definition) then turns the plan into planes and GT rooms
and walls. :func:`import_r2v_dataset` does this for the whole set (or one split) and reports what
was imported and what was rejected, and why.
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
from shapely.geometry import LineString, Point

from f3dsg.errors import InvalidInputError
from f3dsg.floorplan.ground_truth import derive_scene
from f3dsg.floorplan.model import Floorplan, Opening, Room, Wall, opening_region, wall_footprint
from f3dsg.scene import Scene

R2V_ENV_VAR = "F3DSG_R2V_DIR"
"""Environment variable naming the dataset folder (the one holding ``data/floorplan_representation``)."""
R2V_DIRNAME = "r2v-lifull-annotations"
R2V_PLANS_SUBDIR = Path("data") / "floorplan_representation"
R2V_SOURCE = "r2v-lifull"

ROOM_CATEGORIES = frozenset(
    {
        "bedroom", "living_room", "kitchen", "bathroom", "restroom", "washing_room", "corridor", "closet",
        "balcony", "entrance", "PS", "stairs", "office", "dining_room", "laundry_room",
    }
)
"""Categories whose box is a room label (a point inside the room)."""
IGNORED_CATEGORIES = frozenset({"washing_basin", "toilet", "bathtub", "cooking_counter", "special", "point"})
"""Icons (bounding boxes of fixtures) and ``point`` (zero-size marks): not walls, doors or rooms.
Any category outside these, ``wall``, ``door`` and :data:`ROOM_CATEGORIES` rejects the plan."""

WALL_THICKNESS = 0.12
"""Assumed thickness (m) of every wall: R2V draws centrelines only. Japanese apartment partitions are
about 0.1–0.15 m; a thicker value would eat the narrow pipe spaces and closets (about 0.5 m wide)."""

DOOR_QUANTILE = 25.0
"""Percentile of a plan's door lengths used as the door size cue. R2V ``door`` segments include wide
sliding and balcony openings, so the median is erratic; the lower quartile is a hinged door."""
DOOR_WIDTH = 0.75
"""Width (m) that the lower-quartile door of a plan is assumed to have (a Japanese interior door)."""
MIN_DOORS = 3
"""A plan needs at least this many doors for the door cue."""
TOILET_LENGTH = 0.80
"""Long side (m) of a toilet icon's box (a Western toilet with its tank, about 0.7–0.8 m)."""
BATHTUB_LENGTH = 1.30
"""Long side (m) of a bathtub icon's box (Japanese unit-bath tubs, about 1.2–1.4 m)."""
FALLBACK_EXTENT = 9.8
"""When a plan has no size cue: its larger wall extent (px) is mapped to this many metres, the median
extent of the plans scaled by their cues."""

SNAP_TOLERANCE = 0.0
"""Loose wall ends within this distance (m) of another wall are extended onto it before buffering."""

LABEL_BOX = 0.2
"""Side (m) of the square room polygon placed at a label's centre: only its position matters."""

SPLIT_FRACTIONS = (("train", 80), ("val", 10), ("test", 10))
"""Split of plan ids by ``int(sha256(id)[:8 hex]) % 100``: < 80 train, < 90 val, else test."""

_FIELDS_MIN, _FIELDS_MAX = 5, 7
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
        "R2V dataset not found; looked in " + "; ".join(tried)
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
    file, a wrong field count, a coordinate that is not a finite number (text, NaN, inf) or an unknown
    category raises :class:`R2VPlanError` naming the file and the line.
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
                f"{where}: expected 7 fields 'x_min y_min x_max y_max category dump1 dump2', got {len(fields)}",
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
    """Extend (or trim) loose wall ends onto the nearest other wall within ``tolerance`` (m).

    An end is loose when no other wall centreline passes within 1e-6 m of it. It moves along its own
    wall's direction to where that direction meets another wall's centreline, if that point lies within
    ``tolerance`` of the end and on the other wall (within ``tolerance`` of its extent); failing that,
    to the nearest other wall end within ``tolerance``. Returns the new lines and the number of moved ends.
    """
    if tolerance <= 0 or len(lines) < 2:
        return lines, 0
    coords = [np.asarray(l.coords, dtype=float)[[0, -1]] for l in lines]
    tree = shapely.STRtree(lines)
    moved = 0
    out = [c.copy() for c in coords]
    for i, (a, b) in enumerate(coords):
        for end in (0, 1):
            p = (a, b)[end]
            q = (b, a)[end]
            point = Point(p)
            near = [int(j) for j in tree.query(point, predicate="dwithin", distance=tolerance) if j != i]
            if not near or any(lines[j].distance(point) < 1e-6 for j in near):
                continue
            direction = (p - q) / np.linalg.norm(p - q)
            best = None
            for j in near:
                c, d = coords[j]
                hit = _ray_hit(p, direction, c, d, tolerance)
                if hit is not None and (best is None or abs(hit[0]) < abs(best[0])):
                    best = hit
            if best is not None:
                out[i][end] = best[1]
                moved += 1
                continue
            ends = [e for j in near for e in coords[j]]
            gaps = [np.linalg.norm(e - p) for e in ends]
            k = int(np.argmin(gaps))
            if gaps[k] <= tolerance:
                out[i][end] = ends[k]
                moved += 1
    return [LineString(c) for c in out], moved


def _ray_hit(p, direction, c, d, tolerance):
    """Where the line through ``p`` along ``direction`` meets segment c–d: ``(signed shift, point)``."""
    e = d - c
    length = np.linalg.norm(e)
    if length == 0:
        return None
    denom = direction[0] * e[1] - direction[1] * e[0]
    if abs(denom) < 1e-9 * length:
        return None  # parallel
    w = c - p
    s = (w[0] * e[1] - w[1] * e[0]) / denom  # shift of p along its direction
    u = (w[0] * direction[1] - w[1] * direction[0]) / denom  # position on c–d in [0, 1]
    if abs(s) > tolerance or not (-tolerance / length <= u <= 1 + tolerance / length):
        return None
    return s, p + s * direction


def read_r2v(
    path: str | Path,
    *,
    thickness: float = WALL_THICKNESS,
    metres_per_pixel: float | None = None,
    snap_tolerance: float = SNAP_TOLERANCE,
    plan_id: str | None = None,
) -> Floorplan:
    """One R2V plan file → :class:`Floorplan` in metres (see the module docstring for the rules).

    ``metres_per_pixel`` overrides the estimated scale. Zero-length wall or door segments (a handful in
    the dataset) carry no geometry and are left out; their count is in ``meta['zero_length_segments']``.
    Raises :class:`R2VPlanError` (an :class:`InvalidInputError`) naming the file, and the line where one
    is to blame, for malformed files and for plans without walls or room labels.
    """
    path = Path(path)
    if not (math.isfinite(thickness) and thickness > 0):
        raise InvalidInputError(f"wall thickness must be positive, got {thickness!r}")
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
    x0 = min(min(it.x1, it.x2) for it in walls_px)
    y0 = max(max(it.y1, it.y2) for it in walls_px)

    def to_map(x: float, y: float) -> tuple[float, float]:
        return ((x - x0) * scale, (y0 - y) * scale)

    def segment(it: R2VItem) -> LineString:
        return LineString([to_map(it.x1, it.y1), to_map(it.x2, it.y2)])

    lines, snapped = snap_wall_ends([segment(it) for it in walls_px], snap_tolerance)
    walls = tuple(Wall(wall_footprint(line, thickness), line, thickness) for line in lines)
    openings = []
    for it in doors_px:
        line = segment(it)
        openings.append(Opening(opening_region(line, thickness), line.length, line))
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
        "scale_rule": rule,
        "scale_cues": cues,
        "origin_px": [x0, y0],
        "wall_thickness": thickness,
        "snap_tolerance": snap_tolerance,
        "snapped_wall_ends": snapped,
    }
    if zero:
        meta["zero_length_segments"] = dict(sorted(zero.items()))
    return Floorplan(walls, tuple(openings), tuple(rooms), meta=meta)

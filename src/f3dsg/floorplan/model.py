"""`Floorplan`: wall footprints, openings and rooms in metres, with GeoJSON read/write (docs/method.md §11)."""

from __future__ import annotations

import math
import statistics
import warnings
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import shapely.affinity
from shapely.geometry import LineString, Polygon, mapping

from f3dsg.errors import InvalidInputError
from f3dsg.scene import MAX_COORDINATE, plausible_units, read_json, write_json

DEFAULT_HEIGHT = 2.5
"""Wall height (m) when a plan does not say: the planes' centroids sit at half of it."""
OPENING_MARGIN = 0.05
"""How far (m) an opening's region reaches past the faces of its wall, so that it always cuts them."""
DEFAULT_OPENING_DEPTH = 0.5
"""Depth (m) across the wall of a LineString opening when neither it nor any centreline wall gives one."""
META_KEY = "f3dsg"
"""Foreign member of the FeatureCollection that carries plan-level metadata (height, provenance)."""
PLAUSIBLE_EXTENT = (1.0, 10_000.0)
"""A building in metres is this many metres across (m): a plan outside it is in another unit."""
PLAUSIBLE_THICKNESS = (0.01, 2.0)
"""Median wall thickness (m) of a plan in metres; outside it, the plan is in another unit."""
TYPICAL_THICKNESS = 0.2
"""The wall thickness (m) that the unit guess of an implausible plan aims for."""
MAX_PLAN_COORDINATE = 1.0e8
"""The farthest (m) a plan's positions may lie from its file's origin: a projected CRS (UTM, a national grid, web
Mercator) stays within 2·10⁷ m. A plan beyond ``MAX_COORDINATE`` is moved near the origin (``ORIGIN_STEP``)."""
ORIGIN_STEP = 1000.0
"""On each axis that a far plan is moved along, its new origin is the walls' least coordinate rounded down to this
(m): a round number."""


class FloorplanWarning(UserWarning):
    """A feature of a plan that f3dsg reads but that changes nothing (an opening or a room on no wall)."""


def wall_footprint(centreline: LineString, thickness: float) -> Polygon:
    """Footprint of a wall drawn as a centreline: square caps so that walls meeting at a corner close it."""
    return centreline.buffer(0.5 * thickness, cap_style="square", join_style="mitre")


def opening_region(line: LineString, thickness: float) -> Polygon:
    """Region of an opening drawn on a wall centreline: the door width across the whole wall."""
    return line.buffer(0.5 * thickness + OPENING_MARGIN, cap_style="flat")


@dataclass(frozen=True)
class Wall:
    """A wall footprint; walls drawn as centrelines keep the line and thickness for writing back."""

    footprint: Polygon
    centreline: LineString | None = None
    thickness: float | None = None


@dataclass(frozen=True)
class Opening:
    """A door or other gap in a wall: ``region`` spans the wall's thickness, ``width`` its extent along it."""

    region: Polygon
    width: float
    line: LineString | None = None
    depth: float | None = None
    """For an opening drawn as a line: how deep across the wall its region reaches (the wall thickness)."""

    @classmethod
    def on_centreline(cls, line: LineString, depth: float) -> "Opening":
        """A door drawn as a segment on a wall centreline, cutting a wall ``depth`` thick."""
        return cls(opening_region(line, depth), line.length, line, depth)


@dataclass(frozen=True)
class Room:
    """A given room polygon with an optional label; it names the free-space cell it overlaps most."""

    polygon: Polygon
    label: str | None = None


@dataclass(frozen=True)
class Floorplan:
    walls: tuple[Wall, ...]
    openings: tuple[Opening, ...] = ()
    rooms: tuple[Room, ...] = ()
    height: float = DEFAULT_HEIGHT
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.walls:
            raise InvalidInputError("floor plan has no walls")
        if not (math.isfinite(self.height) and self.height > 0):
            raise InvalidInputError(f"floor plan height must be positive, got {self.height!r}")

    def walls_union(self):
        """All wall material, openings closed (the definition that rooms and faces come from)."""
        return self._walls_union

    @cached_property
    def _walls_union(self):
        """Made once: reading a plan, checking its units and deriving its scene all need it."""
        return shapely.union_all([w.footprint for w in self.walls])

    def to_geojson(self) -> dict[str, Any]:
        features = []
        for i, w in enumerate(self.walls):
            if w.centreline is not None and w.thickness is not None:
                geom, props = mapping(w.centreline), {"kind": "wall", "id": i, "thickness": w.thickness}
            else:
                geom, props = mapping(w.footprint), {"kind": "wall", "id": i}
            features.append({"type": "Feature", "geometry": geom, "properties": props})
        for i, o in enumerate(self.openings):
            if o.line is not None and o.depth is not None:
                geom, props = mapping(o.line), {"kind": "opening", "id": i, "thickness": o.depth}
            else:
                geom, props = mapping(o.region), {"kind": "opening", "id": i}
            features.append({"type": "Feature", "geometry": geom, "properties": props})
        for i, r in enumerate(self.rooms):
            props = {"kind": "room", "id": i}
            if r.label is not None:
                props["label"] = r.label
            features.append({"type": "Feature", "geometry": mapping(r.polygon), "properties": props})
        meta = {"height": self.height, **self.meta}
        return {"type": "FeatureCollection", META_KEY: meta, "features": _plain(features)}

    @classmethod
    def from_geojson(cls, data: Any) -> "Floorplan":
        if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
            raise InvalidInputError("a floor plan must be a GeoJSON FeatureCollection")
        features = data.get("features")
        if not isinstance(features, list):
            raise InvalidInputError("FeatureCollection has no 'features' list")
        meta = data.get(META_KEY, {})
        if not isinstance(meta, dict):
            raise InvalidInputError(f"'{META_KEY}' must be an object")
        meta = dict(meta)
        height = _positive(meta.pop("height", DEFAULT_HEIGHT), "plan height")
        parsed = [(i, part) for i, f in enumerate(features) for part in _parse_feature(f, i)]
        if not any(isinstance(p, Wall) for _, p in parsed):
            raise InvalidInputError("floor plan has no wall features")
        before = _positions([meta.get("origin", [0.0, 0.0])], f"'{META_KEY}' origin", 1)[0]
        parsed, moved = _moved_near(parsed, before)
        if moved is not None:
            meta["origin"] = list(moved)
        walls = [p for _, p in parsed if isinstance(p, Wall)]
        drawn = [w.thickness for w in walls if w.thickness is not None]
        depth = max(drawn) if drawn else DEFAULT_OPENING_DEPTH
        openings = [(i, _opening(p, depth)) for i, p in parsed if isinstance(p, _DrawnOpening)]
        rooms = [(i, p) for i, p in parsed if isinstance(p, Room)]
        plan = cls(tuple(walls), tuple(o for _, o in openings), tuple(r for _, r in rooms), height, meta)
        _warn_dropped(plan, openings, rooms)
        return plan

    def wall_thickness(self) -> float:
        """Median thickness (m) of the wall features: drawn, or twice area over perimeter of a footprint."""
        return statistics.median(
            w.thickness if w.thickness is not None else 2.0 * w.footprint.area / w.footprint.length for w in self.walls
        )

    def extent(self) -> float:
        """The larger side (m) of the walls' bounding box."""
        minx, miny, maxx, maxy = self.walls_union().bounds
        return max(maxx - minx, maxy - miny)


def _moved_near(parsed: list, origin: tuple[float, float]) -> tuple[list, tuple | None]:
    """The parsed ``(feature number, part)`` of a plan drawn in a projected CRS (UTM, a national grid) moved near
    the origin, with a warning, and the file origin's new place (None if not moved; ``origin``: where the file
    says its own origin lies). An axis is moved when the walls' whole range lies beyond ``MAX_COORDINATE``, to
    the walls' least coordinate rounded down to ``ORIGIN_STEP``; a part still beyond it after that is refused."""
    low, high = shapely.total_bounds([p.footprint for _, p in parsed if isinstance(p, Wall)]).reshape(2, 2)
    far = (low > MAX_COORDINATE) | (high < -MAX_COORDINATE)
    shift = np.where(far, np.floor(low / ORIGIN_STEP) * ORIGIN_STEP, 0.0)
    if far.any():
        parsed = [(i, _translated(p, -shift[0], -shift[1])) for i, p in parsed]
    for i, part in parsed:
        bounds = shapely.total_bounds(list(_geometries(part).values()))
        if np.abs(bounds).max() > MAX_COORDINATE:
            frame = "the plan's walls" if far.any() else "the file's origin"
            raise InvalidInputError(
                f"feature {i} reaches beyond {MAX_COORDINATE / 1000:g} km of {frame}: absurd in metres (a plan in "
                "another unit needs --units)"
            )
    if not far.any():
        return parsed, None
    moved = (origin[0] + float(shift[0]), origin[1] + float(shift[1]))
    warnings.warn(
        FloorplanWarning(
            f"the plan lies {math.hypot(*shift) / 1000:.0f} km from its file's origin (a projected CRS?): read in a "
            f"frame whose origin is at ({moved[0]:.0f}, {moved[1]:.0f}), kept as its meta 'origin'; planes, rooms "
            "and walls come out in that frame"
        ),
        stacklevel=3,
    )
    return parsed, moved


def _geometries(part) -> dict[str, shapely.Geometry]:
    """The shapely geometries of a parsed wall, opening or room, by field."""
    return {f.name: v for f in fields(part) if isinstance(v := getattr(part, f.name), shapely.Geometry)}


def _translated(part, dx: float, dy: float):
    """A parsed wall, opening or room with every geometry moved by ``(dx, dy)``."""
    return replace(part, **{k: shapely.affinity.translate(v, dx, dy) for k, v in _geometries(part).items()})


def _warn_dropped(plan: Floorplan, openings: list[tuple[int, Opening]], rooms: list[tuple[int, Room]]) -> None:
    """Warn (``FloorplanWarning``, with the feature numbers) of openings that cut no wall and of rooms that lie
    in no space the walls enclose: both change nothing, which a user should hear of. ``openings`` and ``rooms``
    are ``(feature number, part)``: a multi-part feature is named once."""
    from f3dsg.floorplan.ground_truth import free_space  # derived from this module's plans

    walls = plan.walls_union()
    idle = sorted({i for i, o in openings if not o.region.intersects(walls)})
    if idle:
        warnings.warn(
            FloorplanWarning(f"openings that touch no wall open nothing: features {_listed(idle)}"), stacklevel=3
        )
    enclosed = shapely.union_all(free_space(walls)[0]) if rooms else None
    stray = sorted({i for i, r in rooms if r.polygon.intersection(enclosed).area <= 0.0})
    if stray:
        warnings.warn(
            FloorplanWarning(f"rooms in no space that the walls enclose name no room: features {_listed(stray)}"),
            stacklevel=3,
        )


def _listed(indices: list[int], most: int = 20) -> str:
    shown = ", ".join(map(str, indices[:most]))
    return shown + (f" and {len(indices) - most} more" if len(indices) > most else "")


def check_metres(plan: Floorplan) -> None:
    """Refuse a plan whose size or wall thickness is implausible in metres, naming the unit it looks like."""
    extent, thickness = plan.extent(), plan.wall_thickness()
    if _plausible(extent, thickness):
        return
    raise InvalidInputError(
        f"the plan is {extent:.3g} units across with walls {thickness:.3g} thick, implausible in metres (a building "
        f"is {PLAUSIBLE_EXTENT[0]:g} m to {PLAUSIBLE_EXTENT[1] / 1000:g} km across, "
        f"its walls {PLAUSIBLE_THICKNESS[0] * 100:g} cm "
        f"to {PLAUSIBLE_THICKNESS[1]:g} m thick): {_unit_guess(plan, extent, thickness)}"
    )


def _plausible(extent: float, thickness: float) -> bool:
    return (
        PLAUSIBLE_EXTENT[0] <= extent <= PLAUSIBLE_EXTENT[1]
        and PLAUSIBLE_THICKNESS[0] <= thickness <= PLAUSIBLE_THICKNESS[1]
    )


def _unit_guess(plan: Floorplan, extent: float, thickness: float) -> str:
    minx, miny, maxx, maxy = plan.walls_union().bounds
    if extent < PLAUSIBLE_EXTENT[0] and max(abs(minx), abs(maxx)) <= 180 and max(abs(miny), abs(maxy)) <= 90:
        return "it looks like longitude and latitude in degrees; project it to metres first"
    fits = plausible_units(lambda metres: _plausible(extent * metres, thickness * metres), thickness, TYPICAL_THICKNESS)
    if not fits:
        return "no unit that f3dsg knows makes it plausible; give --units METRES_PER_UNIT"
    return f"it looks like {fits[0]}; give --units {fits[0]} (or --units METRES_PER_UNIT)"


def _plain(value: Any) -> Any:
    """GeoJSON from shapely's ``mapping`` has tuples; JSON wants lists."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _positive(value: Any, what: str) -> float:
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > MAX_COORDINATE:
        raise InvalidInputError(f"{what} is absurdly large: {value!r}")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise InvalidInputError(f"{what} must be a positive number, got {value!r}")
    if value > MAX_COORDINATE:
        raise InvalidInputError(f"{what} is absurdly large: {value!r}")
    return float(value)


def _positions(coords: Any, what: str, minimum: int) -> list[tuple[float, float]]:
    if not isinstance(coords, list) or len(coords) < minimum:
        raise InvalidInputError(f"{what} needs at least {minimum} positions")
    out = []
    for c in coords:
        if (
            not isinstance(c, list)
            or len(c) < 2
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in c[:2])
        ):
            raise InvalidInputError(f"{what} has a position that is not [x, y]: {c!r}")
        try:
            x, y = float(c[0]), float(c[1])
        except OverflowError:
            raise InvalidInputError(f"{what} has an absurd coordinate {c!r}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InvalidInputError(f"{what} has a non-finite position {c!r}")
        if max(abs(x), abs(y)) > MAX_PLAN_COORDINATE:
            raise InvalidInputError(f"{what} has an absurd coordinate {c!r} (> {MAX_PLAN_COORDINATE:g} m)")
        out.append((x, y))
    return out


NEGLIGIBLE_AREA_SHARE = 1e-3
"""The most area, as a share of the largest piece, that mending a self-touching polygon may drop."""


def _polygon(geometry: dict, what: str) -> Polygon:
    rings = geometry.get("coordinates")
    if not isinstance(rings, list) or not rings:
        raise InvalidInputError(f"{what}: Polygon has no rings")
    parsed = []
    for k, ring in enumerate(rings):
        points = _positions(ring, f"{what} ring {k}", 4)
        if points[0] != points[-1]:
            raise InvalidInputError(f"{what}: polygon ring {k} is not closed (first and last positions differ)")
        parsed.append(points)
    polygon = Polygon(parsed[0], parsed[1:])
    if polygon.area <= 0.0:
        if not polygon.is_valid:  # a bow tie's two lobes cancel: its trouble is the crossing, not the area
            raise InvalidInputError(
                f"{what}: polygon is invalid (self-intersecting: {shapely.is_valid_reason(polygon)})"
            )
        raise InvalidInputError(f"{what}: polygon has zero area")
    if not polygon.is_valid:
        parts = shapely.get_parts(shapely.make_valid(polygon))
        while any(part.geom_type in ("MultiPolygon", "GeometryCollection") for part in parts):
            parts = shapely.get_parts(parts)
        pieces = [part for part in parts if isinstance(part, Polygon)]
        largest = max(pieces, key=lambda g: g.area, default=None)
        lost = sum(g.area for g in pieces) - (largest.area if largest is not None else 0.0)
        # a drawing's sliver (a ring that touches itself) is mended; a real crossing would lose part of the shape
        if largest is None or lost > NEGLIGIBLE_AREA_SHARE * largest.area:
            raise InvalidInputError(
                f"{what}: polygon is invalid (self-intersecting: {shapely.is_valid_reason(polygon)})"
            )
        polygon = largest
    return polygon


def _line(geometry: dict, what: str) -> LineString:
    line = LineString(_positions(geometry.get("coordinates"), what, 2))
    if line.length <= 0.0:
        raise InvalidInputError(f"{what}: line has zero length")
    return line


MULTI_PARTS = {"MultiPolygon": "Polygon", "MultiLineString": "LineString"}
"""Multi-part geometries, read as one feature per part (GIS and CAD exports draw a wall's pieces as one)."""
FEATURE_GEOMETRIES = {"wall": ("Polygon", "LineString"), "opening": ("Polygon", "LineString"), "room": ("Polygon",)}
"""The geometry types each kind of feature may be drawn as (or their Multi* forms)."""


def _parse_feature(feature: Any, index: int) -> list:
    """The walls, drawn openings or rooms of one feature: one, or one per part of a Multi* geometry (its kind,
    thickness and label checked once, for the whole feature)."""
    what = f"feature {index}"
    if not isinstance(feature, dict) or feature.get("type") != "Feature":
        raise InvalidInputError(f"{what} is not a GeoJSON Feature")
    props = feature.get("properties") or {}
    if not isinstance(props, dict):
        raise InvalidInputError(f"{what}: 'properties' must be an object")
    if "id" in props:
        what = f"feature {index} (id {props['id']!r})"
    kind = props.get("kind")
    if not (isinstance(kind, str) and kind in FEATURE_GEOMETRIES):
        raise InvalidInputError(f"{what}: properties.kind must be 'wall', 'opening' or 'room', got {kind!r}")
    geometry = feature.get("geometry")
    if not isinstance(geometry, dict):
        raise InvalidInputError(f"{what} has no geometry")
    drawn = geometry.get("type")
    single = MULTI_PARTS.get(drawn, drawn) if isinstance(drawn, str) else drawn
    if single not in FEATURE_GEOMETRIES[kind]:
        allowed = " or ".join(f"(Multi){t}" for t in FEATURE_GEOMETRIES[kind])
        raise InvalidInputError(f"{what}: a {kind} must be a {allowed}, got {drawn!r}")
    thickness = _positive(props["thickness"], f"{what} thickness") if "thickness" in props else None
    label = props.get("label")
    if kind == "room" and label is not None and not isinstance(label, str):
        raise InvalidInputError(f"{what}: room label must be a string")
    if kind == "wall" and single == "LineString" and thickness is None:
        raise InvalidInputError(f"{what}: a LineString wall needs properties.thickness")
    if single == drawn:
        return [_parsed_part(kind, single, geometry, what, thickness, label)]
    parts = geometry.get("coordinates")
    if not isinstance(parts, list) or not parts:
        raise InvalidInputError(f"{what}: {drawn} has no parts")
    return [
        _parsed_part(kind, single, {"coordinates": part}, f"{what} part {k}", thickness, label)
        for k, part in enumerate(parts)
    ]


def _parsed_part(kind: str, gtype: str, geometry: dict, what: str, thickness: float | None, label: str | None):
    """One part of a feature whose kind and geometry type ``_parse_feature`` has checked."""
    shape = _polygon(geometry, what) if gtype == "Polygon" else _line(geometry, what)
    if kind == "wall":
        return Wall(shape) if gtype == "Polygon" else Wall(wall_footprint(shape, thickness), shape, thickness)
    if kind == "opening":
        return _DrawnOpening(shape, thickness)
    return Room(shape, label)


@dataclass(frozen=True)
class _DrawnOpening:
    """An opening feature as read, before its depth is known (it may come from the walls)."""

    geometry: Polygon | LineString
    depth: float | None


def _opening(drawn: _DrawnOpening, default_depth: float) -> Opening:
    """An opening from its drawing: a line cuts ``default_depth`` of wall unless it says; a polygon (of positive
    area, as read) is as wide as the long side of its smallest rectangle."""
    geometry = drawn.geometry
    if isinstance(geometry, LineString):
        return Opening.on_centreline(geometry, drawn.depth or default_depth)
    rect = geometry.minimum_rotated_rectangle.exterior.coords
    return Opening(geometry, max(math.dist(rect[i], rect[i + 1]) for i in range(2)))


def read_floorplan(path: str | Path, scale: float | None = None) -> Floorplan:
    """A GeoJSON plan; ``scale`` (metres per unit of the file) converts it, else it must look like metres."""
    data = read_json(path)
    try:
        if scale is None:
            plan = Floorplan.from_geojson(data)
            check_metres(plan)
            return plan
        return Floorplan.from_geojson(_scaled(data, _positive(scale, "scale")))
    except InvalidInputError as err:
        raise InvalidInputError(f"{path}: {err}") from None


def _scaled(data: Any, scale: float) -> Any:
    """GeoJSON data with every length (positions, thicknesses, the plan height and origin) times ``scale``; what is not
    a number is left as it is, for the parser to refuse by name."""
    if not isinstance(data, dict) or not isinstance(data.get("features"), list):
        return data
    out = dict(data)
    if isinstance(data.get(META_KEY), dict):
        lengths = {k: _times(v, scale) for k, v in data[META_KEY].items() if k in ("height", "origin")}
        out[META_KEY] = {**data[META_KEY], **lengths}
    out["features"] = [_scaled_feature(f, scale) for f in data["features"]]
    return out


def _scaled_feature(feature: Any, scale: float) -> Any:
    if not isinstance(feature, dict):
        return feature
    out = dict(feature)
    if isinstance(feature.get("geometry"), dict) and "coordinates" in feature["geometry"]:
        out["geometry"] = {**feature["geometry"], "coordinates": _times(feature["geometry"]["coordinates"], scale)}
    if isinstance(feature.get("properties"), dict) and "thickness" in feature["properties"]:
        out["properties"] = {**feature["properties"], "thickness": _times(feature["properties"]["thickness"], scale)}
    return out


def _times(value: Any, scale: float) -> Any:
    if isinstance(value, list):
        return [_times(v, scale) for v in value]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            return value * scale
        except OverflowError:  # past float's range: the parser calls it absurd
            return value
    return value


def write_floorplan(plan: Floorplan, path: str | Path) -> None:
    write_json(plan.to_geojson(), path)

"""What real floors hold beyond rooms and corridors, carved into a synthetic plan: closets, shafts, columns
and partitions (docs/method.md §2).

A closet is a small room cut from a corner of a room's layout polygon, so that it gets a door like any
room. Shafts (solid corners), free-standing columns and partitions (a thin wall from a face into the room:
a railing, a half-height divider) are wall material carved out of a room's free space after its doors are
placed. Each is drawn per room with its probability in `GeneratorConfig`; one that does not fit (too close
to a door, leaving too little of the room, or the room in pieces) is not placed. No draw is made for a
fixture whose probability is zero, so that plans without fixtures keep their bytes.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.polygon import orient

CLOSET = "closet"
RIGHT_CORNER = math.radians(10.0)
"""A closet sits in a corner within this of a right angle."""
SHAFT_CORNER = (math.radians(60.0), math.radians(120.0))
"""Interior angles of the corners a shaft may fill."""
CORNER_REST = 0.8
"""Least length (m) of a corner's edges left beside a shaft."""
COLUMN_CLEARANCE = 0.8
"""Least distance (m) from a column to the room's boundary, so that a robot passes around it."""
PARTITION_THICKNESS = (0.05, 0.12)
PARTITION_REACH = 0.5
"""Largest share of the room's depth (along the partition) that a partition crosses."""
PARTITION_FACE = 2.5
"""Least length (m) of the face a partition stands on."""
DOOR_KEEP_OUT = 0.3
"""Least distance (m) from a carved fixture to any door."""
SEAM = 1e-6
"""How far (m) a fixture is grown before it is cut out, so that no zero-width gap parts it from the walls it
touches."""
KEPT_AREA = 0.5
"""Least share of a room's free space left after a fixture."""
PASSAGE = 0.35
"""Half the narrowest passage (m) a fixture may leave: a robot with 0.3 m clearance still reaches all of a
room that it reached before."""
COLUMN_TRIES = 10


def _convex_corners(polygon: Polygon) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float, float, float]]:
    """Each convex corner of the exterior: ``(vertex, u1, u2, |edge 1|, |edge 2|, interior angle)``,
    the unit vectors ``u1`` and ``u2`` along the two edges away from the vertex."""
    ring = np.asarray(orient(polygon, sign=1.0).exterior.coords)[:-1]
    corners = []
    for i, vertex in enumerate(ring):
        ahead, behind = ring[(i + 1) % len(ring)] - vertex, ring[i - 1] - vertex
        len1, len2 = float(np.linalg.norm(ahead)), float(np.linalg.norm(behind))
        if len1 == 0.0 or len2 == 0.0:
            continue
        u1, u2 = ahead / len1, behind / len2
        if u1[0] * u2[1] - u1[1] * u2[0] <= 0.0:
            continue
        corners.append((vertex, u1, u2, len1, len2, math.acos(float(np.clip(u1 @ u2, -1.0, 1.0)))))
    return corners


def _corner_piece(vertex: np.ndarray, u1: np.ndarray, u2: np.ndarray, a: float, b: float) -> Polygon:
    """The parallelogram of sides ``a`` along ``u1`` and ``b`` along ``u2`` in a corner."""
    return Polygon([vertex, vertex + a * u1, vertex + a * u1 + b * u2, vertex + b * u2])


def _pieces(polygon: Polygon, half_width: float) -> int:
    """Pieces of a polygon that passages of at least twice ``half_width`` connect."""
    inner = polygon.buffer(-half_width)
    return len(getattr(inner, "geoms", [inner])) if not inner.is_empty else 0


def _clean_cut(polygon: Polygon, piece: Polygon, rest, half_width: float, least_area: float) -> bool:
    """Whether ``rest`` is the polygon less the whole piece (the piece lies inside, which it may not at a corner
    next to a reflex one, and the overlay cut it, which GEOS may not along edges a turn left a hair off line), is
    one polygon with as few pieces connected at ``half_width`` as the polygon, and keeps ``least_area``."""
    return (
        abs(polygon.area - piece.area - rest.area) <= SEAM * polygon.length
        and isinstance(rest, Polygon)
        and rest.is_valid
        and _pieces(rest, half_width) <= _pieces(polygon, half_width)
        and rest.area >= least_area
    )


def _carved(cell: Polygon, solid: Polygon) -> Polygon | None:
    """The free space left after a solid fixture, or None when it falls apart, loses a passage, or too
    little is left."""
    grown = solid.buffer(SEAM, join_style="mitre")
    rest = cell.difference(grown)
    return rest if _clean_cut(cell, grown.intersection(cell), rest, PASSAGE, KEPT_AREA * cell.area) else None


def _random_corner(rng: np.random.Generator, polygon: Polygon, takes: Callable[[float], bool]):
    """One of the polygon's convex corners whose interior angle ``takes`` accepts (``_convex_corners``' tuple),
    drawn uniformly, or None where there is none."""
    corners = [c for c in _convex_corners(polygon) if takes(c[5])]
    return corners[rng.integers(len(corners))] if corners else None


def corner_closet(
    rng: np.random.Generator, config, polygon: Polygon, door_span: float
) -> tuple[Polygon, Polygon] | None:
    """A closet in a right-angled corner of a room polygon and what is left of the room, or None where none
    fits.

    One side reaches ``door_span`` (the shortest shared piece that takes a door) so that the closet can be
    linked; the room keeps at least that much of both corner edges for its own doors, and every passage
    that its walls leave a robot.
    """
    corner = _random_corner(rng, polygon, lambda angle: abs(angle - 0.5 * math.pi) < RIGHT_CORNER)
    if corner is None:
        return None
    vertex, u1, u2, len1, len2, _ = corner
    a = rng.uniform(door_span + 0.05, door_span + 0.6)
    b = rng.uniform(*config.closet_depth)
    if len1 < a + door_span or len2 < b + door_span:
        return None
    closet = _corner_piece(vertex, u1, u2, a, b)
    rest = polygon.difference(closet)
    passage = 0.5 * config.wall_thickness[1] + PASSAGE
    return (closet, rest) if _clean_cut(polygon, closet, rest, passage, 2.0 * closet.area) else None


def _shaft(rng: np.random.Generator, config, cell: Polygon) -> Polygon | None:
    corner = _random_corner(rng, cell, lambda angle: SHAFT_CORNER[0] <= angle <= SHAFT_CORNER[1])
    if corner is None:
        return None
    vertex, u1, u2, len1, len2, _ = corner
    a, b = rng.uniform(*config.shaft_size, 2)
    if len1 < a + CORNER_REST or len2 < b + CORNER_REST:
        return None
    return _corner_piece(vertex, u1, u2, a, b)


def _column(rng: np.random.Generator, config, cell: Polygon) -> Polygon | None:
    """A square column turned to the room's longest face, clear of the boundary."""
    side = rng.uniform(*config.column_size)
    room = cell.buffer(-(COLUMN_CLEARANCE + side / math.sqrt(2.0)))
    if room.is_empty:
        return None
    edges = np.diff(np.asarray(cell.exterior.coords), axis=0)
    longest = edges[np.argmax(np.linalg.norm(edges, axis=1))]
    minx, miny, maxx, maxy = room.bounds
    for _ in range(COLUMN_TRIES):
        centre = Point(rng.uniform(minx, maxx), rng.uniform(miny, maxy))
        if room.contains(centre):
            square = shapely.box(-0.5 * side, -0.5 * side, 0.5 * side, 0.5 * side)
            turned = affinity.rotate(square, math.atan2(longest[1], longest[0]), use_radians=True)
            return affinity.translate(turned, centre.x, centre.y)
    return None


def _partition(rng: np.random.Generator, config, cell: Polygon) -> Polygon | None:
    """A thin wall standing on a long face, reaching at most ``PARTITION_REACH`` of the way across."""
    ring = np.asarray(orient(cell, sign=1.0).exterior.coords)
    starts, ends = ring[:-1], ring[1:]
    long = np.flatnonzero(np.linalg.norm(ends - starts, axis=1) >= PARTITION_FACE)
    if len(long) == 0:
        return None
    k = long[rng.integers(len(long))]
    along = (ends[k] - starts[k]) / np.linalg.norm(ends[k] - starts[k])
    inward = np.array([-along[1], along[0]])
    foot = starts[k] + rng.uniform(0.3, 0.7) * (ends[k] - starts[k])
    length, thickness = rng.uniform(*config.partition_length), rng.uniform(*PARTITION_THICKNESS)
    ray = LineString([foot + 0.01 * inward, foot + 1e3 * inward]).intersection(cell.boundary)
    if ray.is_empty:
        return None
    depth = Point(foot).distance(ray) + 0.01
    length = min(length, PARTITION_REACH * depth)
    if length < 2.0 * config.partition_length[0] / 3.0:
        return None
    base, side = foot - 0.01 * inward, 0.5 * thickness * along
    tip = foot + length * inward
    return Polygon([base - side, base + side, tip + side, tip - side])


FIXTURES = (("shaft_probability", _shaft), ("partition_probability", _partition), ("column_probability", _column))


def carve_fixtures(rng: np.random.Generator, config, cells: list[Polygon], rooms: list[bool], doors) -> list[Polygon]:
    """The rooms' free space with shafts, partitions and columns carved out (``rooms[i]``: whether cell i
    may hold them; corridors do not), each clear of every door by ``DOOR_KEEP_OUT``."""
    drawn = [(getattr(config, name), carve) for name, carve in FIXTURES if getattr(config, name) > 0.0]
    if not drawn:
        return cells
    keep_out = shapely.union_all([d.region for d in doors]).buffer(DOOR_KEEP_OUT) if doors else Polygon()
    out = []
    for cell, may_hold in zip(cells, rooms):
        for probability, carve in drawn if may_hold else ():
            if rng.random() >= probability:
                continue
            solid = carve(rng, config, cell)
            if solid is not None and not solid.intersects(keep_out):
                cell = _carved(cell, solid) or cell
        out.append(cell)
    return out

"""Synthetic floor plans of the reference environments (docs/method.md §2).

A *layout* is a set of room polygons drawn on the wall centrelines that exactly partition a footprint
(neighbours share edges, with identical coordinates wherever the construction allows). Every layout becomes
a `Floorplan` the same way: a room's free space is its polygon shrunk by half its own wall offset; the wall
material is the footprint grown by half the exterior offset, minus all free space, which gives sharp corners
at any angle and makes a wall between rooms A and B (t_A + t_B) / 2 thick; doors are cut into the shared
centreline pieces along a random spanning tree of the rooms, so that every room reaches every other.

Each environment is reproducible from its name alone (its seed is the CRC-32 of the name); ``seed=`` gives
fresh variants of the same kind. Every random draw comes from one `numpy.random.Generator`.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import asdict, dataclass
from functools import partial
from typing import Any, Callable

import networkx as nx
import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, Polygon

from f3dsg.errors import InvalidInputError, checked_seed
from f3dsg.floorplan.fixtures import CLOSET, carve_fixtures, corner_closet
from f3dsg.floorplan.ground_truth import MERGE_GAP, MIN_FACE_LENGTH, derive_scene, door_graph
from f3dsg.floorplan.model import DEFAULT_HEIGHT, Floorplan, Opening, Room, Wall, opening_region
from f3dsg.geometry import MAX_WALL_THICKNESS

Range = tuple[float, float]
Box = tuple[float, float, float, float]
"""An axis-aligned rectangle ``(x0, y0, x1, y1)``."""

CORRIDOR = "corridor"
ROOM = "room"
MAX_ROOMS = 5000
"""Largest target room count accepted; a bigger one is a typo, not a building."""
ASPECT = (1.0, 1.6)
"""Width over height of a generated footprint."""
LAYOUT_ATTEMPTS = 20
"""Layouts drawn before giving up on linking all rooms by doors (one is almost always enough)."""

DOOR_CLEARANCE = 0.15
"""Least distance (m), beyond the thickest wall, from a door to the end of its shared wall piece."""
DOOR_TRIES = 8
DOOR_REACH = 0.01
"""How far (m) a door region is grown to find the rooms it joins, as `door_graph` does."""
TOUCH_TOLERANCE = 1e-6
"""Two room edges closer than this (m) lie on one centreline."""

COMPOUND_BLOCKS = ("l-pair", "u-block", "t-block")
ALL_BLOCKS = ("rect", "l-pair", "u-block", "t-block", "tri")
BLOCK_ROOMS = {"rect": 1, "l-pair": 2, "u-block": 2, "t-block": 3, "tri": 2}
TRI_ASPECT = (0.8, 1.25)
"""Width over depth of a rectangle cut into two triangles, so that no angle is very acute."""

POLYOMINO_CELLS = (3, 6)
"""Cells per polyomino room (smaller leftovers join a neighbour)."""
POLYOMINO_MEAN_CELLS = 5.0
"""Mean polyomino room area over the squared mean cell side (measured on generated plans)."""
POLYOMINO_TRIES = 4
"""Regrowths of a polyomino room that came out as a rectangle before keeping it."""

MIN_CUT_ANGLE = math.radians(30.0)
AXIS_CLEARANCE = math.radians(10.0)
"""Angled cuts stay at least this far from the footprint's axes."""
MIN_PIECE_WIDTH = 2.0
"""Angled rooms are at least this thick (m) in every direction."""
MIN_PIECE_EDGE = 1.0
"""No side of an angled room is shorter (m), so each is a plane with room for a door."""
CUT_TRIES = 40
CUT_SPREAD = 0.7
"""Largest deviation (rad) of an angled cut from the perpendicular to the piece's long axis."""
BSP_MEAN_AREA_SHARE = 0.65
"""Mean area of an angled piece as a share of the largest one (measured on generated plans)."""

MIXED_SHARES = {"bands": 0.5, "polyomino": 0.2, "bsp": 0.3}
"""Share of the rooms of a `mixed` plan in each kind of sub-layout."""
MIXED_MIN_ROOMS = 3.0
"""Fewest rooms a sub-layout of a `mixed` plan is sized for, so that no patch is a sliver."""


RANGES = (
    "wall_thickness",
    "room_size",
    "corridor_width",
    "door_width",
    "wide_opening_width",
    "closet_depth",
    "shaft_size",
    "column_size",
    "partition_length",
)
PROBABILITIES = (
    "extra_door_probability",
    "wide_opening_probability",
    "closet_probability",
    "shaft_probability",
    "column_probability",
    "partition_probability",
)


@dataclass(frozen=True)
class GeneratorConfig:
    """Knobs of the generator: lengths in metres, ``(low, high)`` ranges drawn uniformly.

    ``room_size`` is the side of the rectangular cells rooms are built from: a whole room in a band of
    rectangles, one arm of an L, a polyomino cell; angled pieces stay between ``low²`` and ``high²`` m².
    ``wall_thickness`` is each room's own wall offset: a wall between two rooms is the mean of theirs, an
    exterior wall the mean of its room's and ``exterior_thickness``. Doors are narrower than the width at
    which an opening splits a face (``MERGE_GAP``), wide openings at least as wide. ``rooms`` is the
    target room count that sizes the footprint (the result is near it, not equal). The fixture
    probabilities (closets, shafts, columns, partitions: `f3dsg.floorplan.fixtures`) are per room.
    """

    wall_thickness: Range = (0.15, 0.15)
    exterior_thickness: float = 0.35
    room_size: Range = (3.0, 5.5)
    corridor_width: Range = (1.6, 2.4)
    door_width: Range = (0.8, 1.0)
    wide_opening_width: Range = (2.2, 3.0)
    extra_door_probability: float = 0.25
    wide_opening_probability: float = 0.0
    rooms: int = 20
    height: float = DEFAULT_HEIGHT
    closet_probability: float = 0.0
    closet_depth: Range = (1.0, 1.6)
    shaft_probability: float = 0.0
    shaft_size: Range = (0.5, 1.2)
    column_probability: float = 0.0
    column_size: Range = (0.3, 0.6)
    partition_probability: float = 0.0
    partition_length: Range = (1.0, 2.5)

    def __post_init__(self) -> None:
        for name in RANGES:
            object.__setattr__(self, name, _range(getattr(self, name), name))
        for name in ("exterior_thickness", "height"):
            object.__setattr__(self, name, _positive(getattr(self, name), name))
        for name in PROBABILITIES:
            value = _finite(getattr(self, name), name)
            if not 0.0 <= value <= 1.0:
                raise InvalidInputError(f"generator {name} must lie in [0, 1], got {value:g}")
            object.__setattr__(self, name, value)
        if isinstance(self.rooms, bool) or not isinstance(self.rooms, (int, np.integer)):
            raise InvalidInputError(f"generator rooms must be an integer, got {self.rooms!r}")
        if not 1 <= self.rooms <= MAX_ROOMS:
            raise InvalidInputError(f"generator rooms must lie in [1, {MAX_ROOMS}], got {self.rooms}")
        object.__setattr__(self, "rooms", int(self.rooms))
        if self.wall_thickness[1] >= MAX_WALL_THICKNESS:
            raise InvalidInputError(f"generator wall_thickness must stay below {MAX_WALL_THICKNESS:g} m")
        if not self.door_width[1] < MERGE_GAP <= self.wide_opening_width[0]:
            raise InvalidInputError(
                f"doors must be narrower than {MERGE_GAP:g} m and wide openings at least that wide, got "
                f"door_width {list(self.door_width)} and wide_opening_width {list(self.wide_opening_width)}"
            )
        if self.room_size[0] < self.door_width[1] + 2 * (DOOR_CLEARANCE + self.wall_thickness[1]):
            raise InvalidInputError(f"generator room_size {list(self.room_size)} leaves no room for a door")


def _finite(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidInputError(f"generator {name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise InvalidInputError(f"generator {name} is not finite: {value!r}")
    return float(value)


def _positive(value: Any, name: str) -> float:
    out = _finite(value, name)
    if out <= 0.0:
        raise InvalidInputError(f"generator {name} must be positive, got {out:g}")
    return out


def _range(value: Any, name: str) -> Range:
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise InvalidInputError(f"generator {name} must be a (low, high) pair, got {value!r}")
    low, high = (_positive(v, name) for v in value)
    if low > high:
        raise InvalidInputError(f"generator {name} has low > high: {list(value)}")
    return (low, high)


@dataclass(frozen=True)
class EnvironmentSpec:
    """A named reference environment: which layout, with which knobs, under which corruption profile."""

    name: str
    layout: str
    config: GeneratorConfig
    corruption: str
    description: str


@dataclass(frozen=True)
class LayoutRoom:
    """A room polygon drawn on the wall centrelines."""

    polygon: Polygon
    label: str = ROOM


@dataclass(frozen=True)
class Layout:
    """Room polygons that exactly partition a footprint."""

    rooms: tuple[LayoutRoom, ...]
    footprint: Polygon


# --------------------------------------------------------------------------------------- shared helpers


def _mean(values: Range) -> float:
    return 0.5 * (values[0] + values[1])


def _cuts(start: float, end: float, sizes) -> list[float]:
    """Positions that split ``[start, end]`` into pieces proportional to ``sizes``, ends exact."""
    sizes = np.asarray(sizes, dtype=float)
    positions = start + np.concatenate([[0.0], np.cumsum(sizes)]) * (end - start) / sizes.sum()
    positions[0], positions[-1] = start, end
    return positions.tolist()


def _span_sizes(rng: np.random.Generator, total: float, size: Range) -> np.ndarray:
    """Sizes of the pieces of a span, as many as fit best at the mean size, each drawn from ``size``."""
    return rng.uniform(*size, max(1, round(total / _mean(size))))


def _box_of_area(rng: np.random.Generator, area: float) -> Box:
    width = math.sqrt(area * rng.uniform(*ASPECT))
    return (0.0, 0.0, width, area / width)


def _cell_room(cells: list[Polygon], label: str = ROOM) -> LayoutRoom:
    """A room made of exact cell boxes, without the collinear vertices their union leaves."""
    return LayoutRoom(shapely.union_all(cells).simplify(0.0), label)


# ------------------------------------------------------------------------------------------------ blocks


def _rect_block(rng: np.random.Generator, block: Box, near_top: bool) -> list[LayoutRoom]:
    return [LayoutRoom(shapely.box(*block))]


def _tri_block(rng: np.random.Generator, block: Box, near_top: bool) -> list[LayoutRoom]:
    """A rectangle cut along one of its diagonals: two 3-plane rooms."""
    x0, y0, x1, y1 = block
    if rng.random() < 0.5:
        corners = [[(x0, y0), (x1, y0), (x1, y1)], [(x0, y0), (x1, y1), (x0, y1)]]
    else:
        corners = [[(x0, y0), (x1, y0), (x0, y1)], [(x1, y0), (x1, y1), (x0, y1)]]
    return [LayoutRoom(Polygon(c)) for c in corners]


def _block_grid(rng: np.random.Generator, block: Box, near_top: bool) -> dict[tuple[int, int], Polygon]:
    """The 2 × 3 cells of a compound block keyed ``(row, column)``, row 0 on the corridor side.

    Rows and columns are split at random; the columns are mirrored left-right at random.
    """
    x0, y0, x1, y1 = block
    xs = _cuts(x0, x1, rng.uniform(0.75, 1.25, 3))
    y_mid = y0 + (y1 - y0) * rng.uniform(0.4, 0.6)
    rows = [(y_mid, y1), (y0, y_mid)] if near_top else [(y0, y_mid), (y_mid, y1)]
    columns = list(zip(xs[:-1], xs[1:]))
    if rng.random() < 0.5:
        columns.reverse()
    return {
        (r, c): shapely.box(columns[c][0], rows[r][0], columns[c][1], rows[r][1]) for r in range(2) for c in range(3)
    }


def _l_pair_block(rng: np.random.Generator, block: Box, near_top: bool) -> list[LayoutRoom]:
    """Two L-trominoes tiling the block (two 6-plane rooms), both reaching the corridor."""
    grid = _block_grid(rng, block, near_top)
    shapes = [[(0, 0), (0, 1), (1, 0)], [(1, 1), (1, 2), (0, 2)]]
    if rng.random() < 0.5:
        shapes = [[(1 - r, c) for r, c in shape] for shape in shapes]
    return [_cell_room([grid[k] for k in shape]) for shape in shapes]


def _u_block(rng: np.random.Generator, block: Box, near_top: bool) -> list[LayoutRoom]:
    """A U open towards the corridor (8 planes) around a small rectangular room that closes it."""
    grid = _block_grid(rng, block, near_top)
    inner = (0, 1)
    return [_cell_room([cell for key, cell in grid.items() if key != inner]), _cell_room([grid[inner]])]


def _t_block(rng: np.random.Generator, block: Box, near_top: bool) -> list[LayoutRoom]:
    """A T along the corridor (8 planes) with two rectangular rooms in its far corners."""
    grid = _block_grid(rng, block, near_top)
    tee = [(0, 0), (0, 1), (0, 2), (1, 1)]
    return [_cell_room([grid[k] for k in tee]), _cell_room([grid[(1, 0)]]), _cell_room([grid[(1, 2)]])]


BLOCKS: dict[str, Callable[[np.random.Generator, Box, bool], list[LayoutRoom]]] = {
    "rect": _rect_block,
    "l-pair": _l_pair_block,
    "u-block": _u_block,
    "t-block": _t_block,
    "tri": _tri_block,
}


# ------------------------------------------------------------------------------------------------- bands


def _band_rows(kinds: tuple[str, ...]) -> int:
    """Cell rows in a room band: two where compound blocks (2 × 3 cells) may appear."""
    return 2 if any(k in COMPOUND_BLOCKS for k in kinds) else 1


def _natural_block_width(
    rng: np.random.Generator, config: GeneratorConfig, kind: str, depth: float, rows: int
) -> float:
    if kind == "tri":
        return depth * rng.uniform(*TRI_ASPECT)
    if kind == "rect":
        return rng.uniform(*config.room_size) * (1.0 + 0.5 * (rows - 1))
    return 3.0 * rng.uniform(*config.room_size)


def _mean_block_width(config: GeneratorConfig, kind: str, rows: int) -> float:
    m = _mean(config.room_size)
    return {"tri": rows * m * _mean(TRI_ASPECT), "rect": m * (1.0 + 0.5 * (rows - 1))}.get(kind, 3.0 * m)


def _unit_height(config: GeneratorConfig, kinds: tuple[str, ...]) -> float:
    """Mean height of one corridor unit: room band, corridor, room band."""
    return 2.0 * _band_rows(kinds) * _mean(config.room_size) + _mean(config.corridor_width)


def _bands_room_area(config: GeneratorConfig, kinds: tuple[str, ...]) -> float:
    """Expected footprint area per room of a bands layout, corridors included (sizes the footprint)."""
    rows = _band_rows(kinds)
    depth = rows * _mean(config.room_size)
    width = np.mean([_mean_block_width(config, k, rows) for k in kinds])
    rooms = np.mean([BLOCK_ROOMS[k] for k in kinds])
    return float(depth * width / rooms * _unit_height(config, kinds) / (2.0 * depth))


def _bands_height(rng: np.random.Generator, config: GeneratorConfig, kinds: tuple[str, ...], area: float) -> float:
    """Height of a footprint of about this area that holds a whole number of corridor units.

    Of the two unit counts around the wished height, the one whose width over height is nearer the
    wished aspect wins.
    """
    unit = _unit_height(config, kinds)
    aspect = rng.uniform(*ASPECT)
    units = math.sqrt(area / aspect) / unit
    counts = {max(1, math.floor(units)), max(1, math.ceil(units))}
    best = min(sorted(counts), key=lambda k: abs(math.log(area / (k * unit) ** 2 / aspect)))
    return best * unit


def _block_sequence(
    rng: np.random.Generator,
    config: GeneratorConfig,
    kinds: tuple[str, ...],
    pending: list[str],
    band: Box,
    rows: int,
) -> tuple[list[str], list[float]]:
    """Block kinds along a band and their natural widths, which fill it after scaling.

    Kinds are taken from ``pending`` (consumed) before random ones, so that a layout whose bands hold at
    least as many blocks as there are kinds has every kind.
    """
    x0, y0, x1, y1 = band
    sequence: list[str] = []
    widths: list[float] = []
    while sum(widths) < x1 - x0:
        kind = pending.pop(0) if pending else kinds[rng.integers(len(kinds))]
        sequence.append(kind)
        widths.append(_natural_block_width(rng, config, kind, y1 - y0, rows))
    if len(widths) > 1 and sum(widths) - (x1 - x0) > 0.5 * widths[-1]:
        sequence.pop()
        widths.pop()
    return sequence, widths


def _fill_band(
    rng: np.random.Generator,
    config: GeneratorConfig,
    kinds: tuple[str, ...],
    pending: list[str],
    band: Box,
    near_top: bool,
) -> list[LayoutRoom]:
    """Rooms of one band cut along x into blocks; ``near_top`` says the corridor lies above it."""
    x0, y0, x1, y1 = band
    sequence, widths = _block_sequence(rng, config, kinds, pending, band, _band_rows(kinds))
    xs = _cuts(x0, x1, widths)
    rooms: list[LayoutRoom] = []
    for kind, a, b in zip(sequence, xs[:-1], xs[1:]):
        rooms += BLOCKS[kind](rng, (a, y0, b, y1), near_top)
    return rooms


def _fill_bands(
    rng: np.random.Generator, config: GeneratorConfig, kinds: tuple[str, ...], box: Box
) -> list[LayoutRoom]:
    """Corridor units stacked in y (room band, corridor, room band), one corridor room for all.

    With several units a spine along the left end joins the corridors, as stairs or a hall would.
    """
    x0, y0, x1, y1 = box
    units = max(1, round((y1 - y0) / _unit_height(config, kinds)))
    corridors = rng.uniform(*config.corridor_width, units)
    depths = _band_rows(kinds) * rng.uniform(*config.room_size, 2 * units)
    depths *= (y1 - y0 - corridors.sum()) / depths.sum()
    ys = _cuts(y0, y1, np.column_stack([depths[0::2], corridors, depths[1::2]]).ravel())
    spine = rng.uniform(*config.corridor_width) if units > 1 else 0.0
    pending = [kinds[i] for i in rng.permutation(len(kinds))]
    rooms: list[LayoutRoom] = []
    corridor_parts = [shapely.box(x0, y0, x0 + spine, y1)] if spine else []
    for u in range(units):
        bottom, low, high, top = ys[3 * u : 3 * u + 4]
        rooms += _fill_band(rng, config, kinds, pending, (x0 + spine, bottom, x1, low), near_top=True)
        rooms += _fill_band(rng, config, kinds, pending, (x0 + spine, high, x1, top), near_top=False)
        corridor_parts.append(shapely.box(x0, low, x1, high))
    return rooms + [_cell_room(corridor_parts, CORRIDOR)]


def _bands_layout(rng: np.random.Generator, config: GeneratorConfig, kinds: tuple[str, ...]) -> Layout:
    area = config.rooms * _bands_room_area(config, kinds)
    height = _bands_height(rng, config, kinds, area)
    width = max(area / height, 2.0 * max(_mean_block_width(config, k, _band_rows(kinds)) for k in kinds))
    box = (0.0, 0.0, width, height)
    return Layout(tuple(_fill_bands(rng, config, kinds, box)), shapely.box(*box))


# --------------------------------------------------------------------------------------------- polyomino


def _neighbours(cell: tuple[int, int], shape: tuple[int, int]) -> list[tuple[int, int]]:
    i, j = cell
    out = [(i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)]
    return [(a, b) for a, b in out if 0 <= a < shape[0] and 0 <= b < shape[1]]


def _is_rectangle(region: list[tuple[int, int]]) -> bool:
    rows, cols = zip(*region)
    return (max(rows) - min(rows) + 1) * (max(cols) - min(cols) + 1) == len(region)


def _grow_region(rng: np.random.Generator, start: tuple[int, int], owner: np.ndarray) -> list[tuple[int, int]]:
    """Free cells grown from ``start`` to a random size, regrown a few times if it came out rectangular."""
    target = rng.integers(POLYOMINO_CELLS[0], POLYOMINO_CELLS[1] + 1)
    for _ in range(POLYOMINO_TRIES):
        region = [start]
        while len(region) < target:
            frontier = sorted(
                {n for c in region for n in _neighbours(c, owner.shape) if owner[n] < 0 and n not in region}
            )
            if not frontier:
                break
            region.append(frontier[rng.integers(len(frontier))])
        if not _is_rectangle(region):
            break
    return region


def _absorb_small_regions(regions: list[list[tuple[int, int]]], owner: np.ndarray) -> list[list[tuple[int, int]]]:
    """Join regions too small to be a room to their smallest neighbour."""
    regions = [list(r) for r in regions]
    for index, region in enumerate(regions):
        if not region or len(region) >= POLYOMINO_CELLS[0]:
            continue
        around = {int(owner[n]) for c in region for n in _neighbours(c, owner.shape)} - {index}
        if not around:
            continue
        target = min(around, key=lambda k: (len(regions[k]), k))
        for cell in region:
            owner[cell] = target
        regions[target] += region
        regions[index] = []
    return [r for r in regions if r]


def _polyomino_regions(rng: np.random.Generator, shape: tuple[int, int]) -> list[list[tuple[int, int]]]:
    """A partition of a grid into connected regions of 3–6 cells, grown from random seeds."""
    owner = np.full(shape, -1)
    regions: list[list[tuple[int, int]]] = []
    for flat in rng.permutation(shape[0] * shape[1]):
        start = divmod(int(flat), shape[1])
        if owner[start] >= 0:
            continue
        region = _grow_region(rng, start, owner)
        for cell in region:
            owner[cell] = len(regions)
        regions.append(region)
    return _absorb_small_regions(regions, owner)


def _fill_polyomino(rng: np.random.Generator, config: GeneratorConfig, box: Box) -> list[LayoutRoom]:
    """Large rooms made of grid cells: mostly L, T, Z, U and plus shapes."""
    x0, y0, x1, y1 = box
    xs = _cuts(x0, x1, _span_sizes(rng, x1 - x0, config.room_size))
    ys = _cuts(y0, y1, _span_sizes(rng, y1 - y0, config.room_size))
    regions = _polyomino_regions(rng, (len(xs) - 1, len(ys) - 1))
    return [_cell_room([shapely.box(xs[i], ys[j], xs[i + 1], ys[j + 1]) for i, j in r]) for r in regions]


def _polyomino_room_area(config: GeneratorConfig) -> float:
    return POLYOMINO_MEAN_CELLS * _mean(config.room_size) ** 2


def _polyomino_layout(rng: np.random.Generator, config: GeneratorConfig) -> Layout:
    box = _box_of_area(rng, config.rooms * _polyomino_room_area(config))
    return Layout(tuple(_fill_polyomino(rng, config, box)), shapely.box(*box))


# ---------------------------------------------------------------------------------------- angled cuts


def _area(piece: np.ndarray) -> float:
    x, y = piece[:, 0], piece[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _long_axis(piece: np.ndarray) -> float:
    """Direction (rad) in which the piece's vertices spread most."""
    values, vectors = np.linalg.eigh(np.cov(piece.T))
    major = vectors[:, np.argmax(values)]
    return math.atan2(major[1], major[0])


def _split_convex(piece: np.ndarray, point: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The two halves of a counter-clockwise convex polygon cut by a line, sharing exact crossing points."""
    normal = np.array([-direction[1], direction[0]])
    signed = (piece - point) @ normal
    side = signed > 0
    n = len(piece)
    crossings = [i for i in range(n) if side[i] != side[(i + 1) % n]]
    if len(crossings) != 2:
        return None
    points = []
    for i in crossings:
        k = (i + 1) % n
        points.append(piece[i] + (piece[k] - piece[i]) * (signed[i] / (signed[i] - signed[k])))
    i, j = crossings
    first = np.array([points[0], *piece[i + 1 : j + 1], points[1]])
    second = np.array([points[1], *piece[j + 1 :], *piece[: i + 1], points[0]])
    return first, second


def _acceptable_piece(piece: np.ndarray, min_area: float) -> bool:
    """Large, thick and without short edges or acute corners: a room a robot can see whole."""
    edges = np.roll(piece, -1, axis=0) - piece
    lengths = np.linalg.norm(edges, axis=1)
    if _area(piece) < min_area or lengths.min() < MIN_PIECE_EDGE:
        return False
    units = edges / lengths[:, None]
    incoming = np.roll(units, 1, axis=0)
    corners = np.arccos(np.clip(-np.einsum("ij,ij->i", incoming, units), -1.0, 1.0))
    if corners.min() < MIN_CUT_ANGLE:
        return False
    rel = piece[None, :, :] - piece[:, None, :]
    depth = np.abs(units[:, None, 0] * rel[:, :, 1] - units[:, None, 1] * rel[:, :, 0]).max(axis=1)
    return bool(depth.min() >= MIN_PIECE_WIDTH)


def _angled_cut(rng: np.random.Generator, piece: np.ndarray, min_area: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Halves of a piece cut by a line through a random interior point, off the axes; None if none fits."""
    across = _long_axis(piece) + 0.5 * math.pi
    centre = piece.mean(axis=0)
    for _ in range(CUT_TRIES):
        angle = across + rng.uniform(-CUT_SPREAD, CUT_SPREAD)
        point = 0.5 * (centre + rng.dirichlet(np.ones(len(piece))) @ piece)
        off_axis = angle % (0.5 * math.pi)
        if not AXIS_CLEARANCE <= off_axis <= 0.5 * math.pi - AXIS_CLEARANCE:
            continue
        halves = _split_convex(piece, point, np.array([math.cos(angle), math.sin(angle)]))
        if halves is not None and all(_acceptable_piece(h, min_area) for h in halves):
            return halves
    return None


def _fill_bsp(rng: np.random.Generator, config: GeneratorConfig, box: Box) -> list[LayoutRoom]:
    """Convex rooms from recursive cuts at random angles, until each is at most ``high²`` m²."""
    low, high = config.room_size
    x0, y0, x1, y1 = box
    todo = [np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)]
    done = []
    while todo:
        piece = todo.pop()
        halves = _angled_cut(rng, piece, low**2) if _area(piece) > high**2 else None
        if halves is None:
            done.append(piece)
        else:
            todo.extend(halves)
    return [LayoutRoom(Polygon(p)) for p in done]


def _bsp_room_area(config: GeneratorConfig) -> float:
    return BSP_MEAN_AREA_SHARE * config.room_size[1] ** 2


def _bsp_layout(rng: np.random.Generator, config: GeneratorConfig) -> Layout:
    box = _box_of_area(rng, config.rooms * _bsp_room_area(config))
    return Layout(tuple(_fill_bsp(rng, config, box)), shapely.box(*box))


# ------------------------------------------------------------------------------------------------- mixed


def _rotated(layout: Layout, angle: float) -> Layout:
    """The layout turned about its centre; shared vertices stay identical (one transform for all)."""
    centre = layout.footprint.centroid

    def turn(geometry: Polygon) -> Polygon:
        return affinity.rotate(geometry, angle, origin=centre, use_radians=True)

    return Layout(tuple(LayoutRoom(turn(r.polygon), r.label) for r in layout.rooms), turn(layout.footprint))


def _mixed_layout(rng: np.random.Generator, config: GeneratorConfig) -> Layout:
    """Bands of every block kind beside a polyomino patch and an angled patch, turned by a random angle."""
    rooms = {part: max(share * config.rooms, MIXED_MIN_ROOMS) for part, share in MIXED_SHARES.items()}
    areas = {
        "bands": rooms["bands"] * _bands_room_area(config, ALL_BLOCKS),
        "polyomino": rooms["polyomino"] * _polyomino_room_area(config),
        "bsp": rooms["bsp"] * _bsp_room_area(config),
    }
    height = _bands_height(rng, config, ALL_BLOCKS, sum(areas.values()))
    split = areas["bands"] / height
    width = split + (areas["polyomino"] + areas["bsp"]) / height
    middle = height * areas["polyomino"] / (areas["polyomino"] + areas["bsp"])
    parts = (
        _fill_bands(rng, config, ALL_BLOCKS, (0.0, 0.0, split, height))
        + _fill_polyomino(rng, config, (split, 0.0, width, middle))
        + _fill_bsp(rng, config, (split, middle, width, height))
    )
    layout = Layout(tuple(parts), shapely.box(0.0, 0.0, width, height))
    return _rotated(layout, rng.uniform(0.0, 2.0 * math.pi))


LAYOUTS: dict[str, Callable[[np.random.Generator, GeneratorConfig], Layout]] = {
    "rect-bands": partial(_bands_layout, kinds=("rect",)),
    "l-pair-bands": partial(_bands_layout, kinds=("l-pair",)),
    "u-t-bands": partial(_bands_layout, kinds=("u-block", "t-block")),
    "tri-bands": partial(_bands_layout, kinds=("tri",)),
    "polyomino": _polyomino_layout,
    "bsp-angled": _bsp_layout,
    "mixed": _mixed_layout,
}


# ----------------------------------------------------------------------------------- layout → floor plan


def _polygon_edges(polygon: Polygon) -> np.ndarray:
    """All edges of a polygon's rings, ``(n, 2, 2)``."""
    rings = [np.asarray(r.coords) for r in (polygon.exterior, *polygon.interiors)]
    return np.concatenate([np.stack([c[:-1], c[1:]], axis=1) for c in rings])


def _shared_pieces(a: Polygon, b: Polygon) -> list[tuple[np.ndarray, np.ndarray]]:
    """Straight pieces of centreline two rooms share: where an edge of each lies on one line and they overlap."""
    edges_a, edges_b = _polygon_edges(a), _polygon_edges(b)
    start = edges_a[:, 0]
    length = np.linalg.norm(edges_a[:, 1] - start, axis=1)
    unit = (edges_a[:, 1] - start) / length[:, None]
    rel = edges_b[None, :, :, :] - start[:, None, None, :]
    along = np.einsum("nmkd,nd->nmk", rel, unit)
    across = unit[:, None, None, 0] * rel[..., 1] - unit[:, None, None, 1] * rel[..., 0]
    low = np.maximum(along.min(axis=2), 0.0)
    high = np.minimum(along.max(axis=2), length[:, None])
    shared = (np.abs(across) < TOUCH_TOLERANCE).all(axis=2) & (high - low > TOUCH_TOLERANCE)
    return [(start[i] + unit[i] * low[i, j], start[i] + unit[i] * high[i, j]) for i, j in np.argwhere(shared)]


def _contact_graph(rooms: tuple[LayoutRoom, ...], min_length: float) -> nx.Graph:
    """Rooms as nodes, linked where they share a straight piece of at least ``min_length`` (kept on the edge)."""
    polygons = [r.polygon for r in rooms]
    first, second = shapely.STRtree(polygons).query(polygons, predicate="dwithin", distance=TOUCH_TOLERANCE)
    graph = nx.Graph()
    graph.add_nodes_from(range(len(rooms)))
    for a, b in sorted(zip(first.tolist(), second.tolist())):
        if a >= b:
            continue
        pieces = [p for p in _shared_pieces(polygons[a], polygons[b]) if np.linalg.norm(p[1] - p[0]) >= min_length]
        if pieces:
            graph.add_edge(a, b, pieces=pieces)
    return graph


def _door(
    rng: np.random.Generator,
    config: GeneratorConfig,
    pieces: list[tuple[np.ndarray, np.ndarray]],
    pair: tuple[int, int],
    offsets: np.ndarray,
    cells: shapely.STRtree,
) -> Opening | None:
    """A door (or, at random, a wide opening) on one of the pieces two rooms share.

    Its region spans the thicker of the two rooms' offsets on both sides of the centreline, since the wall
    is off-centre when they differ. A wide opening keeps a plane-long face on both sides, so it splits the
    face; a door that would touch a third room (near an acute corner) is placed again.
    """
    wide = rng.random() < config.wide_opening_probability
    choices = [(config.wide_opening_width, MIN_FACE_LENGTH), (config.door_width, DOOR_CLEARANCE)]
    for widths, clearance in choices[0 if wide else 1 :]:
        margin = clearance + config.wall_thickness[1]
        width = rng.uniform(*widths)
        fitting = [(p, q) for p, q in pieces if np.linalg.norm(q - p) >= width + 2.0 * margin]
        for _ in range(DOOR_TRIES if fitting else 0):
            start, end = fitting[rng.integers(len(fitting))]
            length = float(np.linalg.norm(end - start))
            unit = (end - start) / length
            offset = rng.uniform(margin, length - margin - width)
            line = LineString([start + unit * offset, start + unit * (offset + width)])
            region = opening_region(line, float(max(offsets[pair[0]], offsets[pair[1]])))
            if set(cells.query(region.buffer(DOOR_REACH), predicate="intersects").tolist()) == set(pair):
                return Opening(region, width)
    return None


def _doors(
    rng: np.random.Generator,
    config: GeneratorConfig,
    rooms: tuple[LayoutRoom, ...],
    offsets: np.ndarray,
    cells: list[Polygon],
) -> list[Opening] | None:
    """Doors along a random spanning tree of the rooms (corridor links first), then extra ones at random.

    None when the rooms cannot all be linked, so that the caller draws another layout.
    """
    graph = _contact_graph(rooms, _door_span(config))
    if not nx.is_connected(graph):
        return None
    tree = shapely.STRtree(cells)
    edges = list(graph.edges)
    off_corridor = [CORRIDOR not in (rooms[a].label, rooms[b].label) for a, b in edges]
    priority = rng.random(len(edges)) + np.asarray(off_corridor, dtype=float)
    linked = nx.utils.UnionFind(range(len(rooms)))
    doors, spare = [], []
    for k in np.argsort(priority, kind="stable"):
        a, b = edges[k]
        if linked[a] == linked[b]:
            spare.append((a, b))
            continue
        door = _door(rng, config, graph.edges[a, b]["pieces"], (a, b), offsets, tree)
        if door is not None:
            doors.append(door)
            linked.union(a, b)
    if len({linked[i] for i in range(len(rooms))}) > 1:
        return None
    for a, b in spare:
        if rng.random() < config.extra_door_probability:
            door = _door(rng, config, graph.edges[a, b]["pieces"], (a, b), offsets, tree)
            if door is not None:
                doors.append(door)
    return doors


def _wall_material(footprint: Polygon, cells: list[Polygon], exterior: float) -> tuple[Wall, ...]:
    material = footprint.buffer(0.5 * exterior, join_style="mitre").difference(shapely.union_all(cells))
    return tuple(Wall(p) for p in getattr(material, "geoms", [material]))


def _door_span(config: GeneratorConfig) -> float:
    """Shortest piece of centreline two rooms must share to take a door."""
    return config.door_width[1] + 2.0 * (DOOR_CLEARANCE + config.wall_thickness[1])


def _with_closets(rng: np.random.Generator, config: GeneratorConfig, layout: Layout) -> Layout:
    """The layout with a closet cut from a corner of some rooms (``closet_probability`` each)."""
    if config.closet_probability == 0.0:
        return layout
    rooms, door_span = [], _door_span(config)
    for room in layout.rooms:
        cut = None
        if room.label == ROOM and rng.random() < config.closet_probability:
            cut = corner_closet(rng, config, room.polygon, door_span)
        if cut is None:
            rooms.append(room)
        else:
            closet, rest = cut
            rooms += [LayoutRoom(rest, room.label), LayoutRoom(closet, CLOSET)]
    return Layout(tuple(rooms), layout.footprint)


def layout_floorplan(
    layout: Layout, rng: np.random.Generator, config: GeneratorConfig, meta: dict[str, Any]
) -> Floorplan | None:
    """The floor plan of a layout, or None when its rooms cannot all be linked by doors.

    Door openings are stored as regions, not centreline segments: a segment is read back across the
    thickest wall of the file, and one polygon of wall material has the whole building's extent.
    """
    offsets = rng.uniform(*config.wall_thickness, len(layout.rooms))
    cells = [r.polygon.buffer(-0.5 * t, join_style="mitre") for r, t in zip(layout.rooms, offsets)]
    doors = _doors(rng, config, layout.rooms, offsets, cells)
    if doors is None:
        return None
    cells = carve_fixtures(rng, config, cells, [r.label != CORRIDOR for r in layout.rooms], doors)
    rooms = tuple(Room(r.polygon, r.label) for r in layout.rooms)
    walls = _wall_material(layout.footprint, cells, config.exterior_thickness)
    return Floorplan(walls, tuple(doors), rooms, config.height, dict(meta))


def _check_plan(plan: Floorplan, room_count: int, environment: str) -> None:
    """Raise when the plan's ground truth lost a room or a room cannot be reached: a generator bug."""
    scene = derive_scene(plan)
    found = len(scene.ground_truth.rooms)
    if found != room_count or scene.meta["sliver_cells"]:
        slivers = scene.meta["sliver_cells"]
        raise RuntimeError(f"{environment}: {room_count} rooms drawn but {found} derived ({slivers} slivers)")
    if not nx.is_connected(door_graph(plan, scene)):
        raise RuntimeError(f"{environment}: some rooms cannot be reached through doors")


def _config_meta(config: GeneratorConfig) -> dict[str, Any]:
    """The config as it reads back from JSON (lists, not tuples)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}


def generate_floorplan(environment: str, seed: int | None = None, config: GeneratorConfig | None = None) -> Floorplan:
    """A synthetic floor plan of a reference environment; the same name, seed and config give the same bytes.

    ``seed`` defaults to the CRC-32 of the name; ``config`` replaces the environment's own knobs.
    """
    if not isinstance(environment, str) or environment not in ENVIRONMENTS:
        raise InvalidInputError(f"unknown environment {environment!r}; valid: {', '.join(ENVIRONMENTS)}")
    seed = zlib.crc32(environment.encode("utf-8")) if seed is None else checked_seed(seed)
    spec = ENVIRONMENTS[environment]
    config = spec.config if config is None else config
    if not isinstance(config, GeneratorConfig):
        raise InvalidInputError(f"config must be a GeneratorConfig, got {type(config).__name__}")
    rng = np.random.default_rng(int(seed))
    meta = {
        "environment": environment,
        "seed": int(seed),
        "corruption": spec.corruption,
        "config": _config_meta(config),
    }
    for _ in range(LAYOUT_ATTEMPTS):
        layout = _with_closets(rng, config, LAYOUTS[spec.layout](rng, config))
        plan = layout_floorplan(layout, rng, config, meta)
        if plan is not None:
            _check_plan(plan, len(layout.rooms), environment)
            return plan
    raise InvalidInputError(
        f"{environment}: no layout in {LAYOUT_ATTEMPTS} draws could link all rooms by doors "
        f"(seed {seed}; another seed or config may)"
    )


ENVIRONMENTS: dict[str, EnvironmentSpec] = {
    spec.name: spec
    for spec in (
        EnvironmentSpec(
            "rect",
            "rect-bands",
            GeneratorConfig(room_size=(3.0, 5.5), rooms=20),
            "frontend",
            "rectangular rooms (4 planes) along straight corridors",
        ),
        EnvironmentSpec(
            "l-shaped",
            "l-pair-bands",
            GeneratorConfig(room_size=(2.4, 3.6), rooms=20),
            "frontend",
            "pairs of L-shaped rooms (6 planes) interlocked along corridors",
        ),
        EnvironmentSpec(
            "eight-plane",
            "u-t-bands",
            GeneratorConfig(room_size=(2.4, 3.6), rooms=20),
            "frontend",
            "U- and T-shaped rooms (8 planes) with small rectangular rooms in their notches",
        ),
        EnvironmentSpec(
            "triangular",
            "tri-bands",
            GeneratorConfig(room_size=(3.5, 5.5), rooms=24),
            "frontend",
            "rectangles cut along a diagonal into triangular rooms (3 planes)",
        ),
        EnvironmentSpec(
            "large-nonrect",
            "polyomino",
            GeneratorConfig(room_size=(2.5, 4.0), rooms=16, wide_opening_probability=0.3),
            "frontend",
            "large L/T/Z/U/plus-shaped rooms of 3-6 grid cells, some joined by wide openings",
        ),
        EnvironmentSpec(
            "non-manhattan",
            "bsp-angled",
            GeneratorConfig(room_size=(2.9, 5.5), rooms=20),
            "frontend",
            "convex rooms cut at random angles: walls off the main axes",
        ),
        EnvironmentSpec(
            "dense-office",
            "rect-bands",
            GeneratorConfig(wall_thickness=(0.08, 0.30), room_size=(2.0, 3.5), rooms=48),
            "frontend",
            "many small rectangular rooms on several corridors, wall thickness varying per room",
        ),
        EnvironmentSpec(
            "apartment",
            "mixed",
            GeneratorConfig(
                wall_thickness=(0.08, 0.30),
                room_size=(2.5, 4.5),
                rooms=30,
                wide_opening_probability=0.25,
                closet_probability=0.3,
                shaft_probability=0.25,
                column_probability=0.2,
                partition_probability=0.25,
            ),
            "frontend",
            "what real flats hold: every room shape with closets, shafts, columns and partitions, open-plan "
            "areas joined by wide openings, turned by a random angle",
        ),
        EnvironmentSpec(
            "mixed",
            "mixed",
            GeneratorConfig(wall_thickness=(0.10, 0.20), room_size=(2.5, 4.5), rooms=36, wide_opening_probability=0.15),
            "heavy",
            "every case at once (bands of all room shapes, large polyomino rooms, angled rooms), turned by a "
            "random angle",
        ),
    )
}

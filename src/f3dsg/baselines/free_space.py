"""Free space on a grid and its skeleton as a graph: what the free-space room finders (S-Graphs+, Hydra) read.

``FreeSpace`` is a boolean grid of free cells with the clearance of each (the distance to the nearest cell that
is not free; unknown counts as obstacle, as in an ESDF built from a map). It comes from a floor plan's drivable
region (``of_floorplan``) or from a robot run's scans through a log-odds occupancy grid (``of_scans``).

``skeleton_graph`` is the one generalized-Voronoi-graph helper both baselines use: the free space's medial axis
(distance-ordered thinning, one cell wide, with its branches into the corners), kept where it passes Hydra's test
that the nearest obstacles on either side are distinct, and turned into a ``networkx`` graph of junctions, ends
and samples every ``spacing`` metres, each edge weighted by the least clearance along it.

Cell (i, j) is centred at ``origin + resolution·(j, i)`` (rows are y, columns x), as in
``slam.trajectory.FreeSpaceGrid``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import networkx as nx
import numpy as np
import shapely
from scipy import ndimage

from f3dsg.errors import InvalidInputError
from f3dsg.floorplan.model import Floorplan
from f3dsg.slam.world import World
from f3dsg.sorting import sorted_unique

DEFAULT_RESOLUTION = 0.1
"""Cell side (m): Hydra's voxel size (``config/datasets/uhumans2.yaml``, 0.1 m), within the 0.05–0.1 m of issue 19."""
MAX_CELLS = 50_000_000
"""Largest grid built (cells): 700 m × 700 m at 0.1 m; a larger one is a unit mistake or a runaway range."""

LOG_ODDS_HIT = math.log(0.7 / 0.3)
"""Log-odds added to a cell a beam ends in: OctoMap's default ``prob_hit`` 0.7
(``octomap/src/AbstractOccupancyOcTree.cpp``), the usual choice for LiDAR occupancy mapping."""
LOG_ODDS_MISS = math.log(0.4 / 0.6)
"""Log-odds added to a cell a beam passes through: OctoMap's default ``prob_miss`` 0.4."""
LOG_ODDS_RANGE = (math.log(0.1192 / 0.8808), math.log(0.971 / 0.029))
"""Clamping of the log-odds, about (−2.0, 3.5): OctoMap's ``clamping_thres_min`` 0.1192 and ``clamping_thres_max``
0.971, so that a cell seen often can still change when the world does."""
FREE_BELOW = 0.0
"""A cell is free when its log-odds is below this (probability 0.5, OctoMap's ``occupancy_thres``); a cell never
seen keeps log-odds 0 and is not free (unknown = obstacle)."""
BEAM_STEP = 0.5
"""Samples along a beam per cell side: two per cell, so that a beam misses few of the cells it crosses."""

PARENT_SEPARATION = 3
"""Cells (L1) by which the nearest obstacles of two neighbouring cells must differ for them to straddle the
generalized Voronoi diagram: Hydra's ``parent_l1_separation`` test (``include/hydra/places/voronoi_check.h``),
3 as in its ``makeL1Config``. Hydra's dataset configs use 20–25 voxels because in 3-D the floor and ceiling are
parents too; in 2-D a door's two jambs (0.8–1 m apart) are the only parents of its passage, so the value must
stay well below a door width for the diagram to run through doors."""
PARENT_ANGLE = math.acos(0.2)
"""Angle (rad, about 78°) between the directions of two nearest obstacles that also makes them distinct: Hydra's
``parent_cos_angle_separation`` 0.2 (``L1_THEN_ANGLE`` mode)."""

NEIGHBOURS_8 = ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1))
"""Offsets (di, dj) of the 8 neighbours, north first, clockwise: bit k of a neighbour code is ``NEIGHBOURS_8[k]``."""


@dataclass(frozen=True, eq=False)
class FreeSpace:
    """Free cells ``free (H, W)`` of a grid with cell side ``resolution`` (m) whose cell (0, 0) is centred at
    ``origin (2,)``; ``clearance (H, W)`` (m, derived) is the distance from each free cell's centre to the nearest
    cell that is not free, less half a cell (0 on cells that are not free). Cells beyond the grid are obstacles."""

    free: np.ndarray
    origin: np.ndarray
    resolution: float
    clearance: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        free = np.asarray(self.free)
        if free.ndim != 2 or free.dtype != bool:
            raise InvalidInputError(f"free space must be a 2-D boolean grid, got shape {free.shape} of {free.dtype}")
        origin = np.asarray(self.origin, dtype=float).reshape(-1)
        if origin.shape != (2,) or not np.all(np.isfinite(origin)):
            raise InvalidInputError(f"free space origin must be 2 finite numbers, got {origin.tolist()}")
        resolution = _checked_resolution(self.resolution)
        object.__setattr__(self, "free", free)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "resolution", resolution)
        object.__setattr__(self, "clearance", _clearance(free, resolution))

    @property
    def empty(self) -> bool:
        return not self.free.any()

    def point(self, cells) -> np.ndarray:
        """Centre (x, y) of cell(s) ``(…, 2)`` given as (i, j)."""
        return self.origin + self.resolution * np.asarray(cells, dtype=float)[..., ::-1]

    @classmethod
    def of_region(cls, region: shapely.Geometry, resolution: float = DEFAULT_RESOLUTION) -> "FreeSpace":
        """The cells whose centres lie inside ``region`` (a shapely area, m), on a grid one cell larger than it."""
        resolution = _checked_resolution(resolution)
        if region.is_empty:
            return cls(np.zeros((1, 1), dtype=bool), np.zeros(2), resolution)
        x0, y0, x1, y1 = region.bounds
        origin = np.array([x0, y0]) - resolution
        shape = _grid_shape(int(math.ceil((y1 - y0) / resolution)) + 3, int(math.ceil((x1 - x0) / resolution)) + 3)
        xs = origin[0] + resolution * np.arange(shape[1])
        ys = origin[1] + resolution * np.arange(shape[0])
        shapely.prepare(region)
        return cls(shapely.contains_xy(region, *np.meshgrid(xs, ys)), origin, resolution)

    @classmethod
    def of_floorplan(cls, plan: Floorplan, resolution: float = DEFAULT_RESOLUTION) -> "FreeSpace":
        """The drivable free space of a plan (``World.of(plan).free``: the rooms and the door passages between them,
        not the outside) rasterised. Doors are open because a robot's map has free space through them: the
        skeleton runs from room to room through each door, and finding where it narrows is the baselines' job."""
        return cls.of_region(World.of(plan).free, resolution)

    @classmethod
    def of_scans(cls, poses, scans: Sequence, resolution: float = DEFAULT_RESOLUTION) -> "FreeSpace":
        """Free space of a robot run: the cells of its log-odds occupancy grid (``occupancy_log_odds``) below
        ``FREE_BELOW``; cells never seen are not free."""
        log_odds, origin = occupancy_log_odds(poses, scans, resolution)
        return cls(log_odds < FREE_BELOW, origin, resolution)


def occupancy_log_odds(poses, scans: Sequence, resolution: float = DEFAULT_RESOLUTION) -> tuple[np.ndarray, np.ndarray]:
    """A log-odds occupancy grid ``(H, W)`` and the centre ``(2,)`` of its cell (0, 0) from ``scans`` (each with
    ``bearings (B,)`` rad in the sensor frame and ``ranges (B,)`` m, nan for no return, as ``slam.lidar.Scan``)
    taken at ``poses (K, 3)`` (x, y, yaw in the map frame, the sensor at the pose); the grid spans the poses and
    the hits (``OccupancyGrid``, sized once)."""
    resolution = _checked_resolution(resolution)
    try:
        poses = np.asarray(poses, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError("poses must be a (K, 3) array of numbers (x, y, yaw)") from None
    if poses.ndim != 2 or poses.shape[1] != 3 or not np.all(np.isfinite(poses)):
        raise InvalidInputError(f"poses must be a (K, 3) array of finite x, y, yaw, got shape {poses.shape}")
    if len(poses) != len(scans):
        raise InvalidInputError(f"{len(poses)} poses but {len(scans)} scans: one scan per pose")
    if not len(poses):
        raise InvalidInputError("no scans to build an occupancy grid from")
    grid = OccupancyGrid(resolution)
    reach = np.concatenate([grid.reach(pose, scan, k) for k, (pose, scan) in enumerate(zip(poses, scans))])
    grid.cover(reach.min(0), reach.max(0), 2 * resolution)
    for pose, scan in zip(poses, scans):
        grid.insert(pose, scan)
    return grid.log_odds, grid.origin


class OccupancyGrid:
    """A log-odds occupancy grid that scans go into one at a time, each once, at the pose it is given then (as
    voxblox and OctoMap integrate a robot's scans), growing by whole cells to hold what they reach.

    Each scan updates each cell once (OctoMap's scan insertion): cells a beam passes through get
    ``LOG_ODDS_MISS``, cells a beam ends in ``LOG_ODDS_HIT`` (a hit wins over a pass in one scan), clamped to
    ``LOG_ODDS_RANGE``; cells never seen stay at 0. A beam without a return says nothing, its length unknown."""

    GROWTH = 5.0
    """Margin (m) added around what a scan reaches when the grid must grow, so that it grows seldom."""

    def __init__(self, resolution: float = DEFAULT_RESOLUTION) -> None:
        self.resolution = _checked_resolution(resolution)
        self.log_odds = np.zeros((0, 0))
        self.origin: np.ndarray | None = None
        self.scans = 0

    def reach(self, pose: np.ndarray, scan, index: int | None = None) -> np.ndarray:
        """The sensor's position and the hits ``(1 + R, 2)`` of one scan at ``pose``."""
        return _reach(pose, *_returns(pose, scan, self.scans if index is None else index))

    def cover(self, low: np.ndarray, high: np.ndarray, margin: float) -> None:
        """Grow the grid (keeping its cells where they are) until it holds the box ``low``–``high`` (m)."""
        res = self.resolution
        if self.origin is None:
            origin, top = low - margin, high + margin
        else:
            top_now = self.origin + res * (np.array(self.log_odds.shape[::-1]) - 1)
            if np.all(low >= self.origin) and np.all(high <= top_now):
                return
            shift = np.ceil(np.maximum(self.origin - (low - margin), 0.0) * (low < self.origin) / res)
            origin = self.origin - res * shift
            top = np.where(high > top_now, high + margin, top_now)
        size = np.ceil((top - origin) / res).astype(np.int64) + 1
        grown = np.zeros(_grid_shape(int(size[1]), int(size[0])))
        if self.origin is not None:
            j, i = np.rint((self.origin - origin) / res).astype(np.int64)
            grown[i : i + self.log_odds.shape[0], j : j + self.log_odds.shape[1]] = self.log_odds
        self.log_odds, self.origin = grown, origin

    def insert(self, pose, scan) -> None:
        """One scan ``scan`` taken at ``pose (3,)`` (x, y, yaw)."""
        pose = np.asarray(pose, dtype=float)
        ranges, angles = _returns(pose, scan, self.scans)
        reach = _reach(pose, ranges, angles)
        self.cover(reach.min(0), reach.max(0), self.GROWTH)
        res, shape = self.resolution, self.log_odds.shape
        ended = sorted_unique(_flat_cells(reach[1:], self.origin, res, shape))
        passed = np.setdiff1d(_passed_cells(pose[:2], ranges, angles, self.origin, res, shape), ended, True)
        cells = self.log_odds.reshape(-1)
        cells[passed] = np.clip(cells[passed] + LOG_ODDS_MISS, *LOG_ODDS_RANGE)
        cells[ended] = np.clip(cells[ended] + LOG_ODDS_HIT, *LOG_ODDS_RANGE)
        self.scans += 1

    def free_space(self) -> FreeSpace:
        """The cells below ``FREE_BELOW``; no scan yet: no free cell."""
        if self.origin is None:
            return FreeSpace(np.zeros((1, 1), dtype=bool), np.zeros(2), self.resolution)
        return FreeSpace(self.log_odds < FREE_BELOW, self.origin, self.resolution)


def _checked_resolution(resolution) -> float:
    if (
        isinstance(resolution, bool)
        or not isinstance(resolution, (int, float, np.floating, np.integer))
        or not math.isfinite(resolution)
        or resolution <= 0
    ):
        raise InvalidInputError(f"free space resolution must be a positive number of metres, got {resolution!r}")
    return float(resolution)


def _grid_shape(rows: int, columns: int) -> tuple[int, int]:
    if rows * columns > MAX_CELLS:
        raise InvalidInputError(
            f"a free-space grid of {rows} x {columns} cells is too large (at most {MAX_CELLS:,}): "
            f"coarsen the resolution or check the units"
        )
    return rows, columns


def _clearance(free: np.ndarray, resolution: float) -> np.ndarray:
    """Distance (m) from each free cell's centre to the nearest non-free cell, less half a cell; 0 elsewhere."""
    if not free.any():
        return np.zeros(free.shape)
    cells = ndimage.distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1]
    return np.where(free, (cells - 0.5) * resolution, 0.0)


def _returns(pose: np.ndarray, scan, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Ranges (m) and map-frame angles (rad) of the beams of one scan that returned."""
    bearings = np.asarray(scan.bearings, dtype=float).reshape(-1)
    ranges = np.asarray(scan.ranges, dtype=float).reshape(-1)
    if bearings.shape != ranges.shape:
        raise InvalidInputError(f"scan {index} has {len(bearings)} bearings but {len(ranges)} ranges")
    keep = np.isfinite(ranges) & np.isfinite(bearings) & (ranges > 0)
    return ranges[keep], pose[2] + bearings[keep]


def _reach(pose: np.ndarray, ranges: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """The sensor's position at ``pose`` and where its beams of ``ranges`` at map-frame ``angles`` end,
    ``(1 + R, 2)``."""
    return np.concatenate([pose[None, :2], pose[:2] + ranges[:, None] * _directions(angles)])


def _directions(angles: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(angles), np.sin(angles)], 1)


def _passed_cells(
    sensor: np.ndarray,
    ranges: np.ndarray,
    angles: np.ndarray,
    origin: np.ndarray,
    resolution: float,
    shape: tuple[int, int],
) -> np.ndarray:
    """Flat indices of the cells one scan's beams pass through, each once: samples every ``BEAM_STEP`` cell from
    the sensor to each hit."""
    step = BEAM_STEP * resolution
    counts = np.ceil(ranges / step).astype(np.int64)
    beam = np.repeat(np.arange(len(ranges)), counts)
    along = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)) * step
    return sorted_unique(_flat_cells(sensor + along[:, None] * _directions(angles[beam]), origin, resolution, shape))


def _flat_cells(points: np.ndarray, origin: np.ndarray, resolution: float, shape: tuple[int, int]) -> np.ndarray:
    """Flat index of the cell nearest to each point ``(P, 2)``, clipped to the grid."""
    ij = np.rint((points - origin) / resolution).astype(np.int64)[:, ::-1]
    ij = np.clip(ij, 0, np.array(shape) - 1)
    return ij[:, 0] * shape[1] + ij[:, 1]


# --- skeleton ---------------------------------------------------------------------------------------------------


def _simple_and_not_end(code: int) -> bool:
    """Whether a cell whose 8 neighbours are the bits of ``code`` (``NEIGHBOURS_8`` order) can be removed: it has
    at least two neighbours (it is no line end) and is a simple point (one 8-connected component of neighbours
    touching it and one 4-connected component of background touching it), so that removing it changes no
    topology."""
    ring = [(code >> k) & 1 for k in range(8)]
    if sum(ring) < 2:
        return False
    patch = np.zeros((3, 3), dtype=bool)
    for bit, (di, dj) in zip(ring, NEIGHBOURS_8):
        patch[1 + di, 1 + dj] = bool(bit)
    _, foreground = ndimage.label(patch, np.ones((3, 3)))
    background = ~patch
    background[1, 1] = True
    labels, _ = ndimage.label(background)
    touching = {labels[1 + di, 1 + dj] for di, dj in ((-1, 0), (0, 1), (1, 0), (0, -1)) if background[1 + di, 1 + dj]}
    return foreground == 1 and len(touching) == 1


REMOVABLE = tuple(_simple_and_not_end(code) for code in range(256))
"""For each 8-neighbour code, whether thinning may remove the cell."""


def thinned(image: np.ndarray, priority: np.ndarray) -> np.ndarray:
    """Distance-ordered homotopic thinning of a boolean grid: every cell is visited once, in increasing
    ``priority (H, W)`` (the clearance), cells with more background around them last, and removed when it is a
    simple point and no line end. With the clearance as priority what is left is the medial axis, one cell wide,
    with its branches into the corners (which order-free thinning such as Zhang–Suen erodes) and the topology of
    ``image``. A single pass in Python over the cells, fast enough for a building at 0.1 m."""
    rows, columns = image.shape
    width = columns + 2
    padded = np.pad(image, 1)
    flat = bytearray(padded.astype(np.uint8).tobytes())
    where = np.flatnonzero(padded)
    background = 9 - ndimage.convolve(padded.astype(np.int64), np.ones((3, 3), dtype=np.int64), mode="constant").ravel()
    order = where[np.lexsort((where, background[where], np.pad(priority, 1).ravel()[where]))]
    offsets = [di * width + dj for di, dj in NEIGHBOURS_8]
    for cell in order.tolist():
        code = 0
        for bit, offset in enumerate(offsets):
            code |= flat[cell + offset] << bit
        if REMOVABLE[code]:
            flat[cell] = 0
    return np.frombuffer(bytes(flat), dtype=np.uint8).reshape(rows + 2, width)[1:-1, 1:-1].astype(bool)


def voronoi_cells(free: FreeSpace, separation: int = PARENT_SEPARATION, angle: float = PARENT_ANGLE) -> np.ndarray:
    """Free cells ``(H, W)`` on the generalized Voronoi diagram: cells not next to an obstacle with an 8-neighbour
    whose nearest obstacle cell ("parent") differs from the cell's own by more than ``separation`` cells (L1) or
    lies at least ``angle`` (rad) away from it seen from the cell (Hydra's ``L1_THEN_ANGLE`` test, on all 8
    neighbours at once). The ridge is one to three cells wide; ``skeleton_cells`` keeps the medial axis on it."""
    cells = np.zeros(free.free.shape, dtype=bool)
    inner = ndimage.binary_erosion(free.free, np.ones((3, 3)), border_value=0)
    if not inner.any():
        return cells
    _, parents = ndimage.distance_transform_edt(np.pad(free.free, 1), return_indices=True)
    parents = np.moveaxis(parents, 0, -1) - 1  # (H + 2, W + 2, 2): the nearest obstacle cell (i, j), unpadded
    where = np.argwhere(inner)
    own = parents[where[:, 0] + 1, where[:, 1] + 1]
    around = where[:, None, :] + 1 + np.array(NEIGHBOURS_8)[None]
    theirs = parents[around[..., 0], around[..., 1]]
    apart = np.abs(theirs - own[:, None, :]).sum(-1) > separation
    mine, other = own[:, None, :] - where[:, None, :], theirs - where[:, None, :]
    cosine = (mine * other).sum(-1) / (np.linalg.norm(mine, axis=-1) * np.linalg.norm(other, axis=-1))
    unique = (apart | (cosine < math.cos(angle))).any(axis=1)
    cells[tuple(where[unique].T)] = True
    return cells


def skeleton_cells(free: FreeSpace, min_clearance: float, separation: int = PARENT_SEPARATION) -> np.ndarray:
    """Cells ``(H, W)`` of the free space's medial axis (``thinned``) that lie on the generalized Voronoi diagram
    (``voronoi_cells``: this drops the spurs that thinning grows into the steps of a rasterised slanted wall) and
    have at least ``min_clearance`` (m) of clearance."""
    if free.empty:
        return np.zeros(free.free.shape, dtype=bool)
    return thinned(free.free, free.clearance) & voronoi_cells(free, separation) & (free.clearance >= min_clearance)


def _pixel_graph(cells: np.ndarray) -> nx.Graph:
    """Skeleton cells as graph nodes (i, j), joined by m-adjacency: 4-neighbours always, diagonal neighbours only
    when no 4-neighbour joins them already, so that a one-cell line is a path without triangles."""
    graph = nx.Graph()
    where = [tuple(map(int, ij)) for ij in np.argwhere(cells)]
    graph.add_nodes_from(where)
    padded = np.pad(cells, 1)
    rows, columns = cells.shape

    def shifted(di, dj):
        return padded[1 + di : 1 + di + rows, 1 + dj : 1 + dj + columns]

    links = [
        ((0, 1), cells & shifted(0, 1)),
        ((1, 0), cells & shifted(1, 0)),
        ((1, 1), cells & shifted(1, 1) & ~shifted(0, 1) & ~shifted(1, 0)),
        ((1, -1), cells & shifted(1, -1) & ~shifted(0, -1) & ~shifted(1, 0)),
    ]
    for (di, dj), joined in links:
        graph.add_edges_from(((int(i), int(j)), (int(i + di), int(j + dj))) for i, j in np.argwhere(joined))
    return graph


def skeleton_graph(
    free: FreeSpace, min_clearance: float, spacing: float, separation: int = PARENT_SEPARATION
) -> nx.Graph:
    """The skeleton of ``free`` (``skeleton_cells`` with ``min_clearance``) as a graph of vertices at junctions,
    ends and every ``spacing`` metres along the lines between them (a closed loop gets one vertex where it is
    widest, then samples).

    Nodes are ints 0 … N−1 with ``position`` (x, y) m, ``clearance`` m and ``kind`` (``junction``, ``end``,
    ``loop``, ``sample``); edges join vertices that follow each other along the skeleton, with ``weight`` the least
    clearance (m) of the cells between them (both included) and ``length`` (m) along the skeleton."""
    if not (isinstance(spacing, (int, float)) and math.isfinite(spacing) and spacing > 0):
        raise InvalidInputError(f"skeleton vertex spacing must be a positive number of metres, got {spacing!r}")
    pixels = _pixel_graph(skeleton_cells(free, min_clearance, separation))
    out = nx.Graph()
    groups = _key_groups(pixels, free.clearance)
    group_of = {p: k for k, members in enumerate(groups) for p in members}
    for members in groups:
        widest = max(members, key=lambda p: free.clearance[p])
        kind = (
            "junction"
            if len(members) > 1 or pixels.degree(widest) >= 3
            else "end"
            if pixels.degree(widest) <= 1
            else "loop"
        )
        _add_vertex(out, free, widest, kind)
    for path in _chains(pixels, group_of):
        _add_chain(out, path, group_of, free, spacing)
    return out


def _key_groups(pixels: nx.Graph, clearance: np.ndarray) -> list[list[tuple[int, int]]]:
    """Pixels that are vertices whatever the spacing, in groups that make one vertex each: touching junction pixels
    (three or more neighbours) form one group, every end (one neighbour or none) its own, and a loop of
    two-neighbour pixels gets its widest pixel. Sorted, so that the same grid gives the same graph."""
    junctions = pixels.subgraph([p for p in pixels if pixels.degree(p) >= 3])
    groups = [sorted(c) for c in nx.connected_components(junctions)]
    groups += [[p] for p in pixels if pixels.degree(p) <= 1]
    for component in nx.connected_components(pixels):
        if all(2 == pixels.degree(p) for p in component):
            groups.append([max(sorted(component), key=lambda p: clearance[p])])
    return sorted(groups)


def _add_vertex(out: nx.Graph, free: FreeSpace, pixel: tuple[int, int], kind: str) -> int:
    node = out.number_of_nodes()
    out.add_node(node, position=free.point(pixel), clearance=float(free.clearance[pixel]), kind=kind)
    return node


def _chains(pixels: nx.Graph, group_of: dict):
    """Pixel paths from a key pixel through two-neighbour pixels to the next key pixel, each walked once."""
    walked: set[frozenset] = set()
    for start in sorted(group_of):
        for first in sorted(pixels[start]):
            if frozenset((start, first)) in walked or group_of.get(first) == group_of[start]:
                continue
            path = [start, first]
            walked.add(frozenset(path))
            while path[-1] not in group_of:
                path.append(next(p for p in pixels[path[-1]] if p != path[-2]))
                walked.add(frozenset(path[-2:]))
            yield path


def _add_chain(out: nx.Graph, path: list, group_of: dict, free: FreeSpace, spacing: float) -> None:
    """Sample vertices every ``spacing`` (m) along one pixel path between key vertices, and the edges between them;
    of two edges between the same vertices the wider is kept."""
    steps = np.linalg.norm(np.diff(np.array(path, dtype=float), axis=0), axis=1) * free.resolution
    along = np.concatenate([[0.0], np.cumsum(steps)])
    pieces = max(1, int(round(along[-1] / spacing)))
    inner = {int(np.argmin(np.abs(along - along[-1] * k / pieces))) for k in range(1, pieces)} - {0, len(path) - 1}
    cuts = [0, *sorted(inner), len(path) - 1]
    nodes = [group_of[path[0]], *(_add_vertex(out, free, path[c], "sample") for c in cuts[1:-1]), group_of[path[-1]]]
    clearances = np.array([free.clearance[p] for p in path])
    for a, b, u, v in zip(cuts[:-1], cuts[1:], nodes[:-1], nodes[1:]):
        weight = float(clearances[a : b + 1].min())
        if u != v and (not out.has_edge(u, v) or out.edges[u, v]["weight"] < weight):
            out.add_edge(u, v, weight=weight, length=float(along[b] - along[a]))

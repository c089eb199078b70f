"""A robot's route through a floor plan: every room reachable from the start, then back into the first rooms.

The free space is rasterised into a grid with each cell's clearance (distance to the nearest wall or to
the outside). The robot may only drive where the clearance is at least ``clearance``; it starts at the
most open point of the plan. Rooms are joined where a door passage touches both, and the tour is a
depth-first walk over that room graph: into a room to its most open point (its *pole*), on to each
unvisited neighbour through the nearest door first, back out through the door it came in by. It ends by
entering the first rooms of the tour again (``revisit``), so that planes seen early are seen again once
the odometry has drifted. Each leg is a shortest path on the grid inside one room and its doors, whose
cost grows near walls, shortened where a straight line keeps the clearance; the robot drives it at
``speed`` and turns on the spot at ``turn_rate``. Keyframes fall every ``keyframe_distance`` of travel or
``keyframe_angle`` of turning, whichever comes first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from f3dsg.errors import InvalidInputError, checked_count, checked_numbers
from f3dsg.slam.world import World

NO_ROOM = -1
"""Grid value of a cell in no room: a door passage, or outside the free space."""
PREFERRED_CLEARANCE = 0.8
"""Clearance (m) from which a grid step costs its length only; closer to a wall a step costs up to
``1 + WALL_COST`` times more, which keeps the routes off the walls where there is room."""
WALL_COST = 2.0
NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1), (0, -1), (-1, 0), (-1, -1), (-1, 1))


@dataclass(frozen=True)
class TrajectorySettings:
    """How the robot moves and when it keeps a keyframe; lengths in m, angles in rad, times in s."""

    clearance: float = 0.3
    resolution: float = 0.1
    """Side (m) of the planning grid's cells."""
    speed: float = 1.0
    turn_rate: float = math.radians(90.0)
    keyframe_distance: float = 1.0
    keyframe_angle: float = math.radians(15.0)
    revisit: int = 1
    """Rooms of the start of the tour that the robot enters again at the end."""

    def __post_init__(self) -> None:
        checked_numbers(self, ("clearance", "resolution", "speed", "turn_rate", "keyframe_distance", "keyframe_angle"))
        if self.resolution > self.clearance:
            raise InvalidInputError(
                f"trajectory resolution ({self.resolution} m) must not exceed the clearance ({self.clearance} m)"
            )
        checked_count(self.revisit, "trajectory revisit", least=0)


@dataclass(frozen=True)
class Trajectory:
    """Keyframes of a route: ``times (K,)`` s and ``poses (K, 3)`` as (x, y, yaw); ``path (P, 2)`` the driven
    polyline; ``rooms`` the ground-truth room ids in the order first entered; ``unreachable`` the rooms
    that no route with the clearance reaches."""

    times: np.ndarray
    poses: np.ndarray
    path: np.ndarray
    rooms: tuple[int, ...]
    unreachable: tuple[int, ...]

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.path, axis=0), axis=1).sum())


@dataclass(frozen=True)
class FreeSpaceGrid:
    """The free space rasterised: cell (i, j) is centred at ``origin + resolution·(j, i)``; ``clearance (H, W)``
    in m (0 outside the free space), ``rooms (H, W)`` the ground-truth room id of each cell or ``NO_ROOM``."""

    origin: np.ndarray
    resolution: float
    clearance: np.ndarray
    rooms: np.ndarray

    @classmethod
    def of(cls, world: World, resolution: float) -> "FreeSpaceGrid":
        if world.free.is_empty:
            raise InvalidInputError("floor plan has no enclosed free space for a robot to drive in")
        x0, y0, x1, y1 = world.free.bounds
        origin = np.array([x0, y0]) - resolution
        shape = (int(math.ceil((y1 - y0) / resolution)) + 3, int(math.ceil((x1 - x0) / resolution)) + 3)
        xs = origin[0] + resolution * np.arange(shape[1])
        ys = origin[1] + resolution * np.arange(shape[0])
        inside = shapely.contains_xy(world.free, *np.meshgrid(xs, ys))
        clearance = np.maximum(ndimage.distance_transform_edt(inside) * resolution - 0.5 * resolution, 0.0)
        rooms = np.full(shape, NO_ROOM, dtype=np.int64)
        room_ids = {r.id for r in world.truth.ground_truth.rooms}
        for room_id, cell in enumerate(world.cells):
            if room_id not in room_ids:
                continue
            bx0, by0, bx1, by1 = cell.bounds
            j0, j1 = np.searchsorted(xs, [bx0, bx1])
            i0, i1 = np.searchsorted(ys, [by0, by1])
            window = shapely.contains_xy(cell, *np.meshgrid(xs[j0:j1], ys[i0:i1]))
            rooms[i0:i1, j0:j1][window & inside[i0:i1, j0:j1]] = room_id
        return cls(origin, resolution, clearance, rooms)

    def point(self, cell) -> np.ndarray:
        """Centre (x, y) of grid cell(s) ``(i, j)``."""
        cell = np.asarray(cell)
        return self.origin + self.resolution * cell[..., ::-1]

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """Grid cell ``(…, 2)`` as (i, j) nearest to each point, clipped to the grid."""
        ij = np.rint((np.asarray(points, dtype=float) - self.origin) / self.resolution)[..., ::-1].astype(np.int64)
        return np.clip(ij, 0, np.array(self.clearance.shape) - 1)


def plan_trajectory(world: World, settings: TrajectorySettings = TrajectorySettings()) -> Trajectory:
    """The route through every room that the start reaches with the clearance, and its keyframes."""
    grid = FreeSpaceGrid.of(world, settings.resolution)
    drivable = grid.clearance >= settings.clearance
    if not drivable.any():
        raise InvalidInputError(f"floor plan has no free space with {settings.clearance:g} m clearance for a robot")
    start = np.unravel_index(int(np.argmax(grid.clearance)), grid.clearance.shape)
    components, _ = ndimage.label(drivable, structure=np.ones((3, 3)))
    reached = components == components[start]
    rooms = np.where(reached, grid.rooms, NO_ROOM)
    poles = _poles(grid.clearance, rooms)
    doors = _doors(grid.clearance, reached & (grid.rooms == NO_ROOM), rooms)
    start_room = int(grid.rooms[start]) if grid.rooms[start] != NO_ROOM else min(poles)
    waypoints, order = _tour(start_room, poles, doors, settings.revisit)
    planner = _LegPlanner(grid, reached, rooms, doors)
    path = [grid.point(start)]
    for room, target in waypoints:
        path.extend(planner.leg(room, grid.cell_of(path[-1]), target)[1:])
    path = np.array(path)
    all_rooms = {r.id for r in world.truth.ground_truth.rooms}
    times, poses = keyframes(path, settings)
    return Trajectory(times, poses, path, tuple(order), tuple(sorted(all_rooms - set(poles))))


def _poles(clearance: np.ndarray, rooms: np.ndarray) -> dict[int, tuple[int, int]]:
    """The most open reached cell of each room."""
    poles = {}
    for room in np.unique(rooms[rooms != NO_ROOM]):
        masked = np.where(rooms == room, clearance, -1.0)
        poles[int(room)] = np.unravel_index(int(np.argmax(masked)), masked.shape)
    return poles


def _doors(clearance: np.ndarray, passages: np.ndarray, rooms: np.ndarray) -> dict[frozenset[int], tuple[int, int]]:
    """The most open cell of each door passage, keyed by the pair of rooms it joins (the first passage found
    between two rooms where several do)."""
    labels, count = ndimage.label(passages, structure=np.ones((3, 3)))
    doors: dict[frozenset[int], tuple[int, int]] = {}
    for k, cells in enumerate(ndimage.find_objects(labels), start=1):
        if cells is None:
            continue
        window = tuple(slice(max(s.start - 1, 0), s.stop + 1) for s in cells)
        own = labels[window] == k
        touched = np.unique(rooms[window][ndimage.binary_dilation(own, np.ones((3, 3)))])
        touched = [int(r) for r in touched if r != NO_ROOM]
        masked = np.where(own, clearance[window], -1.0)
        i, j = np.unravel_index(int(np.argmax(masked)), masked.shape)
        cell = (int(i + window[0].start), int(j + window[1].start))
        for a in touched:
            for b in touched:
                if a < b:
                    doors.setdefault(frozenset((a, b)), cell)
    return doors


def _tour(start: int, poles: dict, doors: dict, revisit: int) -> tuple[list[tuple[int, tuple[int, int]]], list[int]]:
    """Waypoints ``(room the leg runs in, target cell)`` of a depth-first walk over the room graph, nearest
    door first, and the rooms in the order first entered."""
    neighbours: dict[int, list[int]] = {room: [] for room in poles}
    for pair in doors:
        a, b = sorted(pair)
        if a in poles and b in poles:
            neighbours[a].append(b)
            neighbours[b].append(a)
    waypoints: list[tuple[int, tuple[int, int]]] = [(start, poles[start])]
    order, parent = [start], {start: start}
    stack = [(start, None, poles[start])]  # (room, door it was entered by, where the robot stands in it)
    while stack:
        room, entry, here = stack[-1]
        ahead = [n for n in neighbours[room] if n not in parent]
        if not ahead:
            stack.pop()
            if entry is not None:
                waypoints.append((room, entry))
                stack[-1] = (*stack[-1][:2], entry)
            continue
        child = min(ahead, key=lambda n: (math.dist(here, doors[frozenset((room, n))]), n))
        door = doors[frozenset((room, child))]
        waypoints += [(room, door), (child, poles[child])]
        order.append(child)
        parent[child] = room
        stack.append((child, door, poles[child]))
    for child in order[1 : 1 + revisit]:
        waypoints += [(parent[child], doors[frozenset((parent[child], child))]), (child, poles[child])]
    return waypoints, order


class _LegPlanner:
    """Shortest grid paths inside one room and its doors (the whole reached space where that fails)."""

    def __init__(self, grid: FreeSpaceGrid, reached: np.ndarray, rooms: np.ndarray, doors: dict) -> None:
        self.grid, self.reached, self.rooms = grid, reached, rooms
        self.doors_of: dict[int, list[tuple[int, int]]] = {}
        for pair, cell in doors.items():
            for room in pair:
                self.doors_of.setdefault(room, []).append(cell)
        self.cost = 1.0 + WALL_COST * np.clip(1.0 - grid.clearance / PREFERRED_CLEARANCE, 0.0, 1.0)

    def leg(self, room: int, start, target) -> list[np.ndarray]:
        """Points from ``start`` to ``target`` (cells), start included, shortened where the line of sight allows."""
        start, target = tuple(int(v) for v in start), tuple(int(v) for v in target)
        if start == target:
            return [self.grid.point(start)]
        cells = self.rooms == room
        for door in self.doors_of.get(room, []):
            cells[door] = True
        region = ndimage.binary_dilation(cells, np.ones((5, 5))) & self.reached
        region[start] = region[target] = True
        path = self._shortest(region, start, target) or self._shortest(
            self.reached | _at(self.reached.shape, start, target), start, target
        )
        if path is None:
            raise InvalidInputError(f"no drivable route inside room {room} between cells {start} and {target}")
        return self._shortened(path)

    def _shortest(self, region: np.ndarray, start, target) -> list[tuple[int, int]] | None:
        rows, cols = np.nonzero(region)
        i0, j0 = rows.min(), cols.min()
        window = region[i0 : rows.max() + 1, j0 : cols.max() + 1]
        index = np.full(window.shape, -1, dtype=np.int64)
        index[window] = np.arange(int(window.sum()))
        cost = self.cost[i0 : i0 + window.shape[0], j0 : j0 + window.shape[1]]
        sources, targets, weights = [], [], []
        for di, dj in NEIGHBOURS:
            here, there = _shifted(window.shape, di, dj)
            both = (index[here] >= 0) & (index[there] >= 0)
            sources.append(index[here][both])
            targets.append(index[there][both])
            weights.append(0.5 * (cost[here][both] + cost[there][both]) * math.hypot(di, dj))
        n = int(window.sum())
        graph = coo_matrix(
            (np.concatenate(weights), (np.concatenate(sources), np.concatenate(targets))), shape=(n, n)
        ).tocsr()
        s, t = index[start[0] - i0, start[1] - j0], index[target[0] - i0, target[1] - j0]
        _, predecessors = dijkstra(graph, indices=s, return_predecessors=True)
        if predecessors[t] < 0:
            return None
        cells_of = np.argwhere(window)
        path, node = [], t
        while node >= 0:
            path.append((int(cells_of[node][0] + i0), int(cells_of[node][1] + j0)))
            node = predecessors[node] if node != s else -1
        return path[::-1]

    def _shortened(self, path: list[tuple[int, int]]) -> list[np.ndarray]:
        """Greedy line-of-sight shortcuts: from each kept point, on to the farthest point still in sight."""
        points = self.grid.point(np.array(path))
        kept, i = [points[0]], 0
        while i < len(points) - 1:
            j = i + 1
            for k in range(len(points) - 1, i + 1, -1):
                if self._in_sight(points[i], points[k]):
                    j = k
                    break
            kept.append(points[j])
            i = j
        return kept

    def _in_sight(self, a: np.ndarray, b: np.ndarray) -> bool:
        steps = int(math.ceil(np.linalg.norm(b - a) / (0.5 * self.grid.resolution))) + 1
        cells = self.grid.cell_of(a + np.linspace(0.0, 1.0, steps)[:, None] * (b - a))
        return bool(self.reached[cells[:, 0], cells[:, 1]].all())


def _shifted(shape, di: int, dj: int) -> tuple[tuple[slice, slice], tuple[slice, slice]]:
    """Slices of the cells that have a neighbour at offset (di, dj) inside ``shape``, and of those neighbours."""
    rows, cols = shape
    return (
        (slice(max(0, -di), rows - max(0, di)), slice(max(0, -dj), cols - max(0, dj))),
        (slice(max(0, di), rows - max(0, -di)), slice(max(0, dj), cols - max(0, -dj))),
    )


def _at(shape, *cells) -> np.ndarray:
    mask = np.zeros(shape, dtype=bool)
    for cell in cells:
        mask[cell] = True
    return mask


def keyframes(path: np.ndarray, settings: TrajectorySettings) -> tuple[np.ndarray, np.ndarray]:
    """Times ``(K,)`` and poses ``(K, 3)`` of the keyframes along a polyline driven at ``speed``, heading
    along each straight piece and turning on the spot between them."""
    steps = np.diff(path, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    steps, lengths = steps[lengths > 1e-9], lengths[lengths > 1e-9]
    if not len(lengths):
        return np.zeros(1), np.array([[path[0][0], path[0][1], 0.0]])
    x, y, yaw, t = float(path[0][0]), float(path[0][1]), math.atan2(steps[0][1], steps[0][0]), 0.0
    times, poses = [t], [(x, y, yaw)]
    travelled = turned = 0.0
    for step, length in zip(steps, lengths):
        turn = math.remainder(math.atan2(step[1], step[0]) - yaw, math.tau)
        while abs(turn) > 1e-12:
            piece = math.copysign(min(abs(turn), settings.keyframe_angle - turned), turn)
            yaw, t, turn, turned = yaw + piece, t + abs(piece) / settings.turn_rate, turn - piece, turned + abs(piece)
            if turned >= settings.keyframe_angle - 1e-12:
                times.append(t)
                poses.append((x, y, math.remainder(yaw, math.tau)))
                travelled = turned = 0.0
        direction, left = step / length, length
        while left > 1e-12:
            piece = min(left, settings.keyframe_distance - travelled)
            x, y = x + direction[0] * piece, y + direction[1] * piece
            t, left, travelled = t + piece / settings.speed, left - piece, travelled + piece
            if travelled >= settings.keyframe_distance - 1e-12:
                times.append(t)
                poses.append((x, y, math.remainder(yaw, math.tau)))
                travelled = turned = 0.0
    if travelled > 1e-9 or turned > 1e-9:
        times.append(t)
        poses.append((x, y, math.remainder(yaw, math.tau)))
    return np.array(times), np.array(poses)

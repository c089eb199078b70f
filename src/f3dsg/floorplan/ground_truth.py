"""Planes and ground truth from a floor plan: the one definition of docs/method.md §2.

Free space = bounding box minus all wall material (openings closed); the cell touching the box is the
outside, every other cell of at least ``MIN_ROOM_AREA`` is a room. Each maximal straight piece of a
room's boundary is a plane whose normal points into the room; an opening narrower than
``MERGE_GAP`` does not interrupt it. Two planes form a wall when they face away from each other across
wall material, at most ``MAX_WALL_THICKNESS`` apart (a bound of f3dsg's, not of the paper's definition: faces of a
thicker wall are not a GT wall), and overlap by at least ``MIN_OVERLAP`` along it.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.polygon import orient

from f3dsg.floorplan.model import Floorplan
from f3dsg.geometry import MAX_WALL_THICKNESS, facing_overlap, left_normal, tangent
from f3dsg.scene import GroundTruth, GroundTruthRoom, GroundTruthWall, Plane, Scene

MIN_FACE_LENGTH = 0.3
"""Faces shorter than this (m) are not planes (wall ends, jogs, slivers)."""
MERGE_GAP = 2.0
"""Openings narrower than this (m) do not split a face into two planes."""
MIN_OVERLAP = 0.3
"""Two faces form a wall only where they overlap by at least this much (m) along it."""
MIN_ROOM_AREA = 0.5
"""Enclosed cells smaller than this (m²) are slivers between walls, not rooms."""
STRAIGHT_TOLERANCE = 0.02
"""A boundary vertex closer than this (m) to the line through its neighbours does not end a face."""
ANTIPARALLEL_COS = math.cos(math.radians(5.0))
WALL_MATERIAL_SHARE = 0.95
"""Share of the strip between two faces that must be wall material for them to be one wall."""
GROUND_TRUTH_VERSION = 2
"""Revision of this definition, raised whenever it changes the scene of some plan: caches of derived scenes key
on it and checkpoints record the one they learned from. 2: the wall-material strip is inset from the faces."""


def free_space(walls) -> tuple[list[Polygon], list[Polygon]]:
    """Free-space cells of wall material (openings closed): ``(inside cells, outside cells)``; the
    outside is what touches a bounding box 1 m larger than the walls."""
    minx, miny, maxx, maxy = walls.bounds
    box = shapely.box(minx - 1.0, miny - 1.0, maxx + 1.0, maxy + 1.0)
    free = box.difference(walls)
    cells = [g for g in getattr(free, "geoms", [free]) if isinstance(g, Polygon) and not g.is_empty]
    outside = [c for c in cells if c.intersects(box.exterior)]
    return [c for c in cells if not c.intersects(box.exterior)], outside


def free_space_cells(plan: Floorplan) -> tuple[list[Polygon], int]:
    """Inside cells of the plan that are rooms, and the number of sliver cells left out."""
    inside, _ = free_space(plan.walls_union())
    rooms = [c for c in inside if c.area >= MIN_ROOM_AREA]
    rooms.sort(key=lambda c: (round(c.centroid.y, 3), round(c.centroid.x, 3)))
    return rooms, len(inside) - len(rooms)


def straight_ring(points: np.ndarray, tolerance: float = STRAIGHT_TOLERANCE) -> np.ndarray:
    """Drop ring vertices that lie on the line through their neighbours (the ring is cyclic, unclosed)."""
    pts = [np.asarray(p, dtype=float) for p in points]
    changed = True
    while changed and len(pts) > 3:
        changed = False
        i = 0
        while i < len(pts) and len(pts) > 3:
            prev, here, nxt = pts[i - 1], pts[i], pts[(i + 1) % len(pts)]
            chord = nxt - prev
            span = np.linalg.norm(chord)
            offset = here - prev
            deviation = abs(chord[0] * offset[1] - chord[1] * offset[0]) / span if span > 0 else 0.0
            ahead = span > 0 and (offset @ chord) / span > 0 and ((nxt - here) @ chord) / span > 0
            if deviation < tolerance and (ahead or span == 0):
                del pts[i]
                changed = True
            else:
                i += 1
    return np.array(pts)


def cell_faces(cell: Polygon) -> list[tuple[np.ndarray, np.ndarray]]:
    """Maximal straight boundary pieces of a cell, each ``(start, end)`` with the cell on its left."""
    cell = orient(cell, sign=1.0)
    faces = []
    for ring in (cell.exterior, *cell.interiors):
        pts = straight_ring(np.asarray(ring.coords)[:-1])
        for i in range(len(pts)):
            faces.append((pts[i], pts[(i + 1) % len(pts)]))
    return faces


def _split_by_openings(start: np.ndarray, end: np.ndarray, wide_openings) -> list[tuple[np.ndarray, np.ndarray]]:
    if wide_openings is None:
        return [(start, end)]
    face = LineString([start, end])
    if not face.intersects(wide_openings):
        return [(start, end)]
    rest = face.difference(wide_openings)
    direction = (end - start) / np.linalg.norm(end - start)
    pieces = []
    for g in getattr(rest, "geoms", [rest]):
        if isinstance(g, LineString) and not g.is_empty:
            a, b = np.asarray(g.coords[0]), np.asarray(g.coords[-1])
            if (b - a) @ direction < 0:
                a, b = b, a
            pieces.append((a, b))
    pieces.sort(key=lambda ab: float((ab[0] - start) @ direction))
    return pieces


def derive_scene(plan: Floorplan) -> Scene:
    """Planes and ground-truth rooms and walls of a floor plan (docs/method.md §2)."""
    cells, slivers = free_space_cells(plan)
    wide = [o.region for o in plan.openings if o.width >= MERGE_GAP]
    wide_openings = shapely.union_all(wide) if wide else None
    labels = _room_labels(plan, cells)

    planes: list[Plane] = []
    rooms: list[GroundTruthRoom] = []
    z = 0.5 * plan.height
    for room_id, cell in enumerate(cells):
        members = []
        for start, end in cell_faces(cell):
            for a, b in _split_by_openings(start, end, wide_openings):
                length = float(np.linalg.norm(b - a))
                if length < MIN_FACE_LENGTH:
                    continue
                n = left_normal(b - a) + 0.0
                mid = 0.5 * (a + b)
                planes.append(Plane(len(planes), (mid[0], mid[1], z), (n[0], n[1], 0.0), length, plan.height))
                members.append(planes[-1].id)
        if not members:
            continue
        c = cell.centroid
        rooms.append(GroundTruthRoom(room_id, tuple(members), (c.x, c.y), tuple(cell.exterior.coords[:-1])))

    walls = _ground_truth_walls(planes, plan.walls_union())
    meta = {"floorplan": dict(plan.meta), "sliver_cells": slivers, "rooms_without_planes": len(cells) - len(rooms)}
    if labels:
        meta["room_labels"] = {str(r.id): labels[r.id] for r in rooms if r.id in labels}
    return Scene(tuple(planes), GroundTruth(tuple(rooms), walls), meta)


def _room_labels(plan: Floorplan, cells: list[Polygon]) -> dict[int, str]:
    """Label of each cell from the given room polygons (the cell each one overlaps most)."""
    if not plan.rooms or not cells:
        return {}
    tree = shapely.STRtree(cells)
    labels: dict[int, list[str]] = {}
    for room in plan.rooms:
        candidates = tree.query(room.polygon)
        if len(candidates) == 0:
            continue
        best = max(candidates, key=lambda k: cells[k].intersection(room.polygon).area)
        if cells[best].intersection(room.polygon).area > 0 and room.label:
            labels.setdefault(int(best), []).append(room.label)
    return {k: "+".join(sorted(set(v))) for k, v in labels.items()}


def _ground_truth_walls(planes: list[Plane], wall_material) -> tuple[GroundTruthWall, ...]:
    if len(planes) < 2:
        return ()
    centroids = np.array([p.centroid[:2] for p in planes])
    normals = np.array([p.normal_2d for p in planes])
    lengths = np.array([p.length for p in planes])
    segments = [LineString(p.segment) for p in planes]
    tree = shapely.STRtree(segments)
    a_idx, b_idx = tree.query(segments, predicate="dwithin", distance=MAX_WALL_THICKNESS)
    keep = a_idx < b_idx
    a_idx, b_idx = a_idx[keep], b_idx[keep]
    antiparallel = np.einsum("ij,ij->i", normals[a_idx], normals[b_idx]) < -ANTIPARALLEL_COS
    gap_ab = -np.einsum("ij,ij->i", centroids[b_idx] - centroids[a_idx], normals[a_idx])
    gap_ba = -np.einsum("ij,ij->i", centroids[a_idx] - centroids[b_idx], normals[b_idx])
    behind = (gap_ab > 0) & (gap_ab <= MAX_WALL_THICKNESS) & (gap_ba > 0)
    walls = []
    for a, b in zip(a_idx[antiparallel & behind], b_idx[antiparallel & behind]):
        fo = facing_overlap(centroids[a], normals[a], lengths[a], centroids[b], normals[b], lengths[b])
        if fo.overlap < MIN_OVERLAP:
            continue
        if not _is_wall_material(fo, normals[a], wall_material):
            continue
        walls.append((planes[a].id, planes[b].id, fo.centroid))
    walls.sort(key=lambda w: (w[0], w[1]))
    return tuple(GroundTruthWall(i, (a, b), (c[0], c[1])) for i, (a, b, c) in enumerate(walls))


def _is_wall_material(fo, normal_a: np.ndarray, wall_material) -> bool:
    """Whether the strip between two overlapping faces lies inside wall material. The strip is inset from each
    face by ``STRAIGHT_TOLERANCE`` (at most a quarter of the gap): a face is straight only to that tolerance, so
    its line may run a few millimetres into the free space (R2V draws a wall as rectangles a few mm off each
    other; the whole strip of a 0.13 m wall drawn 8 mm off is 94 % wall)."""
    t = tangent(normal_a)
    half_len, half_gap = 0.5 * fo.overlap, 0.5 * fo.gap - min(STRAIGHT_TOLERANCE, 0.25 * fo.gap)
    corners = [
        fo.centroid + su * half_len * t + sn * half_gap * normal_a for su, sn in ((-1, -1), (1, -1), (1, 1), (-1, 1))
    ]
    strip = Polygon(corners)
    if strip.area <= 0:
        return False
    # area minus the free part: GEOS can return an invalid intersection when strip edges lie on wall faces
    return strip.area - strip.difference(wall_material).area >= WALL_MATERIAL_SHARE * strip.area


def wall_region(face_a: Plane, face_b: Plane) -> tuple[np.ndarray, float, float]:
    """Where the two faces of a ground-truth wall overlap on the plan: face a's tangent t and the interval
    ``(lo, hi)`` of t·x that the overlap covers. Pieces of the faces that a front end saw reach into it or not
    (``reaches``): the overlap is judged on the plan, not on what was seen (docs/method.md §2)."""
    fo = facing_overlap(
        np.asarray(face_a.centroid[:2]),
        face_a.normal_2d,
        face_a.length,
        np.asarray(face_b.centroid[:2]),
        face_b.normal_2d,
        face_b.length,
    )
    t = tangent(face_a.normal_2d)
    middle = float(fo.centroid @ t)
    return t, middle - 0.5 * float(fo.overlap), middle + 0.5 * float(fo.overlap)


def reaches(span: tuple[float, float], region: tuple[np.ndarray, float, float]) -> bool:
    """Whether a piece seen over ``span`` (along the region's tangent) reaches into a wall's ``region``."""
    _, lo, hi = region
    return min(span[1], hi) - max(span[0], lo) > 0.0


def door_graph(plan: Floorplan, scene: Scene) -> nx.Graph:
    """Rooms as nodes, linked where an opening touches both: who can reach whom through doors."""
    graph = nx.Graph()
    if scene.ground_truth is None:
        return graph
    polygons = {r.id: Polygon(r.polygon) for r in scene.ground_truth.rooms}
    graph.add_nodes_from(polygons)
    ids = list(polygons)
    tree = shapely.STRtree([polygons[i] for i in ids])
    for opening in plan.openings:
        region = opening.region.buffer(0.01)
        touched = [ids[k] for k in tree.query(region, predicate="intersects")]
        for i in range(len(touched)):
            for j in range(i + 1, len(touched)):
                graph.add_edge(touched[i], touched[j])
    return graph


LARGE_ROOM_AREA = 25.0
"""Area (m²) from which a non-rectangular room counts as large."""
RIGHT_ANGLE_TOLERANCE = math.radians(3.0)


def room_shape(polygon) -> str:
    """Kind of a ground-truth room polygon, the row it is reported under.

    ``triangular`` (3 corners), ``rectangular`` (4 right-angled corners), ``l-shaped`` (6), ``eight-plane``
    (8, U and T rooms), ``large non-rectangular`` (any other non-rectangular room of at least
    ``LARGE_ROOM_AREA``), else ``other``.
    """
    ring = straight_ring(np.asarray(polygon, dtype=float))
    corners = len(ring)
    if corners == 4:
        edges = np.roll(ring, -1, axis=0) - ring
        cos = np.abs(np.sum(edges * np.roll(edges, -1, axis=0), 1)) / np.prod(
            np.linalg.norm([edges, np.roll(edges, -1, axis=0)], axis=2), 0
        )
        if np.all(cos < math.sin(RIGHT_ANGLE_TOLERANCE)):
            return "rectangular"
    named = {3: "triangular", 6: "l-shaped", 8: "eight-plane"}
    if corners in named:
        return named[corners]
    return "large non-rectangular" if Polygon(ring).area >= LARGE_ROOM_AREA else "other"

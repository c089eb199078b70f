"""A floor plan as a robot meets it: the wall surfaces a LiDAR hits, the space it can drive in, and the
ground-truth faces each surface belongs to (for evaluation only).

The wall material of the plan with its openings cut out is what a beam stops at; the edges of that
material are the *surfaces*. A surface that lies on a ground-truth face of docs/method.md §2 (a plane of
``derive_scene``) carries that face's id, so that every scan point knows which face it came from; a
surface that is no face (a door jamb, a wall end, a face towards the outside) carries ``NO_FACE``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from f3dsg.errors import InvalidInputError
from f3dsg.floorplan.ground_truth import derive_scene, free_space_cells
from f3dsg.floorplan.model import Floorplan
from f3dsg.scene import Scene

NO_FACE = -1
"""Face id of a surface (and of a scan point) that is on no ground-truth face."""
FACE_TOLERANCE = 0.01
"""Distance (m) within which a surface lies on a ground-truth face."""
FACING_COS = 0.99
"""Least cosine between a surface's normal and a face's normal for the surface to be part of the face."""


@dataclass(frozen=True)
class World:
    """What the simulator and the evaluation read of a floor plan.

    ``truth``: planes and ground truth of the plan (``derive_scene``); ``surfaces (S, 2, 2)``: wall surfaces,
    openings open, each ``(start, end)`` with the free space on its left; ``surface_faces (S,)``: the
    ``truth`` plane id each surface lies on, or ``NO_FACE``; ``free``: the region a robot may drive in (the
    rooms and the door passages between them, not the outside); ``cells``: the free-space cell of each
    ground-truth room id (``truth`` room ids index this list).
    """

    plan: Floorplan
    truth: Scene
    surfaces: np.ndarray
    surface_faces: np.ndarray
    free: shapely.Geometry
    cells: tuple[Polygon, ...]

    @classmethod
    def of(cls, plan: Floorplan) -> "World":
        truth = derive_scene(plan)
        cells, _ = free_space_cells(plan)
        material = plan.walls_union()
        openings = shapely.union_all([o.region for o in plan.openings]) if plan.openings else None
        solid = material if openings is None else material.difference(openings)
        surfaces = _surfaces(solid)
        if not len(surfaces):
            raise InvalidInputError("floor plan has no wall surfaces a LiDAR could see")
        passages = [] if openings is None else [material.intersection(openings)]
        free = shapely.union_all([*cells, *passages]).difference(solid) if cells else Polygon()
        return cls(plan, truth, surfaces, _faces_of(surfaces, truth), free, tuple(cells))


def _surfaces(solid) -> np.ndarray:
    """Edges of wall material ``(S, 2, 2)``, each with the free space on its left (material on its right)."""
    out = []
    for polygon in shapely.get_parts(solid):
        if not isinstance(polygon, Polygon) or polygon.is_empty:
            continue
        polygon = shapely.geometry.polygon.orient(polygon, sign=-1.0)  # material on the right of every ring
        for ring in (polygon.exterior, *polygon.interiors):
            points = np.asarray(ring.coords)
            edges = np.stack([points[:-1], points[1:]], axis=1)
            out.append(edges[np.linalg.norm(edges[:, 1] - edges[:, 0], axis=1) > 1e-9])
    return np.concatenate(out) if out else np.zeros((0, 2, 2))


def _faces_of(surfaces: np.ndarray, truth: Scene) -> np.ndarray:
    """The ground-truth face of each surface: the plane whose segment holds the surface's middle and whose
    normal points the way the surface faces."""
    faces = np.full(len(surfaces), NO_FACE, dtype=np.int64)
    if not truth.planes:
        return faces
    segments = [LineString(p.segment) for p in truth.planes]
    normals = np.array([p.normal_2d for p in truth.planes])
    ids = np.array([p.id for p in truth.planes])
    direction = surfaces[:, 1] - surfaces[:, 0]
    facing = np.stack([-direction[:, 1], direction[:, 0]], axis=1) / np.linalg.norm(direction, axis=1, keepdims=True)
    middles = shapely.points(surfaces.mean(axis=1))
    where, which = shapely.STRtree(segments).query(middles, predicate="dwithin", distance=FACE_TOLERANCE)
    agree = np.einsum("ij,ij->i", facing[where], normals[which]) > FACING_COS
    faces[where[agree]] = ids[which[agree]]
    return faces

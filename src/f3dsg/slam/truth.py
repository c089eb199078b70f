"""Ground truth of a robot's map: the plan's rooms and walls carried to the map planes through their faces.

A map plane belongs to the ground-truth face most of its points hit (``PlaneMap.face_of``); a ground-truth
room is the map planes of its faces; a ground-truth wall (faces a and b) is each pair of map planes on a and
b whose true extents (where their points really hit, not where the estimate puts them) reach into the part
of the faces that overlap on the plan, as for corrupted planes (``corruption``): a wall seen only in part is
still a wall, with the plan's centroid (docs/method.md §2). The ``oracle`` method runs these as its concepts.
"""

from __future__ import annotations

import numpy as np

from f3dsg.concepts.covariance import CLASSIC_VARIANCE
from f3dsg.concepts.detector import ConceptDiff, graph_changes
from f3dsg.floorplan.ground_truth import reaches, wall_region
from f3dsg.scene import Concept, ConceptGraph, GroundTruth, GroundTruthRoom, GroundTruthWall, Plane, Scene
from f3dsg.slam.frontend import PlaneMap
from f3dsg.slam.world import NO_FACE, World


def map_truth(world: World, plane_map: PlaneMap, planes: list[Plane]) -> GroundTruth:
    """Ground-truth rooms and walls over the map ``planes`` (docs/method.md §2, through the faces)."""
    faces = {p.id: plane_map.face_of(p.id) for p in planes}
    on_face: dict[int, list[int]] = {}
    for plane, face in faces.items():
        if face != NO_FACE:
            on_face.setdefault(face, []).append(plane)
    rooms = []
    for room in world.truth.ground_truth.rooms:
        members = sorted(p for face in room.planes for p in on_face.get(face, ()))
        if members:
            rooms.append(GroundTruthRoom(room.id, tuple(members), room.centroid, room.polygon))
    walls = []
    for wall in world.truth.ground_truth.walls:
        face_a, face_b = wall.planes
        region = wall_region(world.truth.plane(face_a), world.truth.plane(face_b))
        on_a, on_b = (
            [p for p in on_face.get(face, ()) if reaches(_true_span(plane_map, p, region[0]), region)]
            for face in wall.planes
        )
        walls += [(tuple(sorted((a, b))), wall.centroid) for a in on_a for b in on_b]
    walls.sort()
    return GroundTruth(tuple(rooms), tuple(GroundTruthWall(k, pair, c) for k, (pair, c) in enumerate(walls)))


def _true_span(plane_map: PlaneMap, plane: int, tangent: np.ndarray) -> tuple[float, float]:
    """Where a map plane's points really are along ``tangent``: ``(lo, hi)``."""
    along = [plane_map.true_ends[m] @ tangent for m in plane_map.members[plane]]
    values = np.concatenate(along)
    return float(values.min()), float(values.max())


class TrueConcepts:
    """The oracle's concept layer: the ground-truth rooms and walls of the current map, with the classic
    centroid (the mean of their planes) and full confidence; same interface as ``ConceptDetector``."""

    def __init__(self, world: World, plane_map: PlaneMap) -> None:
        self.world, self.plane_map = world, plane_map
        self.graph = ConceptGraph()

    def update(self, scene: Scene) -> ConceptDiff:
        planes = list(scene.planes)
        truth = map_truth(self.world, self.plane_map, planes)
        where = {p.id: np.asarray(p.centroid[:2]) for p in planes}
        classic = ((CLASSIC_VARIANCE, 0.0), (0.0, CLASSIC_VARIANCE))

        def concept(cid: int, members) -> Concept:
            centroid = np.mean([where[p] for p in members], axis=0)
            return Concept(cid, tuple(members), (float(centroid[0]), float(centroid[1])), classic, 1.0)

        rooms = tuple(concept(r.id, r.planes) for r in truth.rooms if len(r.planes) >= 2)
        walls = tuple(concept(_wall_id(w.planes), w.planes) for w in truth.walls)
        before, self.graph = self.graph, ConceptGraph(rooms, walls)
        return graph_changes(before, self.graph)


def _wall_id(pair: tuple[int, int]) -> int:
    """A wall's id from its two plane ids, so that it stays the same from step to step."""
    a, b = sorted(pair)
    return (a + b) * (a + b + 1) // 2 + b

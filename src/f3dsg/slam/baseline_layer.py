"""The baselines as a robot run's concept layer: S-Graphs+, Hydra and SghsGnn rooms and walls, and their factors.

Each concept step re-detects on the current map planes: S-Graphs+ and Hydra in the free space of the scans so far,
each scan put into the occupancy grid at its keyframe's estimate of that time (as voxblox integrates them). None
keeps anything from step to step, as in the original systems; a concept keeps its id while it keeps its planes,
so its factor stays in the backend until the baseline stops finding it. Factors, as each system's paper-era back
end has them: S-Graphs+ and SghsGnn rooms of 4 planes with S-Graphs' room factor, their corridors and SghsGnn's
walls with the classic factor; Hydra's rooms with the classic factor (Hydra itself adds none to a trajectory).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable, Sequence

import gtsam
import numpy as np

from f3dsg.baselines import FreeSpace, hydra_concepts, sghsgnn_concepts, sgraphs_concepts, sgraphs_room_factor
from f3dsg.baselines.sgraphs import ROOM_PLANES
from f3dsg.concepts.detector import MIN_PLANES, ConceptDiff, graph_changes
from f3dsg.factors import ConceptFactors, plane_key, room_key
from f3dsg.scene import Concept, ConceptGraph, Plane, Scene

SGRAPHS_ROOM_FACTOR = ("sgraphs", "sghsgnn")
"""Those whose 4-plane rooms take S-Graphs' room factor."""


class BaselineConcepts:
    """A baseline's concept layer, with the interface of ``ConceptDetector``: ``update(scene)`` gives the
    ``ConceptDiff`` against the previous step and ``graph`` holds the current concepts. ``free_space()`` is the
    free space of the run so far (read only by S-Graphs+ and Hydra)."""

    def __init__(self, method: str, free_space: Callable[[], FreeSpace] | None) -> None:
        self.method, self.free_space = method, free_space
        self.graph = ConceptGraph()
        self.ids: dict[tuple[str, tuple[int, ...]], int] = {}

    def detect(self, scene: Scene) -> ConceptGraph:
        if self.method == "sghsgnn":
            return sghsgnn_concepts(scene)
        if len(scene.planes) < MIN_PLANES:  # no free space to build for what cannot hold a room
            return ConceptGraph()
        find = sgraphs_concepts if self.method == "sgraphs" else hydra_concepts
        return find(scene, self.free_space())

    def update(self, scene: Scene) -> ConceptDiff:
        found = self.detect(scene)
        before, self.graph = (
            self.graph,
            ConceptGraph(self._named("room", found.rooms), self._named("wall", found.walls)),
        )
        return graph_changes(before, self.graph)

    def _named(self, kind: str, concepts: Sequence[Concept]) -> tuple[Concept, ...]:
        """The concepts with the id their planes had before, or a new one."""
        return tuple(replace(c, id=self.ids.setdefault((kind, c.planes), len(self.ids))) for c in concepts)


class BaselineFactors:
    """The factor of a baseline's room or wall, with the ``factor(kind, concept, planes)`` of ``ConceptFactors``."""

    def __init__(self, method: str, classic_variance: float) -> None:
        self.sgraphs_rooms = method in SGRAPHS_ROOM_FACTOR
        self.classic_variance = classic_variance
        self.classic = ConceptFactors("classic", classic_variance=classic_variance)

    def factor(self, kind: str, concept: Concept, planes: Sequence[Plane]) -> gtsam.CustomFactor:
        if self.sgraphs_rooms and kind == "room" and len(concept.planes) == ROOM_PLANES:
            return sgraphs_room_factor(
                room_key(concept.id), [plane_key(p) for p in concept.planes], self.classic_variance * np.eye(2)
            )
        return self.classic.factor(kind, concept, planes)

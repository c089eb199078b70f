"""Online replay: a scene revealed in an exploration-like order, fed to the online detector step by step.

The robot's order is modelled as a seeded walk through the ground-truth rooms (breadth-first over rooms
that share a wall, neighbours in random order); each room's planes are revealed in random order, a few
planes per step. Measured: community variance with and without temporal stabilization (the latter is
the same tracker with no confirmation, no memory and no smoothing), and for each room how many steps
pass between the step where two of its planes are known and the first step where a node covers it
(IoU ≥ 0.5 with its known planes).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace

import networkx as nx
import numpy as np

from f3dsg.concepts import CommunityTracker, DetectionSettings, TrackerSettings, observe
from f3dsg.concepts.detector import IncrementalState
from f3dsg.concepts.tracker import iou
from f3dsg.evaluate.detection import community_variance
from f3dsg.scene import Scene

UNSTABILIZED = replace(TrackerSettings(), confirm_hits=1, max_misses=0, beta=0.0, tau_sn=0.0)
"""The default tracker's matching with no confirmation, no memory and no smoothing."""
APPEAR_IOU = 0.5


def exploration_order(scene: Scene, seed: int = 0, per_step: tuple[int, int] = (2, 5)) -> list[list[int]]:
    """Plane ids revealed at each step (every plane once), rooms in a breadth-first walk."""
    rng = np.random.default_rng(seed)
    gt = scene.ground_truth
    room_of = {p: r.id for r in gt.rooms for p in r.planes}
    adjacency = nx.Graph()
    adjacency.add_nodes_from(r.id for r in gt.rooms)
    for w in gt.walls:
        a, b = (room_of.get(p) for p in w.planes)
        if a is not None and b is not None and a != b:
            adjacency.add_edge(a, b)
    planes_of = {r.id: list(r.planes) for r in gt.rooms}
    order, seen = [], set()
    rooms = [r.id for r in gt.rooms]
    for start in rng.permutation(rooms):
        if start in seen:
            continue
        queue = deque([start])
        seen.add(start)
        while queue:
            room = queue.popleft()
            order += [int(p) for p in rng.permutation(planes_of[room])]
            for nb in rng.permutation(list(adjacency.neighbors(room))):
                if nb not in seen:
                    seen.add(nb)
                    queue.append(nb)
    in_rooms = set(order)
    order += [p.id for p in scene.planes if p.id not in in_rooms]  # planes of no room come last
    steps, k = [], 0
    while k < len(order):
        n = int(rng.integers(per_step[0], per_step[1] + 1))
        steps.append(order[k : k + n])
        k += n
    return steps


def revealed_steps(model, scene: Scene, seed: int = 0, settings: DetectionSettings = DetectionSettings()):
    """Each step of the replay: the ids of the planes known so far, and one detection over them, as the
    online detector makes it (the graph and Sem-GAT's states carried from step to step, the same masks)."""
    planes = {p.id: p for p in scene.planes}
    carried = IncrementalState(model, settings)
    known: list[int] = []
    for revealed in exploration_order(scene, seed):
        known += revealed
        yield frozenset(known), observe(model, Scene(tuple(planes[i] for i in known)), settings, carried)


def known_truth(scene: Scene, known: frozenset[int]) -> tuple[dict[int, frozenset[int]], list[frozenset[int]]]:
    """The ground truth of what is known so far: rooms with at least 2 known planes, cut to them, by room
    id; walls whose planes are all known."""
    gt = scene.ground_truth
    rooms = {r.id: frozenset(r.planes) & known for r in gt.rooms}
    walls = [frozenset(w.planes) for w in gt.walls if set(w.planes) <= known]
    return {i: planes for i, planes in rooms.items() if len(planes) >= 2}, walls


def snapshot(nodes) -> dict[int, set[int]]:
    """A tracker's nodes as ``{track id: plane ids}``, what ``community_variance`` reads per step."""
    return {t.id: set(t.members) for t in nodes}


@dataclass(frozen=True)
class ReplayResult:
    steps: int
    variance_stabilized: float
    variance_unstabilized: float
    steps_to_appear: list[int]
    rooms_never_appeared: int


def replay(
    model,
    scene: Scene,
    seed: int = 0,
    settings: DetectionSettings = DetectionSettings(),
    tracking: TrackerSettings = TrackerSettings(),
) -> ReplayResult:
    """Feed the scene in exploration order to a stabilized and an unstabilized tracker (one detection per step)."""
    stabilized, raw = CommunityTracker(tracking), CommunityTracker(UNSTABILIZED)
    snapshots_s, snapshots_r = [], []
    known_twice: dict[int, int] = {}
    appeared: dict[int, int] = {}
    for step, (known, found) in enumerate(revealed_steps(model, scene, seed, settings)):
        stabilized.update(found.rooms)
        raw.update(found.rooms)
        snapshots_s.append(snapshot(stabilized.nodes()))
        snapshots_r.append(snapshot(raw.nodes()))
        for room, seen in known_truth(scene, known)[0].items():
            known_twice.setdefault(room, step)
            if room not in appeared and any(iou(seen, members) >= APPEAR_IOU for members in snapshots_s[-1].values()):
                appeared[room] = step
    delays = [appeared[r] - known_twice[r] for r in known_twice if r in appeared]
    return ReplayResult(
        steps=len(snapshots_s),
        variance_stabilized=community_variance(snapshots_s),
        variance_unstabilized=community_variance(snapshots_r),
        steps_to_appear=delays,
        rooms_never_appeared=len(known_twice) - len(delays),
    )

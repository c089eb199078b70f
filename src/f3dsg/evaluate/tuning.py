"""Choosing the detection thresholds on the validation split (never on test scenes).

Sem-GAT's MC probabilities are computed once per scene and graph order k; each setting of the grid then re-runs only
the cheap steps (confidence threshold, communities, wall checks) and is scored by the mean of the room
and wall plane-IoU over all validation scenes. Rooms are found once per distinct value of the settings
they read (``ROOM_SETTINGS``) and walls once per ``tau_e``, so the linkage's grid costs a sum, not a product.

The tracker settings are chosen the same way on online replays (``tune_tracker``): Sem-GAT runs once
per replay step, and each tracker setting re-runs only the tracking over the cached observations.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from tqdm import tqdm

from f3dsg.concepts.detector import ROOM_SETTINGS, DetectionSettings, found_rooms, found_walls
from f3dsg.concepts.pairs import confident_classes
from f3dsg.concepts.tracker import CommunityTracker, TrackerSettings
from f3dsg.evaluate.detection import EntityMetrics, community_variance, entity_metrics
from f3dsg.evaluate.replay import UNSTABILIZED, known_truth, revealed_steps, snapshot
from f3dsg.evaluate.result import Result
from f3dsg.graph import build_proximity_graph

K = (15, 20, 25, 30)
"""Graph orders tried: more neighbours give the linkage more pairs between the parts of a big room, and
each costs time (Sem-GAT's work grows with the edges)."""
TAU_E = (0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85)
RESOLUTION = (1.0, 1.25, 1.5, 1.75, 2.0, 2.25, 2.5, 2.75, 3.0, 3.5, 4.0)
LINKAGE = (0.1, 0.125, 0.15, 0.175, 0.2, 0.225, 0.25, 0.275, 0.3, 0.325, 0.35, 0.375, 0.4, 0.425, 0.45, 0.5)
WALL_OVERLAPS = (0.3, 0.1, 0.0, -0.25, -0.5, -1.0, -1.5, -2.0, -3.0)
"""Least signed overlap of a wall's two faces (m): from the ground truth's 0.3 m to faces 3 m apart."""
SPREAD_FLOOR = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, math.inf)
"""ε of the linkage's pair weights; ``math.inf`` weighs every pair alike."""
ROOM_GRIDS = {"linkage": LINKAGE, "spread_floor": SPREAD_FLOOR, "resolution": RESOLUTION}
"""The grid of each setting that shapes rooms; a method's knobs are the ones it reads (``ROOM_SETTINGS``)
besides ``tau_e``, which is gridded for every method, and the first is the one plotted."""
TIE = 0.002
"""Settings whose score is within this of the best count as tied: for detection the smallest k (the
fastest) wins, for the tracker the lowest community variance."""


@dataclass(frozen=True)
class GridPoint:
    """One setting of a tuning grid and its validation scores: room and wall plane-IoU, and for the tracker the
    room community variance and whether it is below the unstabilized tracker's."""

    values: dict[str, Any]
    """The gridded fields and their values here (the others keep the base settings)."""
    rooms_iou: float
    walls_iou: float
    variance: float | None = None
    admissible: bool = True

    @property
    def score(self) -> float:
        """What the grid maximises: the mean of the room and wall IoU."""
        return 0.5 * (self.rooms_iou + self.walls_iou)

    def row(self) -> dict[str, Any]:
        """The point as one flat record of the ``--grid`` file."""
        tracked = {} if self.variance is None else {"variance": self.variance, "admissible": self.admissible}
        return {**self.values, "rooms_iou": self.rooms_iou, "walls_iou": self.walls_iou, "score": self.score, **tracked}

    def __str__(self) -> str:
        values = "  ".join(f"{name} {value:g}" for name, value in self.values.items())
        tracked = "" if self.variance is None else f"  variance {self.variance:.2f}"
        return f"{values}  rooms IoU {self.rooms_iou:.3f}  walls IoU {self.walls_iou:.3f}{tracked}" + (
            "" if self.admissible else "  (not admissible)"
        )


@dataclass(frozen=True)
class DetectionTuning(Result):
    """``tune_detection``'s grid, in grid order, and its choice."""

    knobs: tuple[str, ...]
    """The room knobs gridded besides ``k``, ``tau_e`` and ``wall_overlap``."""
    grid: tuple[GridPoint, ...]
    best: GridPoint
    settings: DetectionSettings
    """The base settings at the best point."""

    def __str__(self) -> str:
        lines = [str(point) for point in sorted(self.grid, key=lambda p: -p.score)[:10]]
        for k in sorted({point.values["k"] for point in self.grid}):
            lines.append(f"best at {max((p for p in self.grid if p.values['k'] == k), key=lambda p: p.score)}")
        return "\n".join([*lines, f"best: {self.best}"])


def tune_detection(
    model,
    scenes,
    base: DetectionSettings = DetectionSettings(),
    ks: tuple[int, ...] = K,
    tie: float = TIE,
    progress: bool = True,
) -> DetectionTuning:
    """Grid over the graph order ``k`` × ``tau_e`` × the walls' least overlap × the room knobs of ``base.rooms``
    (the linkage threshold and ε, or the modularity resolution); scores every setting by its room / wall IoU
    and chooses the smallest ``k`` among the settings within ``tie`` of the best score, then its best score."""
    knobs = {name: ROOM_GRIDS[name] for name in ROOM_SETTINGS[base.rooms] if name != "tau_e"}
    points = []
    for k in ks:
        cached = []
        for scene in tqdm(scenes, desc=f"validation MC passes, k = {k}", unit="scene", disable=not progress):
            graph = build_proximity_graph(scene, k=k)
            cached.append(
                (
                    scene,
                    scene.arrays(),
                    graph.pair_index,
                    model.monte_carlo_probabilities(graph, passes=base.passes, seed=base.seed, sampled=base.sampled),
                )
            )
        rooms_iou_at, walls_iou_at = {}, {}
        grid = list(itertools.product(TAU_E, WALL_OVERLAPS, *knobs.values()))
        for tau_e, wall_overlap, *values in tqdm(grid, desc=f"settings, k = {k}", unit="setting", disable=not progress):
            room_knobs = dict(zip(knobs, values))
            settings = replace(base, k=k, tau_e=tau_e, wall_overlap=wall_overlap, **room_knobs)
            rooms_key = tuple(getattr(settings, name) for name in ROOM_SETTINGS[settings.rooms])
            if rooms_key not in rooms_iou_at:
                rooms_iou_at[rooms_key] = _pooled_iou(cached, settings, "rooms")
            if (tau_e, wall_overlap) not in walls_iou_at:
                walls_iou_at[tau_e, wall_overlap] = _pooled_iou(cached, settings, "walls")
            gridded = {"k": k, "tau_e": tau_e, "wall_overlap": wall_overlap, **room_knobs}
            points.append(GridPoint(gridded, rooms_iou_at[rooms_key], walls_iou_at[tau_e, wall_overlap]))
    best = _tied_best(points, tie, key=lambda p: (p.values["k"], -p.score))
    return DetectionTuning(tuple(knobs), tuple(points), best, replace(base, **best.values))


def _pooled_iou(cached: list[tuple], settings: DetectionSettings, kind: str) -> float:
    """Plane-IoU of the ``kind`` (rooms or walls) found at ``settings``, counts pooled over the cached scenes."""
    counts = EntityMetrics()
    for scene, arrays, pair_index, probabilities in cached:
        classes = confident_classes(probabilities, pair_index, settings.tau_e)
        if kind == "rooms":
            found, truth = found_rooms(arrays, classes, settings), scene.ground_truth.rooms
        else:
            found, truth = found_walls(arrays, classes, settings), scene.ground_truth.walls
        entity_metrics([f[0] for f in found], [t.planes for t in truth], counts)
    return counts.total.iou


def _tied_best(points: list[GridPoint], tie: float, key) -> GridPoint:
    """The point that ``key`` ranks first among those whose score is within ``tie`` of the best."""
    top = max(p.score for p in points)
    return min((p for p in points if p.score >= top - tie), key=key)


def plot_detection_grid(result: DetectionTuning, path) -> None:
    """Validation room IoU against the first room knob, one line per graph order k (each point at its best
    ``tau_e`` and other knobs), the chosen setting ringed: how much each k buys and how flat the choice is."""
    from matplotlib.figure import Figure

    from f3dsg.plotting import save_figure

    knobs, best = result.knobs, result.best.values
    knob = knobs[0]
    fig = Figure(figsize=(7, 4.5))
    ax = fig.subplots()
    for k in sorted({p.values["k"] for p in result.grid}):
        at_k = [p for p in result.grid if p.values["k"] == k]
        values = sorted({p.values[knob] for p in at_k})
        rooms = [max(p.rooms_iou for p in at_k if p.values[knob] == v) for v in values]
        ax.plot(values, rooms, marker="o", label=f"k = {k}")
    ax.plot(
        [best[knob]],
        [result.best.rooms_iou],
        marker="o",
        markersize=14,
        fillstyle="none",
        color="black",
        linestyle="none",
        label=f"chosen: k = {best['k']}, " + ", ".join(f"{n} {best[n]:g}" for n in knobs),
    )
    ax.set_xlabel(f"{knob} threshold" if knob == "linkage" else knob)
    ax.set_ylabel("validation room plane-IoU")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path)


TAU_J = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
CONFIRM_HITS = (2, 3)
"""Not 1: new tracks are tentative by design (a community seen once never becomes a node), whatever it costs in IoU."""
MAX_MISSES = (1, 2, 3)
"""Not 0: a room missed for one step keeps its id by design (retiring it at once scored 0.9140 against
0.9138, both within the tie)."""
BETA = (0.0, 0.25, 0.5, 0.75)
TAU_SN = (0.0, 0.1, 0.3, 0.5)


def replay_observations(model, scene, seed: int = 0, settings: DetectionSettings = DetectionSettings()) -> list[tuple]:
    """The steps of ``evaluate.replay.replay`` once: ``(observation, rooms known so far, walls known so far)`` per step.

    Sem-GAT runs here only; any tracker setting can then be replayed on these observations.
    """
    steps = []
    for known, found in revealed_steps(model, scene, seed, settings):
        rooms, walls = known_truth(scene, known)
        steps.append((found, list(rooms.values()), walls))
    return steps


def track_replay(
    steps: list[tuple], tracking: TrackerSettings, rooms: EntityMetrics, walls: EntityMetrics, memo: dict | None = None
) -> float:
    """Run the room and wall trackers over one replay's cached steps; adds every step's node-vs-truth counts
    to ``rooms`` / ``walls`` and returns the room community variance (as ``replay`` measures it). ``memo``
    (one dict per replay) keeps each step's counts, since the same node sets recur across settings."""
    room_tracks, wall_tracks = CommunityTracker(tracking), CommunityTracker(tracking)
    snapshots = []
    for k, (found, true_rooms, true_walls) in enumerate(steps):
        room_tracks.update(found.rooms)
        wall_tracks.update(found.walls)
        room_nodes, wall_nodes = room_tracks.nodes(), wall_tracks.nodes()
        snapshots.append(snapshot(room_nodes))
        for nodes, truth, into, kind in ((room_nodes, true_rooms, rooms, 0), (wall_nodes, true_walls, walls, 1)):
            predicted = [t.members for t in nodes]
            key = (k, kind, tuple(sorted(tuple(sorted(m)) for m in predicted)))  # a multiset: duplicates count
            counts = memo.get(key) if memo is not None else None
            if counts is None:
                one = entity_metrics(predicted, truth)
                counts = (one.total.tp, one.total.fp, one.total.fn)
                if memo is not None:
                    memo[key] = counts
            into.total.add(*counts)
    return community_variance(snapshots)


@dataclass(frozen=True)
class TrackerTuning(Result):
    """``tune_tracker``'s grid, in grid order, the unstabilized tracker on the same replays, and the choice
    (None when no setting is admissible)."""

    grid: tuple[GridPoint, ...]
    unstabilized: GridPoint
    best: GridPoint | None
    settings: TrackerSettings | None
    replays: int
    steps: int

    def __str__(self) -> str:
        u = self.unstabilized
        lines = [
            f"{self.replays} replays, {self.steps} steps; unstabilized: rooms IoU {u.rooms_iou:.3f}  "
            f"walls IoU {u.walls_iou:.3f}  community variance {u.variance:.2f}"
        ]
        ranked = sorted(self.grid, key=lambda p: (not p.admissible, -p.score, p.variance))
        lines += [f"  {point}" for point in ranked[:10]]
        return "\n".join([*lines, f"best: {self.best or 'none admissible'}"])


def tune_tracker(
    model,
    scenes,
    settings: DetectionSettings = DetectionSettings(),
    grid: dict | None = None,
    tie: float = TIE,
    progress: bool = True,
) -> TrackerTuning:
    """Grid over the ``TrackerSettings`` on online replays of ``scenes`` (replay seed = the scene's index).

    Each scene is replayed in exploration order (``evaluate.replay``) with Sem-GAT run once per step; each
    setting then re-runs only the tracking. Score: the mean of room and wall plane-IoU of the tracked nodes
    against the ground truth known at each step (rooms cut to their known planes, at least 2; walls whose
    planes are all known), counts pooled over every step of every replay. Admissible: the mean room
    community variance is below the unstabilized tracker's (``replay.UNSTABILIZED``) on the same
    observations. Best: the admissible setting of least variance among those within ``tie`` of the best score.
    ``grid`` maps field names to candidate values (default: ``TAU_J`` … ``TAU_SN``).
    """
    grid = grid or {
        "tau_j": TAU_J,
        "confirm_hits": CONFIRM_HITS,
        "max_misses": MAX_MISSES,
        "beta": BETA,
        "tau_sn": TAU_SN,
    }
    replays = [
        replay_observations(model, scene, seed=k, settings=settings)
        for k, scene in enumerate(tqdm(scenes, desc="validation replays", unit="scene", disable=not progress))
    ]
    memos = [{} for _ in replays]

    def scored(tracking: TrackerSettings, ceiling: float = math.inf) -> GridPoint:
        """``tracking`` replayed; admissible when its community variance is below ``ceiling``."""
        rooms, walls = EntityMetrics(), EntityMetrics()
        variance = (
            float(np.mean([track_replay(steps, tracking, rooms, walls, memo) for steps, memo in zip(replays, memos)]))
            if replays
            else 0.0
        )
        return GridPoint(asdict(tracking), rooms.total.iou, walls.total.iou, variance, variance < ceiling)

    unstabilized = scored(UNSTABILIZED)
    names = list(grid)
    points = [
        scored(TrackerSettings(**dict(zip(names, values))), ceiling=unstabilized.variance)
        for values in tqdm(
            list(itertools.product(*grid.values())), desc="tracker grid", unit="setting", disable=not progress
        )
    ]
    admissible = [p for p in points if p.admissible]
    best = _tied_best(admissible, tie, key=lambda p: (p.variance, -p.score)) if admissible else None
    return TrackerTuning(
        tuple(points),
        unstabilized,
        best,
        TrackerSettings(**best.values) if best else None,
        len(replays),
        sum(len(s) for s in replays),
    )

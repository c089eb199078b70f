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
from dataclasses import asdict, replace

import numpy as np
from tqdm import tqdm

from f3dsg.concepts.detector import ROOM_SETTINGS, DetectionSettings, found_rooms, found_walls
from f3dsg.concepts.pairs import confident_classes
from f3dsg.concepts.tracker import CommunityTracker, TrackerSettings
from f3dsg.evaluate.detection import EntityMetrics, community_variance, entity_metrics
from f3dsg.evaluate.replay import UNSTABILIZED, known_truth, revealed_steps, snapshot
from f3dsg.graph import build_proximity_graph

K = (15, 20, 25, 30)
"""Graph orders tried: more neighbours give the linkage more pairs between the parts of a big room, and
each costs time (Sem-GAT's work grows with the edges)."""
TAU_E = (0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85)
RESOLUTION = (1.0, 1.25, 1.5, 1.75, 2.0, 2.25, 2.5, 2.75, 3.0, 3.5, 4.0)
LINKAGE = (0.1, 0.125, 0.15, 0.175, 0.2, 0.225, 0.25, 0.275, 0.3, 0.325, 0.35, 0.375, 0.4, 0.425, 0.45, 0.5)
WALL_OVERLAPS = (0.3, 0.1, 0.0, -0.25, -0.5, -1.0)
"""Least signed overlap of a wall's two faces (m): from the ground truth's 0.3 m to faces 1 m apart."""
SPREAD_FLOOR = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, math.inf)
"""ε of the linkage's pair weights; ``math.inf`` weighs every pair alike."""
ROOM_GRIDS = {"linkage": LINKAGE, "spread_floor": SPREAD_FLOOR, "resolution": RESOLUTION}
"""The grid of each setting that shapes rooms; a method's knobs are the ones it reads (``ROOM_SETTINGS``)
besides ``tau_e``, which is gridded for every method, and the first is the one plotted."""
TIE = 0.002
"""Settings whose score is within this of the best count as tied: for detection the smallest k (the
fastest) wins, for the tracker the lowest community variance."""


def tune_detection(
    model,
    scenes,
    base: DetectionSettings = DetectionSettings(),
    ks: tuple[int, ...] = K,
    tie: float = TIE,
    progress: bool = True,
) -> dict:
    """Grid over the graph order ``k`` × ``tau_e`` × the walls' least overlap × the room knobs of ``base.rooms``
    (the linkage threshold and ε, or the modularity resolution); returns every setting's room / wall IoU and
    the best one: the smallest ``k`` among the settings within ``tie`` of the best score, then its best score."""
    knobs = {name: ROOM_GRIDS[name] for name in ROOM_SETTINGS[base.rooms] if name != "tau_e"}
    rows = []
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
        rooms_iou, walls_iou = {}, {}
        grid = list(itertools.product(TAU_E, WALL_OVERLAPS, *knobs.values()))
        for tau_e, wall_overlap, *values in tqdm(grid, desc=f"settings, k = {k}", unit="setting", disable=not progress):
            room_knobs = dict(zip(knobs, values))
            settings = replace(base, k=k, tau_e=tau_e, wall_overlap=wall_overlap, **room_knobs)
            rooms_key = tuple(getattr(settings, name) for name in ROOM_SETTINGS[settings.rooms])
            if rooms_key not in rooms_iou:
                rooms_iou[rooms_key] = _pooled_iou(cached, settings, "rooms")
            if (tau_e, wall_overlap) not in walls_iou:
                walls_iou[tau_e, wall_overlap] = _pooled_iou(cached, settings, "walls")
            rooms, walls = rooms_iou[rooms_key], walls_iou[tau_e, wall_overlap]
            rows.append(
                {
                    "k": k,
                    "tau_e": tau_e,
                    "wall_overlap": wall_overlap,
                    **room_knobs,
                    "rooms_iou": rooms,
                    "walls_iou": walls,
                    "score": 0.5 * (rooms + walls),
                }
            )
    best = _tied_best(rows, tie, key=lambda r: (r["k"], -r["score"]))
    return {"grid": rows, "best": best, "knobs": list(knobs)}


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


def _tied_best(rows: list[dict], tie: float, key) -> dict:
    """The row that ``key`` ranks first among those whose score is within ``tie`` of the best."""
    top = max(r["score"] for r in rows)
    return min((r for r in rows if r["score"] >= top - tie), key=key)


def plot_detection_grid(result: dict, path) -> None:
    """Validation room IoU against the first room knob, one line per graph order k (each point at its best
    ``tau_e`` and other knobs), the chosen setting ringed: how much each k buys and how flat the choice is."""
    from matplotlib.figure import Figure

    from f3dsg.plotting import save_figure

    knobs, best = result["knobs"], result["best"]
    knob = knobs[0]
    fig = Figure(figsize=(7, 4.5))
    ax = fig.subplots()
    for k in sorted({r["k"] for r in result["grid"]}):
        values = sorted({r[knob] for r in result["grid"] if r["k"] == k})
        rooms = [max(r["rooms_iou"] for r in result["grid"] if r["k"] == k and r[knob] == v) for v in values]
        ax.plot(values, rooms, marker="o", label=f"k = {k}")
    ax.plot(
        [best[knob]],
        [best["rooms_iou"]],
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


def tune_tracker(
    model,
    scenes,
    settings: DetectionSettings = DetectionSettings(),
    grid: dict | None = None,
    tie: float = TIE,
    progress: bool = True,
) -> dict:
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

    def score(tracking: TrackerSettings) -> dict:
        rooms, walls = EntityMetrics(), EntityMetrics()
        variance = (
            float(np.mean([track_replay(steps, tracking, rooms, walls, memo) for steps, memo in zip(replays, memos)]))
            if replays
            else 0.0
        )
        return {
            "rooms_iou": rooms.total.iou,
            "walls_iou": walls.total.iou,
            "score": 0.5 * (rooms.total.iou + walls.total.iou),
            "variance": variance,
        }

    unstabilized = score(UNSTABILIZED)
    names = list(grid)
    rows = []
    for values in tqdm(
        list(itertools.product(*grid.values())), desc="tracker grid", unit="setting", disable=not progress
    ):
        tracking = TrackerSettings(**dict(zip(names, values)))
        row = {**asdict(tracking), **score(tracking)}
        row["admissible"] = row["variance"] < unstabilized["variance"]
        rows.append(row)
    admissible = [r for r in rows if r["admissible"]]
    best = None
    if admissible:
        best = _tied_best(admissible, tie, key=lambda r: (r["variance"], -r["score"]))
    return {
        "grid": rows,
        "best": best,
        "unstabilized": unstabilized,
        "replays": len(replays),
        "steps": sum(len(s) for s in replays),
    }

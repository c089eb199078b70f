"""Choosing the detection thresholds on the validation split (never on test scenes).

Sem-GAT's MC probabilities are computed once per scene; each setting of the grid then re-runs only
the cheap steps (confidence threshold, communities, wall checks) and is scored by the mean of the room
and wall plane-IoU over all validation scenes.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

from tqdm import tqdm

from f3dsg.concepts.detector import DetectionSettings, concepts_from_probabilities
from f3dsg.evaluate.detection import EntityMetrics, entity_metrics
from f3dsg.graph import build_proximity_graph

TAU_E = (0.5, 0.6, 0.7, 0.8)
RESOLUTION = (1.0, 1.5, 2.0, 3.0, 4.0)


def tune_detection(model, scenes, base: DetectionSettings = DetectionSettings(), progress: bool = True) -> dict:
    """Grid over ``tau_e`` × ``resolution``; returns every setting's room / wall IoU and the best one."""
    cached = []
    for scene in tqdm(scenes, desc="validation MC passes", unit="scene", disable=not progress):
        graph = build_proximity_graph(scene, k=base.k)
        cached.append((scene, graph.pair_index, model.monte_carlo_probabilities(graph, passes=base.passes, seed=base.seed)))
    rows = []
    for tau_e, resolution in itertools.product(TAU_E, RESOLUTION):
        settings = replace(base, tau_e=tau_e, resolution=resolution)
        rooms, walls = EntityMetrics(), EntityMetrics()
        for scene, pair_index, probabilities in cached:
            found = concepts_from_probabilities(scene, pair_index, probabilities, settings)
            entity_metrics([r[0] for r in found.rooms], [r.planes for r in scene.ground_truth.rooms], rooms)
            entity_metrics([w[0] for w in found.walls], [w.planes for w in scene.ground_truth.walls], walls)
        rows.append({"tau_e": tau_e, "resolution": resolution, "rooms_iou": rooms.total.iou, "walls_iou": walls.total.iou,
                     "score": 0.5 * (rooms.total.iou + walls.total.iou)})
    best = max(rows, key=lambda r: r["score"])
    return {"grid": rows, "best": best}

"""The geometric baseline (and the proof that corrupted sets are hard), and the exploration order."""

from __future__ import annotations

import pytest

from f3dsg.baselines import geometric_concepts
from f3dsg.corruption import corrupt
from f3dsg.evaluate.detection import evaluate_graph
from f3dsg.evaluate.replay import exploration_order
from f3dsg.floorplan import derive_scene
from f3dsg.floorplan.synthetic import generate_floorplan


@pytest.mark.parametrize("environment", ["rect", "l-shaped", "triangular"])
def test_the_corner_rule_solves_clean_planes_but_not_corrupted_ones(environment):
    clean = derive_scene(generate_floorplan(environment))
    on_clean = evaluate_graph(clean, geometric_concepts(clean))
    on_corrupted = evaluate_graph(
        corrupt(clean, "frontend", seed=2), geometric_concepts(corrupt(clean, "frontend", seed=2))
    )
    assert on_clean["rooms"].total.iou > 0.99 and on_clean["walls"].total.iou > 0.99
    assert on_corrupted["rooms"].total.iou < 0.6


def test_exploration_reveals_every_plane_once_room_by_room():
    scene = corrupt(derive_scene(generate_floorplan("rect")), "frontend", seed=0)
    steps = exploration_order(scene, seed=3)
    revealed = [p for step in steps for p in step]
    assert sorted(revealed) == sorted(p.id for p in scene.planes)
    assert all(2 <= len(s) <= 5 for s in steps[:-1])
    room_of = {p: r.id for r in scene.ground_truth.rooms for p in r.planes}
    visits = [room_of[p] for p in revealed if p in room_of]
    # rooms come one after another: each room's planes are contiguous in the order
    assert len([k for k in range(1, len(visits)) if visits[k] != visits[k - 1]]) == len(set(visits)) - 1
    assert exploration_order(scene, seed=3) == steps

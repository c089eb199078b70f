"""SghsGnn: its graph and inputs, the cycle rules on hand-made plans, its classifiers, and a tiny training."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import centreline_plan
from f3dsg.baselines.sghsgnn import (
    KNN_NEIGHBOURS,
    LENGTH_RANGE,
    cycle_rooms,
    sghsgnn_concepts,
    sghsgnn_graph,
)
from f3dsg.baselines.sgraphs import PlaneSet
from f3dsg.datasets import LabelledScene
from f3dsg.evaluate.detection import evaluate_graph
from f3dsg.floorplan import derive_scene, generate_floorplan
from f3dsg.graph import SAME_ROOM, SAME_WALL, pair_labels
from f3dsg.models.loading import load_sghsgnn
from f3dsg.scene import ConceptGraph, Plane, Scene
from f3dsg.training.sghsgnn import SghsGnnTraining, pair_f1, sghsgnn_graphs, train_classifier


def _box(x0, y0, x1, y1):
    return [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]


ONE_ROOM = lambda: derive_scene(centreline_plan(_box(0, 0, 4, 5)))  # noqa: E731
L_ROOM = lambda: derive_scene(  # noqa: E731
    centreline_plan(
        [((0, 0), (8, 0)), ((8, 0), (8, 4)), ((8, 4), (4, 4)), ((4, 4), (4, 8)), ((4, 8), (0, 8)), ((0, 8), (0, 0))]
    )
)


class TruthClassifier(torch.nn.Module):
    """A perfect pair classifier of one class (logit ±10 from the scene's ground truth): isolates the rules."""

    def __init__(self, scene: Scene, label: int) -> None:
        super().__init__()
        self.labels = pair_labels(sghsgnn_graph(scene), scene) == label

    def forward(self, x, edge_index, edge_attr, pair_edges):
        return torch.where(self.labels, 10.0, -10.0)


def _truth_concepts(scene: Scene) -> ConceptGraph:
    return sghsgnn_concepts(scene, TruthClassifier(scene, SAME_ROOM), TruthClassifier(scene, SAME_WALL))


def test_the_graph_links_each_plane_to_its_nearest_with_the_original_inputs():
    scene = derive_scene(generate_floorplan("rect", seed=3))
    graph = sghsgnn_graph(scene)
    n = len(scene.planes)
    assert graph.x.shape == (n, 3) and graph.edge_attr.shape == (graph.edge_index.shape[1], 3)
    degree = np.bincount(graph.pair_index.numpy().reshape(-1), minlength=n)
    assert degree.min() >= min(KNN_NEIGHBOURS, n - 1)
    arrays = scene.arrays()
    assert np.allclose(graph.x[:, 0].numpy(), (arrays["lengths"] - LENGTH_RANGE[0]) / np.ptp(LENGTH_RANGE), atol=1e-6)
    assert np.allclose(graph.x[:, 1:].numpy(), arrays["normals"], atol=1e-6)
    forward, backward = graph.pair_edges
    assert torch.equal(graph.edge_index[:, forward], graph.edge_index[:, backward].flip(0))
    assert torch.allclose(graph.edge_attr[forward, 0], graph.edge_attr[backward, 0])  # one distance, both ways
    assert torch.allclose(graph.edge_attr[forward, 1:] - 0.5, -(graph.edge_attr[backward, 1:] - 0.5), atol=1e-6)


def test_a_four_wall_room_is_one_room_at_its_centre_and_its_walls_pair_up():
    scene = derive_scene(centreline_plan(_box(0, 0, 4, 5) + _box(4, 0, 8, 5), doors=[((4, 2), (4, 2.9))]))
    graph = _truth_concepts(scene)
    metrics = evaluate_graph(scene, graph)
    assert metrics["rooms"].total.iou == 1.0 and metrics["walls"].total.iou == 1.0
    centres = sorted(r.centroid for r in graph.rooms)
    assert np.allclose(centres, [(2.0, 2.5), (6.0, 2.5)], atol=1e-6)


def test_an_l_shaped_room_is_never_one_room():
    """SghsGnn's limitation: its rooms have 4 planes (or a corridor 2), an L has 6."""
    scene = L_ROOM()
    graph = _truth_concepts(scene)
    assert all(len(r.planes) in (2, 4) for r in graph.rooms)
    assert evaluate_graph(scene, graph)["rooms"].total.recall < 1.0


def test_three_planes_of_a_cycle_make_a_corridor_of_the_parallel_two():
    planes = PlaneSet.of(
        Scene(
            (
                Plane(0, (0.0, 1.0, 1.0), (1.0, 0.0, 0.0), 2.0),
                Plane(1, (3.0, 1.0, 1.0), (-1.0, 0.0, 0.0), 2.0),
                Plane(2, (1.5, 0.0, 1.0), (0.0, 1.0, 0.0), 3.0),
            )
        )
    )
    rows, centre = cycle_rooms(np.array([[0, 1], [1, 2], [0, 2]]), planes)[0]
    assert rows == [0, 1] and np.allclose(centre, (1.5, 1.0))
    assert cycle_rooms(np.array([[0, 1]]), planes) == []


def test_the_most_supported_four_set_wins_and_its_planes_are_used():
    """Of two overlapping 4-sets, the one more cycles give (all six pairs: three cycles) is taken; the other is
    dropped for sharing planes with it."""
    box = ONE_ROOM()
    extra = Plane(9, (2.0, 2.5, 1.0), (1.0, 0.0, 0.0), 1.0)
    scene = Scene((*box.planes, extra))
    planes = PlaneSet.of(scene)
    clique = [[a, b] for a in range(4) for b in range(a + 1, 4)]
    rooms = cycle_rooms(np.array(clique + [[4, 0], [4, 2]]), planes)
    assert [sorted(r) for r, _ in rooms] == [[0, 1, 2, 3]]


def test_tiny_inputs_give_an_empty_graph():
    assert sghsgnn_concepts(Scene(())) == ConceptGraph()
    assert sghsgnn_concepts(Scene((Plane(0, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0), 2.0),))) == ConceptGraph()


def test_the_shipped_classifiers_find_the_rooms_of_a_rectangular_plan():
    scene = derive_scene(generate_floorplan("rect", seed=11))
    graph = sghsgnn_concepts(scene)
    graph.check_planes(scene)
    assert evaluate_graph(scene, graph)["rooms"].total.iou >= 0.5
    assert load_sghsgnn("room") is load_sghsgnn("room")  # loaded once per process


def test_a_tiny_training_learns_same_room_pairs():
    """Seconds of training on five rectangular plans: validation F1 near 0.98 (0 before training)."""
    scenes = [LabelledScene("rect", derive_scene(generate_floorplan("rect", seed=s))) for s in range(6)]
    graphs = sghsgnn_graphs(scenes)
    settings = SghsGnnTraining(epochs=40, patience=40, batch_size=1, learning_rate=3e-3)
    model, history = train_classifier("room", graphs[:5], graphs[5:], settings, progress=False)
    assert history["train_loss"][-1] < 0.5 * history["train_loss"][0]
    assert pair_f1(model, graphs[5:], "room")["f1"] > 0.8


def test_a_checkpoint_for_the_other_kind_is_refused(tmp_path):
    from f3dsg.errors import InvalidInputError
    from f3dsg.models.loading import save_checkpoint
    from f3dsg.models.sghsgnn import SghsGnn

    model = SghsGnn(hidden=4, heads=1, decoder=(4,))
    path = save_checkpoint(model, tmp_path / "wall.pt", {}, {}, kind="wall")
    assert load_sghsgnn("wall", path).config["hidden"] == 4
    with pytest.raises(InvalidInputError, match="for 'wall', not for 'room'"):
        load_sghsgnn("room", path)

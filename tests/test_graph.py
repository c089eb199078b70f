"""Proximity graph: k-NN pairs, invariant features, labels from the ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import centreline_plan
from f3dsg import graph
from f3dsg.corruption import corrupt
from f3dsg.floorplan import derive_scene
from f3dsg.graph import (
    SAME_ROOM,
    SAME_WALL,
    build_proximity_graph,
    graph_recall,
    knn_pairs,
    pair_crossings,
    pair_features,
    pair_labels,
    proximity_pairs,
    unique_pairs,
)
from f3dsg.scene import Scene


@pytest.fixture
def office_scene():
    outline = [((0, 0), (12, 0)), ((12, 0), (12, 6)), ((12, 6), (0, 6)), ((0, 6), (0, 0))]
    inner = [((0, 2), (12, 2)), ((4, 2), (4, 6)), ((8, 2), (8, 6))]
    return corrupt(derive_scene(centreline_plan(outline + inner)), "frontend", seed=5)


def test_features_are_invariant_to_rigid_motion(office_scene):
    rng = np.random.default_rng(0)
    g0 = build_proximity_graph(office_scene, k=6)
    for _ in range(5):
        moved = office_scene.transformed(rng.uniform(-np.pi, np.pi), rng.uniform(-50, 50, size=2))
        g1 = build_proximity_graph(moved, k=6)
        assert np.array_equal(g0.pair_index.numpy(), g1.pair_index.numpy())
        assert np.allclose(g0.edge_attr.numpy(), g1.edge_attr.numpy(), atol=1e-5)
        assert np.allclose(g0.x.numpy(), g1.x.numpy(), atol=1e-6)


def test_pairs_are_unordered_with_both_directions(office_scene):
    g = build_proximity_graph(office_scene, k=4)
    pairs = g.pair_index.numpy()
    assert (pairs[0] < pairs[1]).all()
    fwd, bwd = g.pair_edges.numpy()
    assert np.array_equal(g.edge_index.numpy()[:, fwd], pairs)
    assert np.array_equal(g.edge_index.numpy()[:, bwd], pairs[::-1])
    assert len({tuple(p) for p in pairs.T}) == pairs.shape[1]


def test_knn_pairs_small_inputs():
    assert knn_pairs(np.zeros((0, 2)), 15).shape == (0, 2)
    assert knn_pairs(np.zeros((1, 2)), 15).shape == (0, 2)
    assert knn_pairs(np.array([[0.0, 0.0], [1.0, 0.0]]), 15).tolist() == [[0, 1]]
    empty = build_proximity_graph(Scene(()))
    assert empty.edge_index.shape == (2, 0) and empty.pair_edges.shape == (2, 0)


def test_labels_and_recall(office_scene):
    g = build_proximity_graph(office_scene, k=15)
    labels = pair_labels(g, office_scene).numpy()
    assert (labels == SAME_WALL).sum() > 0 and (labels == SAME_ROOM).sum() > 0
    recall = graph_recall(g, office_scene)
    assert recall["same-room"] == pytest.approx(1.0)  # 15 neighbours cover these small rooms entirely
    assert recall["same-wall"] == pytest.approx(1.0)
    small = graph_recall(build_proximity_graph(office_scene, k=2), office_scene)
    assert small["same-room"] < 1.0


@pytest.mark.parametrize(
    "wall, between, sight",
    [
        (((2.0, 0.0), 6.0), 1, 1),  # a long plane between the two: every line crosses it
        (((2.0, 1.75), 2.5), 0, 0),  # it covers y 0.5..3: the centroid line passes below, and so do some sight lines
        (((2.0, 1.5), 3.0), 0, 0),  # it ends exactly on the centroid line (y = 0): touching is no crossing
        (((6.0, 0.0), 6.0), 0, 0),  # behind B: nothing in between
    ],
)
def test_planes_between_and_clearest_sight(wall, between, sight):
    # A at x = 0 facing +x and B at x = 4 facing -x, both 2.5 m long (sight points at y = 0, ±1); a third plane
    # parallel to them at x = 2 or 6
    (wx, wy), length = wall
    centroids = np.array([[0.0, 0.0], [4.0, 0.0], [wx, wy]])
    normals = np.array([[1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]])
    lengths = np.array([2.5, 2.5, length])
    got = pair_crossings(centroids, normals, lengths, np.array([0]), np.array([1]))
    assert (int(got[0][0]), int(got[1][0])) == (between, sight)


def test_crossings_counted_in_blocks_are_the_same(office_scene, monkeypatch):
    arrays = office_scene.arrays()
    planes = arrays["centroids"][:, :2], arrays["normals"], arrays["lengths"]
    pairs = proximity_pairs(*planes, 8)
    whole = pair_features(*planes, pairs)
    monkeypatch.setattr(graph, "CROSSING_BLOCK", 3)  # a few candidate rows at a time
    assert np.array_equal(pair_features(*planes, pairs), whole) and whole[:, -2:].any()


def test_boxes_meeting_are_those_an_strtree_finds(monkeypatch):
    import shapely

    rng = np.random.default_rng(4)
    low = np.round(rng.uniform(0, 10, (300, 2)), 1)  # on a 0.1 m grid, so that many boxes touch at an edge
    high = low + np.round(rng.uniform(0, 2, (300, 2)), 1)
    boxes = shapely.box(low[:, 0], low[:, 1], high[:, 0], high[:, 1])
    tree_pairs = shapely.STRtree(boxes).query(boxes[:40])
    monkeypatch.setattr(graph, "BOX_BLOCK", 1_000)  # a few query boxes at a time
    got = graph.boxes_meeting(low[:40], high[:40], low, high)
    assert {tuple(r) for r in np.transpose(got)} == {tuple(r) for r in np.transpose(tree_pairs)}
    assert len(got[0]) == len(tree_pairs[0]) > 40


def test_near_pairs_of_some_planes_are_those_of_the_whole(office_scene):
    arrays = office_scene.arrays()
    planes = arrays["centroids"][:, :2], arrays["normals"], arrays["lengths"]
    whole = graph.near_pairs(*planes, graph.NEAR)
    rows = np.array([0, 3, 7])
    wanted = whole[np.isin(whole, rows).any(axis=1)]
    assert len(wanted) and np.array_equal(graph.near_pairs(*planes, graph.NEAR, rows=rows), unique_pairs(wanted, 99))


def test_features_of_some_pairs_are_those_of_the_whole_graph(office_scene):
    arrays = office_scene.arrays()
    planes = arrays["centroids"][:, :2], arrays["normals"], arrays["lengths"]
    pairs = proximity_pairs(*planes, 8)
    whole = pair_features(*planes, pairs).reshape(2, len(pairs), -1)
    some = np.array([1, 5, 6, len(pairs) - 1])
    assert np.array_equal(pair_features(*planes, pairs[some]).reshape(2, len(some), -1), whole[:, some])


def test_unique_pairs_match_numpy():
    pairs = np.random.default_rng(3).integers(0, 40, size=(500, 2))
    assert np.array_equal(unique_pairs(pairs, 40), np.unique(pairs, axis=0))


def test_rows_of_ids_find_each_id_or_say_it_is_not_there():
    from f3dsg.sorting import rows_of_ids

    ids = np.array([40, 7, 19, 3])
    assert rows_of_ids(ids, np.array([[3, 40], [8, 19]])).tolist() == [[3, 0], [-1, 2]]
    assert rows_of_ids(np.zeros(0), np.array([5, 6])).tolist() == [-1, -1]
    assert rows_of_ids(np.sort(ids), np.array([41, 19, 2, 3])).tolist() == [-1, 2, -1, 0]  # ids in order


@pytest.mark.parametrize("size", [0, 1, 2, 1000])
def test_sorted_unique_is_numpys_unique(size):
    from f3dsg.sorting import sorted_unique

    values = np.random.default_rng(size).integers(-5, 50, size)
    assert np.array_equal(sorted_unique(values), np.unique(values))
    assert np.array_equal(unique_pairs(np.zeros((0, 2), dtype=np.int64), 3), np.zeros((0, 2), dtype=np.int64))

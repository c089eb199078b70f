"""Met-GNN: invariances, the batched Monte-Carlo forward, calibration, training data and a tiny training run."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from f3dsg.datasets import CommunitySet, LabelledScene, community_set, synthetic_scenes
from f3dsg.errors import InvalidInputError
from f3dsg.floorplan.ground_truth import room_shape
from f3dsg.models.loading import load_met_gnn, load_sem_gat
from f3dsg.models.met_gnn import POSITION_SCALE, MetGNN, frame_turns, plane_features, turned
from f3dsg.training.met_gnn import MetGNNTraining, calibrated_variance_scale, centroid_loss, train_met_gnn


def _room(seed=0, count=6):
    rng = np.random.default_rng(seed)
    angles = np.sort(rng.uniform(0, 2 * np.pi, count))
    centroids = np.stack([3 * np.cos(angles), 2 * np.sin(angles)], 1) + rng.normal(0, 0.2, (count, 2))
    normals = -np.stack([np.cos(angles), np.sin(angles)], 1)
    return centroids, normals, rng.uniform(1, 4, count)


@pytest.fixture(scope="module")
def small_sets():
    scenes = synthetic_scenes("train", 2, ["l-shaped", "rect"], progress=False)
    return scenes, community_set(scenes, "room")


def test_prediction_moves_with_a_translation_and_ignores_plane_order():
    torch.manual_seed(0)
    model = MetGNN().eval()
    c, n, length = _room()
    batch = np.zeros(len(c), dtype=int)
    mean, variance = model.predict(c, n, length, batch, 1, passes=5, seed=3)
    moved, moved_variance = model.predict(c + [40.0, -25.0], n, length, batch, 1, passes=5, seed=3)
    order = np.random.default_rng(1).permutation(len(c))
    shuffled, _ = model.predict(c[order], n[order], length[order], batch, 1, passes=5, seed=3)
    np.testing.assert_allclose(moved.numpy(), mean.numpy() + [40.0, -25.0], atol=1e-4)
    np.testing.assert_allclose(moved_variance.numpy(), variance.numpy(), rtol=1e-3, atol=1e-9)
    np.testing.assert_allclose(shuffled.numpy(), mean.numpy(), atol=1e-5)


def test_in_the_longest_planes_frame_the_centroid_turns_with_the_room():
    """Turning a room about the origin turns its predicted centroid with it (any angle, not only those the training
    turns drew), and its variance like a covariance's diagonal; in the map's frame the model does not know turns."""
    torch.manual_seed(0)
    c, n, length = _room(seed=2, count=7)
    batch = np.zeros(len(c), dtype=int)
    turn = np.array([[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]])
    for frame, equal in (("longest", True), ("map", False)):
        model = MetGNN(frame=frame).eval()
        mean, _ = model.predict(c, n, length, batch, 1, passes=4)
        turned_mean, _ = model.predict(c @ turn.T, n @ turn.T, length, batch, 1, passes=4)
        assert np.allclose(turned_mean.numpy(), mean.numpy() @ turn.T, atol=1e-5) == equal
    quarter = np.array([[0.0, -1.0], [1.0, 0.0]])
    model = MetGNN().eval()
    _, variance = model.predict(c, n, length, batch, 1, passes=4)
    _, quarter_variance = model.predict(c @ quarter.T, n @ quarter.T, length, batch, 1, passes=4)
    np.testing.assert_allclose(quarter_variance.numpy(), variance.numpy()[:, ::-1], rtol=1e-4)


def test_the_frame_is_set_by_each_sets_longest_plane_and_the_first_of_a_tie():
    normals = torch.tensor([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [0.6, 0.8]])
    lengths = torch.tensor([2.0, 3.0, 3.0, 1.0, 0.5])
    turns = frame_turns(normals, lengths, torch.tensor([0, 0, 0, 1, 1]), 2)
    torch.testing.assert_close(turns, torch.tensor([math.pi / 2, -math.pi / 2]))


def test_batched_monte_carlo_equals_separate_seeded_passes():
    torch.manual_seed(0)
    model = MetGNN().eval()
    rooms = [_room(s, k) for s, k in ((0, 4), (1, 7), (2, 3))]
    c, n, length = (np.concatenate([r[i] for r in rooms]) for i in range(3))
    batch = np.repeat(np.arange(3), [4, 7, 3])
    mean, variance = model.predict(c, n, length, batch, 3, passes=6, seed=11)
    planes = [torch.tensor(a, dtype=torch.float32) for a in (c, n, length)]
    turns = model.turns(planes[1], planes[2], torch.tensor(batch), 3)
    x, reference = plane_features(
        *planes, torch.tensor(batch), 3, model.references(*planes, torch.tensor(batch), 3), turns
    )
    samples = []
    for m in range(6):
        model.monte_carlo.start(1, 11 + m)
        with torch.no_grad():
            offsets = turned(model(x, torch.tensor(batch), 3).double(), turns)
            samples.append(reference.double() + POSITION_SCALE * offsets)
        model.monte_carlo.stop()
    samples = torch.stack(samples)
    np.testing.assert_allclose(mean.numpy(), samples.mean(0).numpy(), atol=1e-5)
    np.testing.assert_allclose(variance.numpy(), samples.var(0).numpy(), rtol=1e-4, atol=1e-10)
    assert (variance > 0).all()


def test_a_variance_needs_two_passes():
    c, n, length = _room()
    with pytest.raises(InvalidInputError, match="at least 2 passes"):
        MetGNN().predict(c, n, length, np.zeros(len(c), dtype=int), 1, passes=1)


def test_room_shapes():
    assert room_shape([(0, 0), (4, 0), (0, 3)]) == "triangular"
    assert room_shape([(0, 0), (4, 0), (4, 3), (0, 3)]) == "rectangular"
    assert room_shape([(0, 0), (4, 0), (5, 3), (0, 3)]) == "other"
    assert room_shape([(0, 0), (4, 0), (4, 2), (2, 2), (2, 4), (0, 4)]) == "l-shaped"
    assert room_shape([(0, 0), (6, 0), (6, 4), (4, 4), (4, 2), (2, 2), (2, 4), (0, 4)]) == "eight-plane"
    big = [(0, 0), (8, 0), (8, 2), (6, 2), (6, 4), (8, 4), (8, 8), (0, 8), (1, 5)]
    assert room_shape(big) == "large non-rectangular"


def test_community_sets_follow_the_ground_truth_and_add_faults(small_sets):
    scenes, rooms = small_sets
    gt = [r for s in scenes for r in s.scene.ground_truth.rooms if len(r.planes) >= 2]
    assert len(rooms) == len(gt)
    sizes = np.bincount(rooms.batch)
    assert sizes.tolist() == [len(r.planes) for r in gt]
    np.testing.assert_allclose(rooms.targets, [r.centroid for r in gt])
    faulted = community_set(scenes, "room", fault_rate=1.0, seed=4)
    changed = np.bincount(faulted.batch) - sizes
    assert set(changed.tolist()) <= {-1, 1} and (changed == -1).any() and (changed == 1).any()
    walls = community_set(scenes, "wall")
    assert len(walls) == sum(len(s.scene.ground_truth.walls) for s in scenes)
    assert set(np.bincount(walls.batch).tolist()) == {2} and set(walls.shapes) == {"wall"}
    with pytest.raises(InvalidInputError, match="unknown concept kind 'door'"):
        community_set(scenes, "door")


def test_a_tiny_model_learns_l_shaped_centroids_better_than_the_mean_of_planes(small_sets):
    scenes, _ = small_sets
    l_rooms = [s for s in scenes if s.source == "l-shaped"]
    val = [LabelledScene(s.source, s.scene) for s in synthetic_scenes("val", 1, ["l-shaped"], progress=False)]
    train_sets = community_set(l_rooms * 4, "room")
    val_sets = community_set(val, "room")
    settings = MetGNNTraining(
        epochs=40, patience=40, batch_size=32, models={"room": {"plane_hidden": (32, 32), "head_hidden": (32,)}}
    )
    model, history = train_met_gnn("room", train_sets, val_sets, settings, progress=False)
    members = np.split(np.arange(len(val_sets.batch)), np.cumsum(np.bincount(val_sets.batch))[:-1])
    classic = np.array([val_sets.centroids[m].mean(0) for m in members])
    classic_rmse = math.sqrt(np.mean(np.sum((classic - val_sets.targets) ** 2, 1)))
    assert history["best_val_rmse"] < 0.8 * classic_rmse
    assert history["val_rmse"][-1] < history["val_rmse"][0]
    assert model.variance_scale.item() > 0


def test_the_centroid_loss_is_the_squared_error_near_the_centroid_and_linear_far_from_it():
    delta = 0.25
    near = torch.tensor([[0.01, -0.02]])  # units of S: 5 and 10 cm
    assert centroid_loss(near, delta).item() == pytest.approx(0.01**2 + 0.02**2)
    far = torch.tensor([[1.0, 0.0]], requires_grad=True)  # 5 m
    centroid_loss(far, delta).backward()
    assert far.grad[0, 0].item() == pytest.approx(2 * delta / POSITION_SCALE)  # beyond δ every room pulls alike
    squared = torch.tensor([[1.0, -3.0], [0.2, 0.1]], requires_grad=True)
    loss = centroid_loss(squared, math.inf)
    loss.backward()
    assert loss.item() == pytest.approx((1 + 9 + 0.04 + 0.01) / 2)
    assert torch.allclose(squared.grad, squared.detach())  # finite: δ = ∞ is the plain squared error


def test_calibration_puts_95_percent_of_centroids_in_their_95_percent_ellipse(small_sets):
    _, rooms = small_sets
    torch.manual_seed(0)
    model = MetGNN(plane_hidden=(16, 16), head_hidden=(16,)).train()
    model.variance_scale.fill_(3.0)
    scale = calibrated_variance_scale(model, rooms)
    assert model.variance_scale.item() == 3.0 and model.training  # measuring leaves the model as it was
    model.eval().variance_scale.fill_(scale)
    mean, variance = model.predict(rooms.centroids, rooms.normals, rooms.lengths, rooms.batch, len(rooms))
    squared = np.sum((mean.numpy() - rooms.targets) ** 2 / variance.numpy(), axis=1)
    assert abs(np.mean(squared <= 5.991) - 0.95) < 0.01  # the χ² quantile of 95 % with 2 degrees of freedom


def test_shipped_weights_come_from_the_default_training_recipe():
    """`f3dsg train met-gnn` trains with ``MetGNNTraining()``: both shipped files must record exactly those
    settings, or the command no longer reproduces them."""
    from dataclasses import asdict

    from f3dsg.models.loading import load_checkpoint, met_gnn_weights

    for kind in ("room", "wall"):
        assert load_checkpoint(met_gnn_weights(kind))["training"] == asdict(MetGNNTraining()), kind


def test_shipped_models_load_and_refuse_the_wrong_kind(tmp_path):
    room, wall = load_met_gnn("room"), load_met_gnn("wall")
    assert not room.training and room.variance_scale.item() > 0 and wall.variance_scale.item() > 0
    with pytest.raises(InvalidInputError, match="unknown concept kind"):
        load_met_gnn("floor")
    from f3dsg.models.loading import SEM_GAT_WEIGHTS, met_gnn_weights

    with pytest.raises(InvalidInputError, match="not for 'room'"):
        load_met_gnn("room", met_gnn_weights("wall"))
    with pytest.raises(InvalidInputError, match="not for 'room'"):
        load_met_gnn("room", SEM_GAT_WEIGHTS)
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"not a checkpoint")
    with pytest.raises(InvalidInputError, match="not a weights file"):
        load_met_gnn("room", broken)
    crafted = tmp_path / "crafted.pt"
    shipped = torch.load(SEM_GAT_WEIGHTS, weights_only=True)
    for config, message in (
        ([1, 2], "no config"),
        ({**shipped["config"], "aggregation": "median"}, "do not fit SemGAT"),
    ):
        torch.save({**shipped, "config": config}, crafted)
        with pytest.raises(InvalidInputError, match=message):
            load_sem_gat(crafted)


def test_the_convex_hull_baseline_is_the_area_centroid_of_the_planes_ends():
    from f3dsg.convex_hull import hull_centroids

    # an L-shaped room (a 4 x 4 square without its 2 x 2 corner) and a wall of two faces 0.2 m apart
    room = [
        ((2, 0), (0, 1), 4),
        ((4, 1), (-1, 0), 2),
        ((3, 2), (0, -1), 2),
        ((2, 3), (-1, 0), 2),
        ((1, 4), (0, -1), 2),
        ((0, 2), (1, 0), 4),
    ]
    wall = [((0, 0), (0, 1), 2), ((0, 0.2), (0, -1), 2)]
    rows = room + wall
    sets = CommunitySet(
        np.array([r[0] for r in rows], float),
        np.array([r[1] for r in rows], float),
        np.array([r[2] for r in rows], float),
        np.array([0] * 6 + [1] * 2),
        np.zeros((2, 2)),
        ("a", "b"),
        ("l-shaped", "wall"),
    )
    # the hull of an L is the square with one corner cut: area 14, centroid pulled off the L's own (5/3, 5/3)
    np.testing.assert_allclose(
        hull_centroids(sets.centroids, sets.normals, sets.lengths, sets.batch, len(sets)),
        [[2 - 4 / 21, 2 - 4 / 21], [0.0, 0.1]],
        atol=1e-9,
    )


def test_the_sgraphs_baseline_takes_rooms_of_an_x_pair_and_a_y_pair_only():
    from f3dsg.baselines.sgraphs import room_centres

    box = [((3, 0), (0, 1)), ((3, 2), (0, -1)), ((1, 1), (1, 0)), ((5, 1), (-1, 0))]  # 4 x 2 around (3, 1)
    same_way = [((3, 0), (0, 1)), ((3, 2), (0, 1)), ((1, 1), (1, 0)), ((5, 1), (-1, 0))]
    three = box[:3]
    rows = box + same_way + three
    centres = room_centres(
        np.array([r[0] for r in rows], float),
        np.array([r[1] for r in rows], float),
        np.repeat([0, 1, 2], [4, 4, 3]),
        3,
    )
    np.testing.assert_allclose(centres[0], [3.0, 1.0])
    assert np.isnan(centres[1:]).all()


def test_a_hull_centroid_needs_planes():
    from f3dsg.convex_hull import hull_centroids

    one = np.array([[0.0, 0.0]]), np.array([[0.0, 1.0]]), np.array([2.0])
    np.testing.assert_allclose(hull_centroids(*one, np.array([0]), 1), [[0.0, 0.0]])  # one plane: its middle
    with pytest.raises(InvalidInputError, match="plane set 1 has no planes"):
        hull_centroids(*one, np.array([0]), 2)


def test_weights_from_before_the_hull_reference_and_the_frame_load_as_trained(tmp_path):
    from f3dsg.models.loading import save_checkpoint

    torch.manual_seed(0)
    model = MetGNN(reference="mean", frame="map").eval()
    path = save_checkpoint(model, tmp_path / "old.pt", {}, {}, kind="room")
    checkpoint = torch.load(path, weights_only=True)
    del checkpoint["config"]["reference"], checkpoint["config"]["frame"]  # as saved before the settings existed
    torch.save(checkpoint, path)
    loaded = load_met_gnn("room", path)
    c, n, length = _room()
    batch = np.zeros(len(c), dtype=np.int64)
    assert (loaded.reference, loaded.frame) == ("mean", "map") and (MetGNN().reference, MetGNN().frame) == (
        "hull",
        "longest",
    )
    for mine, theirs in zip(model.predict(c, n, length, batch, 1), loaded.predict(c, n, length, batch, 1)):
        torch.testing.assert_close(mine, theirs)

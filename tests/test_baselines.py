"""The free-space baselines (S-Graphs+, Hydra) and what they share: free space, skeleton, S-Graphs' room factor.

Hand-made plans (centrelines, 0.2 m walls) whose rooms are known, and the room IoU each baseline reaches on them
(S-Graphs / Hydra): one 4 m x 5 m room 1.0 / 1.0; two 4 m x 4 m rooms joined by a 0.9 m door 1.0 / 1.0; three
4 m x 4 m rooms off a 2 m corridor, each with a door, 1.0 / 1.0; a 2.4 m x 10 m corridor open at both ends (two
planes) 1.0 / 1.0; an L-shaped room of 6 planes 0.0 / 1.0 (S-Graphs cannot represent it); the two rooms with the
free space of a short robot run 1.0 / 1.0.
"""

from __future__ import annotations

import math

import gtsam
import networkx as nx
import numpy as np
import pytest
from gtsam.utils.numerical_derivative import numericalDerivative11
from shapely.geometry import Polygon, box

from conftest import centreline_plan
from f3dsg.baselines.free_space import FreeSpace, occupancy_log_odds, skeleton_graph
from f3dsg.baselines.hydra import filtration, find_rooms, hydra_concepts, places_graph, plateau_threshold
from f3dsg.baselines.sgraphs import PlaneSet, room_center, sgraphs_concepts, sgraphs_room_factor
from f3dsg.concepts.covariance import CLASSIC_VARIANCE
from f3dsg.errors import InvalidInputError
from f3dsg.evaluate.detection import evaluate_graph
from f3dsg.factors import plane_key, plane_variable, room_key
from f3dsg.floorplan import derive_scene
from f3dsg.scene import ConceptGraph, Plane, Scene
from f3dsg.slam.run import record
from f3dsg.slam.world import World

BASELINES = {"sgraphs": sgraphs_concepts, "hydra": hydra_concepts}


def _box(x0, y0, x1, y1):
    return [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]


PLANS = {
    "one room": lambda: centreline_plan(_box(0, 0, 4, 5)),
    "two rooms": lambda: centreline_plan(_box(0, 0, 8, 4) + [((4, 0), (4, 4))], doors=[((4, 1.5), (4, 2.4))]),
    "office": lambda: centreline_plan(
        _box(0, 0, 12, 6) + [((0, 2), (12, 2)), ((4, 2), (4, 6)), ((8, 2), (8, 6))],
        doors=[((1.5, 2), (2.4, 2)), ((5.5, 2), (6.4, 2)), ((9.5, 2), (10.4, 2))],
    ),
    # openings as wide as the end faces: those faces are no planes, the corridor is its two long walls
    "corridor": lambda: centreline_plan(_box(0, 0, 10, 2.4), doors=[((0, 0.1), (0, 2.3)), ((10, 0.1), (10, 2.3))]),
    "l-shaped": lambda: centreline_plan(
        [((0, 0), (8, 0)), ((8, 0), (8, 4)), ((8, 4), (4, 4)), ((4, 4), (4, 8)), ((4, 8), (0, 8)), ((0, 8), (0, 0))]
    ),
}
EXPECTED_IOU = {  # least room IoU on each plan (S-Graphs on the L is tested on its own)
    ("sgraphs", "one room"): 1.0,
    ("sgraphs", "two rooms"): 1.0,
    ("sgraphs", "office"): 1.0,
    ("sgraphs", "corridor"): 1.0,
    ("hydra", "one room"): 1.0,
    ("hydra", "two rooms"): 1.0,
    ("hydra", "office"): 1.0,
    ("hydra", "corridor"): 1.0,
    ("hydra", "l-shaped"): 1.0,
}


def _plan_case(name):
    plan = PLANS[name]()
    return derive_scene(plan), FreeSpace.of_floorplan(plan)


def _room_iou(scene, graph) -> float:
    return evaluate_graph(scene, graph)["rooms"].total.iou


# --- free space -------------------------------------------------------------------------------------------------


def test_floorplan_clearance_is_the_corridor_half_width_within_a_cell():
    """In a 2.2 m wide corridor (inner faces), each cell's clearance is its distance to the nearer face within half
    a cell, and the widest cells of a cross-section are 1.1 m wide within a cell."""
    free = FreeSpace.of_floorplan(centreline_plan(_box(0, 0, 10, 2.4)))
    cells = np.argwhere(free.free)
    cells = cells[np.abs(free.point(cells)[:, 0] - 5.0) < 2.0]
    y = free.point(cells)[:, 1]
    analytic = np.minimum(y - 0.1, 2.3 - y)
    assert np.abs(free.clearance[tuple(cells.T)] - analytic).max() <= 0.5 * free.resolution + 1e-9
    widest = free.clearance[:, cells[0, 1]].max()
    assert abs(widest - 1.1) <= free.resolution


def test_floorplan_free_space_runs_through_doors_and_not_outside(two_room_plan):
    free = FreeSpace.of_floorplan(two_room_plan)
    centres = free.point(np.argwhere(free.free))
    in_wall = centres[np.abs(centres[:, 0] - 4.0) < 0.1]
    assert len(in_wall) and np.all((in_wall[:, 1] > 1.5) & (in_wall[:, 1] < 2.4))
    assert centres[:, 0].min() > 0.1 and centres[:, 0].max() < 7.9
    assert centres[:, 1].min() > 0.1 and centres[:, 1].max() < 3.9


class _Scan:
    def __init__(self, bearings, ranges):
        self.bearings, self.ranges = bearings, ranges


def _box_scan(pose, width=4.0, depth=3.0, beams=360):
    """Exact ranges from ``pose`` inside the box [0, width] x [0, depth]; every tenth beam returns nothing."""
    bearings = np.linspace(-math.pi, math.pi, beams, endpoint=False)
    angles = pose[2] + bearings
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (width - pose[0]) / c, np.where(c < 0, -pose[0] / c, np.inf))
        ty = np.where(s > 0, (depth - pose[1]) / s, np.where(s < 0, -pose[1] / s, np.inf))
    ranges = np.minimum(tx, ty)
    ranges[::10] = np.nan
    return _Scan(bearings, ranges)


def test_scans_mark_a_box_free_inside_occupied_on_its_walls_and_unknown_beyond():
    poses = np.array([[1.0, 1.0, 0.0], [3.0, 2.0, 1.0], [2.0, 1.5, -2.0]])
    log_odds, origin = occupancy_log_odds(poses, [_box_scan(p) for p in poses], 0.1)
    free = FreeSpace.of_scans(poses, [_box_scan(p) for p in poses], 0.1)

    def at(points):
        ij = np.rint((np.asarray(points) - origin) / 0.1).astype(int)[:, ::-1]
        return ij[:, 0], ij[:, 1]

    xs, ys = np.meshgrid(np.linspace(0.3, 3.7, 18), np.linspace(0.3, 2.7, 13))
    inside = np.stack([xs.ravel(), ys.ravel()], 1)
    assert np.all(log_odds[at(inside)] < 0) and np.all(free.free[at(inside)])
    along_x, along_y = np.linspace(0.3, 3.7, 18), np.linspace(0.3, 2.7, 13)
    walls = np.concatenate(
        [
            np.stack([along_x, np.zeros(18)], 1),
            np.stack([along_x, np.full(18, 3.0)], 1),
            np.stack([np.zeros(13), along_y], 1),
            np.stack([np.full(13, 4.0), along_y], 1),
        ]
    )
    assert np.all(log_odds[at(walls)] > 0) and not np.any(free.free[at(walls)])
    assert log_odds[at([origin])][0] == 0 and not free.free[at([origin])][0]
    assert free.clearance.max() == pytest.approx(1.5, abs=0.1)


def test_scans_of_a_200_keyframe_run_mark_every_pose_free():
    """Many scans from random poses (the size of a short run): each pose's own cell ends up free."""
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(0.5, 3.5, 200), rng.uniform(0.5, 2.5, 200), rng.uniform(-3, 3, 200)])
    free = FreeSpace.of_scans(poses, [_box_scan(p, beams=720) for p in poses])
    cells = np.rint((poses[:, :2] - free.origin) / free.resolution).astype(
        int
    )  # cell (i, j) centred at origin + r·(j, i)
    assert free.free[cells[:, 1], cells[:, 0]].all()


def test_free_space_refuses_bad_input():
    with pytest.raises(InvalidInputError, match="boolean"):
        FreeSpace(np.zeros((3, 3)), np.zeros(2), 0.1)
    with pytest.raises(InvalidInputError, match="resolution"):
        FreeSpace(np.zeros((3, 3), dtype=bool), np.zeros(2), 0.0)
    with pytest.raises(InvalidInputError, match="one scan per pose"):
        FreeSpace.of_scans(np.zeros((2, 3)), [_box_scan(np.array([1.0, 1.0, 0.0]))])
    with pytest.raises(InvalidInputError, match="no scans"):
        FreeSpace.of_scans(np.zeros((0, 3)), [])
    with pytest.raises(InvalidInputError, match="bearings"):
        FreeSpace.of_scans(np.ones((1, 3)), [_Scan(np.zeros(3), np.ones(2))])
    with pytest.raises(InvalidInputError, match="too large"):
        FreeSpace.of_region(box(0, 0, 1e5, 1e5), 0.1)
    with pytest.raises(InvalidInputError, match="spacing"):
        skeleton_graph(FreeSpace.of_region(box(0, 0, 2, 2)), 0.2, 0.0)


# --- skeleton ---------------------------------------------------------------------------------------------------


def test_skeleton_of_a_corridor_is_its_mid_line_with_vertices_every_spacing():
    free = FreeSpace.of_floorplan(centreline_plan(_box(0, 0, 10, 2.4)))
    graph = skeleton_graph(free, 0.5, 0.3)
    assert nx.is_connected(graph)
    positions = np.array([graph.nodes[v]["position"] for v in graph])
    clearances = np.array([graph.nodes[v]["clearance"] for v in graph])
    middle = (positions[:, 0] > 2.5) & (positions[:, 0] < 7.5)
    assert np.all(np.abs(positions[middle, 1] - 1.2) <= 0.1)
    assert np.all(np.abs(clearances[middle] - 1.1) <= 0.1)
    gaps = np.diff(np.sort(positions[middle, 0]))
    assert np.all(np.abs(gaps - 0.3) <= 0.1)
    for u, v, weight in graph.edges(data="weight"):
        assert weight <= min(clearances[u], clearances[v]) + 1e-12


def test_skeleton_of_a_room_reaches_into_its_four_corners():
    """The medial axis of a rectangle: branches into each corner (order-free thinning would erode them), and ends
    where the clearance falls below the threshold."""
    graph = skeleton_graph(FreeSpace.of_floorplan(centreline_plan(_box(0, 0, 4, 5))), 0.2, 1.0)
    ends = np.array([graph.nodes[v]["position"] for v in graph if graph.nodes[v]["kind"] == "end"])
    corners = np.array([[0.1, 0.1], [3.9, 0.1], [3.9, 4.9], [0.1, 4.9]])
    assert len(ends) == 4
    assert np.linalg.norm(ends[:, None] - corners[None], axis=2).min(0).max() < 0.5


# --- both baselines on hand-made plans --------------------------------------------------------------------------


@pytest.mark.parametrize("method, plan", sorted(EXPECTED_IOU))
def test_room_iou_on_hand_made_plans(method, plan):
    scene, free = _plan_case(plan)
    graph = BASELINES[method](scene, free)
    graph.check_planes(scene)
    assert not graph.walls
    assert all(r.confidence == 1.0 and np.allclose(r.covariance, CLASSIC_VARIANCE * np.eye(2)) for r in graph.rooms)
    assert _room_iou(scene, graph) >= EXPECTED_IOU[method, plan]


def test_sgraphs_finds_a_four_wall_room_at_its_centre():
    scene, free = _plan_case("one room")
    graph = sgraphs_concepts(scene, free)
    assert [r.planes for r in graph.rooms] == [scene.ground_truth.rooms[0].planes]
    np.testing.assert_allclose(graph.rooms[0].centroid, (2.0, 2.5), atol=1e-9)


def test_sgraphs_finds_a_corridor_centred_on_its_mid_line():
    scene, free = _plan_case("corridor")
    assert len(scene.planes) == 2
    graph = sgraphs_concepts(scene, free)
    assert len(graph.rooms) == 1 and len(graph.rooms[0].planes) == 2
    x, y = graph.rooms[0].centroid
    assert y == pytest.approx(1.2, abs=1e-9) and 3.0 < x < 7.0


def test_sgraphs_cannot_represent_an_l_shaped_room():
    """S-Graphs' limitation: a room is x1, x2, y1, y2 or a corridor, so the 6-plane L is at most 4 of its planes
    (here none: the centre of its best four planes is the L's inner corner, outside the free space)."""
    scene, free = _plan_case("l-shaped")
    (truth,) = scene.ground_truth.rooms
    assert len(truth.planes) == 6
    graph = sgraphs_concepts(scene, free)
    assert all(len(r.planes) <= 4 for r in graph.rooms)
    assert evaluate_graph(scene, graph)["rooms"].total.recall <= 4 / 6


def test_hydra_splits_two_rooms_joined_by_a_door(two_room_plan):
    scene = derive_scene(two_room_plan)
    free = FreeSpace.of_floorplan(two_room_plan)
    rooms = find_rooms(places_graph(free))
    assert len(rooms) == 2
    graph = hydra_concepts(scene, free)
    assert sorted(r.planes for r in graph.rooms) == sorted(r.planes for r in scene.ground_truth.rooms)
    for room in graph.rooms:
        truth = next(t for t in scene.ground_truth.rooms if t.planes == room.planes)
        assert np.linalg.norm(np.subtract(room.centroid, truth.centroid)) < 0.3


@pytest.fixture(scope="module")
def two_room_run():
    """One short robot run through the two-room plan (a fraction of a second)."""
    return record(World.of(PLANS["two rooms"]()), seed=0)


@pytest.mark.parametrize("method", sorted(BASELINES))
def test_free_space_of_a_robot_run_separates_the_two_rooms(method, two_room_run):
    free = FreeSpace.of_scans(two_room_run.trajectory.poses, two_room_run.scans)
    scene = two_room_run.world.truth
    assert _room_iou(scene, BASELINES[method](scene, free)) >= 0.9


@pytest.mark.parametrize("method", sorted(BASELINES))
def test_empty_inputs_give_empty_graphs(method):
    concepts = BASELINES[method]
    free = FreeSpace.of_region(box(0, 0, 4, 4))
    one = Plane(0, (0.1, 2.0, 1.0), (1.0, 0.0, 0.0), 4.0)
    assert concepts(Scene(()), free) == ConceptGraph()
    assert concepts(Scene((one,)), free) == ConceptGraph()
    scene, _ = _plan_case("one room")
    assert concepts(scene, FreeSpace.of_region(Polygon())) == ConceptGraph()
    assert concepts(scene, FreeSpace(np.zeros((5, 5), dtype=bool), np.zeros(2), 0.1)) == ConceptGraph()
    assert concepts(scene, FreeSpace.of_region(box(0, 0, 0.5, 0.5))) == ConceptGraph()


# --- Hydra's filtration ------------------------------------------------------------------------------------------


def test_plateau_threshold_takes_the_most_components_among_long_runs():
    entries = [(0.3, 1), (0.55, 1), (0.6, 3), (0.7, 3), (0.9, 3), (1.0, 2), (1.1, 2), (1.15, 1), (1.3, 1)]
    assert plateau_threshold(entries) == 0.6
    assert plateau_threshold([(0.2, 1), (0.3, 2)]) is None


def test_hydra_rooms_of_two_dense_blocks_joined_by_a_narrow_path():
    rng = np.random.default_rng(3)
    places = nx.Graph()
    for block, x0 in enumerate((0.0, 10.0)):
        grid = nx.grid_2d_graph(4, 3)
        for i, j in grid:
            places.add_node((block, i, j), position=np.array([x0 + i, j]), clearance=1.3)
        for a, b in grid.edges:
            places.add_edge((block, *a), (block, *b), weight=rng.uniform(0.8, 1.1), length=1.0)
    for k, x in enumerate((4.5, 6.5)):
        places.add_node((2, k, 0), position=np.array([x, 1.0]), clearance=0.45)
    for a, b in [((0, 3, 1), (2, 0, 0)), ((2, 0, 0), (2, 1, 0)), ((2, 1, 0), (1, 0, 1))]:
        places.add_edge(a, b, weight=0.45, length=2.0)
    places = nx.convert_node_labels_to_integers(places, ordering="sorted")
    entries = filtration(places)
    assert [d for d, _ in entries] == sorted(d for d, _ in entries)
    assert max(count for _, count in entries) == 2 and entries[0][1] == 1
    rooms = find_rooms(places)
    assert len(rooms) == 2 and sum(len(r) for r in rooms) == len(places)
    x = {v: places.nodes[v]["position"][0] for v in places}
    blocks = [{v for v in places if x[v] < 4}, {v for v in places if x[v] >= 10}]
    assert sorted(sum(block <= room for block in blocks) for room in rooms) == [1, 1]


# --- S-Graphs' room factor ---------------------------------------------------------------------------------------


def _room_values(room, planes):
    values = gtsam.Values()
    values.insert(room_key(0), np.asarray(room, dtype=float))
    for k, plane in enumerate(planes):
        values.insert(plane_key(k), plane)
    return values


def _moved(values, key, value):
    out = gtsam.Values(values)
    out.update(key, value)
    return out


def test_sgraphs_room_factor_jacobians_match_central_differences():
    rng = np.random.default_rng(11)
    factor = sgraphs_room_factor(room_key(0), [plane_key(k) for k in range(4)], np.eye(2))
    for _ in range(5):
        yaw = rng.uniform(-0.3, 0.3)
        normals = [
            np.array([math.cos(a), math.sin(a), rng.normal(0, 0.05)])
            for a in (yaw, yaw + math.pi, yaw + math.pi / 2, yaw - math.pi / 2)
        ]
        planes = [gtsam.OrientedPlane3(gtsam.Unit3(n / np.linalg.norm(n)), rng.uniform(-6, 6)) for n in normals]
        values = _room_values(rng.normal(0, 2, 2), planes)
        jacobian, _ = factor.linearize(values).jacobian()
        keys = [room_key(0), *(plane_key(k) for k in range(4))]
        starts = [values.atPoint2(room_key(0)), *planes]
        columns = [slice(0, 2), *(slice(2 + 3 * k, 5 + 3 * k) for k in range(4))]
        for key, start, column in zip(keys, starts, columns):
            numeric = numericalDerivative11(
                lambda value, key=key, values=values: factor.unwhitenedError(_moved(values, key, value)), start, 1e-5
            )
            np.testing.assert_allclose(jacobian[:, column], numeric, atol=1e-7)


def test_sgraphs_room_factor_is_zero_at_the_detected_centre():
    scene, free = _plan_case("one room")
    (room,) = sgraphs_concepts(scene, free).rooms
    planes = [plane_variable(scene.plane(p)) for p in room.planes]
    factor = sgraphs_room_factor(room_key(0), [plane_key(k) for k in range(4)])
    np.testing.assert_allclose(factor.unwhitenedError(_room_values(room.centroid, planes)), 0.0, atol=1e-9)
    rows = [int(np.flatnonzero(PlaneSet.of(scene).ids == p)[0]) for p in room.planes]
    np.testing.assert_allclose(room_center(PlaneSet.of(scene), rows), room.centroid, atol=1e-12)


def test_sgraphs_room_factor_refuses_bad_keys():
    with pytest.raises(InvalidInputError, match="4 distinct plane keys"):
        sgraphs_room_factor(room_key(0), [plane_key(k) for k in range(3)])
    with pytest.raises(InvalidInputError, match="positive definite"):
        sgraphs_room_factor(room_key(0), [plane_key(k) for k in range(4)], -np.eye(2))


# --- the baselines in a robot run -------------------------------------------------------------------------------


def test_a_growing_occupancy_grid_keeps_its_cells_where_they_were():
    """Scans put in one at a time, the grid growing as they reach further, give the same log-odds as a grid
    sized for all of them from the start on the same lattice."""
    from f3dsg.baselines.free_space import OccupancyGrid

    poses = np.array([[1.0, 1.0, 0.0], [3.0, 2.0, 1.0], [2.0, 1.5, -2.0], [0.5, 2.5, 0.5]])
    scans = [_box_scan(p, width=4.0, depth=3.0) for p in poses]
    grown, sized = OccupancyGrid(0.1), OccupancyGrid(0.1)
    first = grown.reach(poses[0], scans[0])
    everything = np.concatenate([grown.reach(p, s) for p, s in zip(poses, scans)])
    sized.cover(first.min(0), first.max(0), OccupancyGrid.GROWTH)
    sized.cover(everything.min(0) - 10.0, everything.max(0) + 10.0, 0.0)
    for pose, scan in zip(poses, scans):
        grown.insert(pose, scan)
        sized.insert(pose, scan)
    j, i = np.rint((grown.origin - sized.origin) / 0.1).astype(int)
    h, w = grown.log_odds.shape
    assert np.array_equal(sized.log_odds[i : i + h, j : j + w], grown.log_odds)
    assert np.abs(sized.log_odds).sum() == pytest.approx(np.abs(grown.log_odds).sum())
    assert grown.free_space().free.sum() > 0.8 * (4.0 * 3.0) / 0.01


@pytest.mark.parametrize("method", ["sgraphs", "hydra", "sghsgnn"])
def test_a_baseline_run_keeps_its_factors_equal_to_its_rooms_and_walls(method, two_room_run):
    """At every keyframe the baseline's live factors are its current concepts, on their planes; S-Graphs+ and
    Hydra find both rooms of the final map from the run's own scans (S-Graphs 4 of each room's 5 map planes: the
    door's side face is a fifth)."""
    from f3dsg.slam.run import Association, Mapper, RunSettings, run_method

    association = Association()
    run_method(two_room_run, "planes", association=association)
    mapper = Mapper(two_room_run, method, RunSettings(), association, None)
    for k in range(len(two_room_run.trajectory.poses)):
        mapper.step(k)
        graph = mapper.concepts.graph
        expected = {("room", c.id): c.planes for c in graph.rooms} | {("wall", c.id): c.planes for c in graph.walls}
        live = {(tag[1], tag[2]): mapper.backend.keys_of[tag][1:] for tag in mapper.backend.tags("concept")}
        assert live == {key: tuple(plane_key(p) for p in planes) for key, planes in expected.items()}
    result = mapper.result()
    assert result.concept_steps > 0 and np.all(np.isfinite(result.poses))
    if method != "sghsgnn":
        assert _room_iou(result.scene, result.graph) >= {"sgraphs": 0.8, "hydra": 0.9}[method]

"""Synthetic floor plans: each reference environment generates, reads back, and has what its name says."""

from __future__ import annotations

import collections
import dataclasses
import functools
import math

import networkx as nx
import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon

from f3dsg.errors import InvalidInputError
from f3dsg.floorplan import derive_scene, door_graph, read_floorplan, write_floorplan
from f3dsg.floorplan.ground_truth import MERGE_GAP
from f3dsg.floorplan.synthetic import ENVIRONMENTS, GeneratorConfig, generate_floorplan

NAMES = list(ENVIRONMENTS)
FIXTURE_KNOBS = ("closet_probability", "shaft_probability", "column_probability", "partition_probability")
WITHOUT_FIXTURES = [n for n in NAMES if not any(getattr(ENVIRONMENTS[n].config, k) for k in FIXTURE_KNOBS)]
"""Environments whose faces all lie on walls between rooms or on the exterior wall."""
SEEDS = (None, 1, 2, 3)
"""The environment's own seed and three fresh ones."""


@functools.cache
def generated(name: str, seed: int | None = None):
    """A plan and its derived scene, shared by the tests that only read them."""
    plan = generate_floorplan(name, seed=seed)
    return plan, derive_scene(plan)


def labels(scene) -> dict[int, str]:
    return {int(k): v for k, v in scene.meta.get("room_labels", {}).items()}


def plane_counts(scene) -> collections.Counter:
    """How many rooms (corridors left out) have each number of planes."""
    corridor = {k for k, v in labels(scene).items() if v == "corridor"}
    return collections.Counter(len(r.planes) for r in scene.ground_truth.rooms if r.id not in corridor)


def wall_thickness(scene, wall) -> float:
    """Distance between a ground-truth wall's two faces."""
    a, b = (scene.plane(i) for i in wall.planes)
    return float(np.dot(np.subtract(a.centroid, b.centroid)[:2], b.normal[:2]))


@pytest.mark.parametrize("name", NAMES)
def test_environment_round_trips_through_geojson(tmp_path, name):
    plan, scene = generated(name)
    write_floorplan(plan, tmp_path / "plan.geojson")
    back = read_floorplan(tmp_path / "plan.geojson")
    assert back.meta == plan.meta
    assert {k: back.meta[k] for k in ("environment", "seed", "corruption")} == {
        "environment": name,
        "seed": plan.meta["seed"],
        "corruption": ENVIRONMENTS[name].corruption,
    }
    again = derive_scene(back)
    assert [p.to_dict() for p in again.planes] == [p.to_dict() for p in scene.planes]
    assert again.ground_truth == scene.ground_truth


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("seed", SEEDS)
def test_every_room_is_reachable_through_doors(name, seed):
    plan, scene = generated(name, seed)
    assert len(scene.ground_truth.rooms) == len(plan.rooms)
    assert scene.meta["sliver_cells"] == 0 and scene.meta["rooms_without_planes"] == 0
    assert nx.is_connected(door_graph(plan, scene))


@pytest.mark.parametrize("name", NAMES)
def test_each_door_joins_exactly_two_rooms(name):
    plan, scene = generated(name)
    rooms = [Polygon(r.polygon) for r in scene.ground_truth.rooms]
    config = ENVIRONMENTS[name].config
    for door in plan.openings:
        assert sum(door.region.intersects(r) for r in rooms) == 2
        allowed = config.wide_opening_width if door.width >= MERGE_GAP else config.door_width
        assert allowed[0] <= door.width <= allowed[1]


@pytest.mark.parametrize("name", WITHOUT_FIXTURES)
def test_faces_line_both_sides_of_interior_walls_and_only_the_inside_of_exterior_ones(name):
    """Behind a face, past the thickest wall, lies another room, unless the face is on the exterior wall."""
    plan, scene = generated(name)
    config = ENVIRONMENTS[name].config
    rooms = shapely.union_all([Polygon(r.polygon) for r in scene.ground_truth.rooms])
    outline = plan.walls_union().exterior
    exterior = 0.5 * (config.exterior_thickness + config.wall_thickness[1]) + 1e-6
    for plane in scene.planes:
        ends, normal = plane.segment, np.asarray(plane.normal[:2])
        behind = normal * (config.wall_thickness[1] + 0.01)
        probes = [ends[0] + f * (ends[1] - ends[0]) - behind for f in (0.3, 0.5, 0.7)]
        room_behind = any(rooms.contains(Point(p)) for p in probes)
        on_exterior = outline.distance(Point(plane.centroid[:2])) <= exterior
        assert room_behind != on_exterior, plane


@pytest.mark.parametrize("name", WITHOUT_FIXTURES)
def test_rooms_are_closed_except_at_wide_openings(name):
    """A room's planes cover its whole boundary, less what its wide openings cut out."""
    plan, scene = generated(name)
    lengths = {p.id: p.length for p in scene.planes}
    wide = [o for o in plan.openings if o.width >= MERGE_GAP]
    for room in scene.ground_truth.rooms:
        cell = Polygon(room.polygon)
        cut = sum(o.width for o in wide if o.region.intersects(cell))
        assert cell.length - sum(lengths[i] for i in room.planes) == pytest.approx(cut, abs=1e-6)


@pytest.mark.parametrize("seed", SEEDS)
def test_rect_rooms_have_four_planes(seed):
    _, scene = generated("rect", seed)
    counts = plane_counts(scene)
    assert set(counts) == {4} and counts[4] >= 12
    assert "corridor" in labels(scene).values()


@pytest.mark.parametrize("seed", SEEDS)
def test_l_shaped_rooms_have_six_planes(seed):
    counts = plane_counts(generated("l-shaped", seed)[1])
    assert counts[6] >= 12 and counts[6] == sum(counts.values())


@pytest.mark.parametrize("seed", SEEDS)
def test_eight_plane_has_u_and_t_rooms(seed):
    counts = plane_counts(generated("eight-plane", seed)[1])
    assert sum(n for planes, n in counts.items() if planes >= 8) >= 5


@pytest.mark.parametrize("seed", SEEDS)
def test_triangular_rooms_have_three_planes(seed):
    counts = plane_counts(generated("triangular", seed)[1])
    assert counts[3] >= 16 and counts[3] == sum(counts.values())


@pytest.mark.parametrize("seed", SEEDS)
def test_large_nonrect_rooms_are_large_and_mostly_not_rectangles(seed):
    _, scene = generated("large-nonrect", seed)
    areas = [Polygon(r.polygon).area for r in scene.ground_truth.rooms]
    counts = plane_counts(scene)
    assert np.mean(areas) >= 25.0
    assert counts[4] <= 0.3 * sum(counts.values())


def plane_directions(scene) -> tuple[np.ndarray, np.ndarray]:
    """Normal angles modulo 90° and lengths of the planes."""
    angles = np.array([math.atan2(p.normal[1], p.normal[0]) % (0.5 * math.pi) for p in scene.planes])
    return angles, np.array([p.length for p in scene.planes])


def axis_distance(angles, axis: float) -> np.ndarray:
    """How far (rad) directions taken modulo 90° lie from an axis and its perpendicular."""
    return np.abs((np.asarray(angles) - axis + 0.25 * math.pi) % (0.5 * math.pi) - 0.25 * math.pi)


def dominant_direction(scene) -> float:
    """The direction modulo 90° that most plane length follows (1° bins)."""
    angles, lengths = plane_directions(scene)
    histogram, edges = np.histogram(angles, bins=90, range=(0.0, 0.5 * math.pi), weights=lengths)
    return float(edges[np.argmax(histogram)] + 0.5 * (edges[1] - edges[0]))


def off_axis_share(scene) -> float:
    """Share of plane length whose direction is more than 5° from the dominant axes."""
    angles, lengths = plane_directions(scene)
    off = axis_distance(angles, dominant_direction(scene)) > math.radians(5.0)
    return float(lengths[off].sum() / lengths.sum())


@pytest.mark.parametrize("seed", SEEDS)
def test_non_manhattan_walls_are_off_the_main_axes(seed):
    assert off_axis_share(generated("non-manhattan", seed)[1]) >= 0.3
    assert off_axis_share(generated("rect", seed)[1]) == 0.0


@pytest.mark.parametrize("seed", SEEDS)
def test_dense_office_has_many_rooms_and_varied_walls(seed):
    _, scene = generated("dense-office", seed)
    assert len(scene.ground_truth.rooms) >= 40
    thickness = [wall_thickness(scene, w) for w in scene.ground_truth.walls]
    assert len({round(t, 2) for t in thickness}) > 5 and max(thickness) - min(thickness) >= 0.1


@pytest.mark.parametrize("seed", SEEDS)
def test_mixed_has_every_room_shape(seed):
    counts = plane_counts(generated("mixed", seed)[1])
    assert {3, 4, 6} <= set(counts) and max(counts) >= 8


def test_mixed_is_turned_and_heavily_corrupted():
    plan, scene = generated("mixed")
    assert plan.meta["corruption"] == "heavy"
    assert axis_distance(dominant_direction(scene), 0.0) > math.radians(5.0)
    assert off_axis_share(scene) >= 0.1
    assert {s.corruption for n, s in ENVIRONMENTS.items() if n != "mixed"} == {"frontend"}


def test_rooms_knob_scales_the_plan():
    config = ENVIRONMENTS["dense-office"].config
    small = generate_floorplan("dense-office", config=dataclasses.replace(config, rooms=10))
    large = generate_floorplan("dense-office", config=dataclasses.replace(config, rooms=200))
    assert len(small.rooms) <= 16 and 170 <= len(large.rooms) <= 230
    assert large.meta["config"]["rooms"] == 200


@pytest.mark.parametrize("name", NAMES)
def test_same_name_gives_same_bytes_and_the_seed_reproduces_it(tmp_path, name):
    write_floorplan(generate_floorplan(name), tmp_path / "a.geojson")
    write_floorplan(generated(name)[0], tmp_path / "b.geojson")
    seed = generated(name)[0].meta["seed"]
    write_floorplan(generate_floorplan(name, seed=seed), tmp_path / "c.geojson")
    a, b, c = ((tmp_path / f"{k}.geojson").read_bytes() for k in "abc")
    assert a == b == c


@pytest.mark.parametrize("name", NAMES)
def test_fresh_seed_gives_a_different_plan(name):
    default, fresh = generated(name)[0], generated(name, 1)[0]
    assert fresh.meta["seed"] == 1
    assert default.to_geojson()["features"] != fresh.to_geojson()["features"]


def test_unknown_environment_names_the_valid_ones():
    with pytest.raises(InvalidInputError) as err:
        generate_floorplan("castle")
    assert "castle" in str(err.value)
    assert all(name in str(err.value) for name in NAMES)


@pytest.mark.parametrize("seed", [-1, 1.5, True, "7"])
def test_bad_seed_is_rejected(seed):
    with pytest.raises(InvalidInputError, match="seed"):
        generate_floorplan("rect", seed=seed)


@pytest.mark.parametrize(
    "knobs",
    [
        {"door_width": (1.0, 0.8)},
        {"door_width": (0.8, 2.5)},
        {"wide_opening_width": (1.5, 3.0)},
        {"wall_thickness": (0.0, 0.2)},
        {"room_size": (1.0, 3.0)},
        {"extra_door_probability": 1.5},
        {"rooms": 0},
        {"rooms": 2.5},
        {"height": float("nan")},
        {"corridor_width": (2.0,)},
        {"column_probability": -0.1},
        {"closet_probability": float("nan")},
        {"shaft_size": (1.0, 0.5)},
        {"partition_length": (0.0, 2.0)},
    ],
)
def test_bad_config_is_rejected(knobs):
    with pytest.raises(InvalidInputError):
        GeneratorConfig(**knobs)


def test_config_must_be_a_generator_config():
    with pytest.raises(InvalidInputError, match="GeneratorConfig"):
        generate_floorplan("rect", config={"rooms": 3})


def test_config_accepts_lists_from_json():
    assert GeneratorConfig(room_size=[3, 4]).room_size == (3.0, 4.0)


def test_wide_openings_split_faces():
    """With wide openings on, some faces end at an opening instead of a corner: more planes per room."""
    config = ENVIRONMENTS["large-nonrect"].config
    plan, scene = generated("large-nonrect")
    closed = derive_scene(dataclasses.replace(plan, openings=()))
    assert any(o.width >= MERGE_GAP for o in plan.openings) and config.wide_opening_probability > 0
    assert len(scene.planes) > len(closed.planes)


def fixture_plan(knob: str, seed: int):
    """An apartment plan with one kind of fixture in every room that takes one, and the same plan without."""
    bare = dataclasses.replace(ENVIRONMENTS["apartment"].config, **{k: 0.0 for k in FIXTURE_KNOBS})
    with_fixture = dataclasses.replace(bare, **{knob: 1.0})
    return generate_floorplan("apartment", seed, with_fixture), generate_floorplan("apartment", seed, bare)


def door_distance(plan, polygon) -> float:
    return min(o.region.distance(polygon) for o in plan.openings)


@pytest.mark.parametrize("seed", SEEDS[1:])
def test_closets_are_small_four_plane_rooms_with_a_door(seed):
    plan, bare = fixture_plan("closet_probability", seed)
    scene = derive_scene(plan)
    closets = [r for r in scene.ground_truth.rooms if labels(scene).get(r.id) == "closet"]
    assert len(closets) >= 3 and len(plan.rooms) == len(bare.rooms) + len(closets)
    assert all(len(r.planes) == 4 and Polygon(r.polygon).area < 6.0 for r in closets)
    assert nx.is_connected(door_graph(plan, scene))


@pytest.mark.parametrize("seed", SEEDS[1:])
def test_columns_stand_free_of_walls_and_doors_and_add_four_faces_each(seed):
    from f3dsg.floorplan.fixtures import COLUMN_CLEARANCE, DOOR_KEEP_OUT

    plan, bare = fixture_plan("column_probability", seed)
    config = ENVIRONMENTS["apartment"].config
    columns = [w.footprint for w in plan.walls if w.footprint.area < (config.column_size[1] + 1e-5) ** 2]
    assert len(columns) >= 5 and len(plan.walls) == len(bare.walls) + len(columns)
    others = shapely.union_all([w.footprint for w in plan.walls if w.footprint not in columns])
    for column in columns:
        side = math.sqrt(column.area)
        assert config.column_size[0] <= side <= config.column_size[1] + 1e-5
        assert others.distance(column) >= COLUMN_CLEARANCE - 1e-6 and door_distance(plan, column) >= DOOR_KEEP_OUT
    added = len(derive_scene(plan).planes) - len(derive_scene(bare).planes)
    assert added == 4 * sum(math.sqrt(c.area) >= 0.3 for c in columns)


@pytest.mark.parametrize("seed", SEEDS[1:])
def test_partitions_are_thin_walls_inside_one_room(seed):
    from f3dsg.floorplan.fixtures import PARTITION_THICKNESS

    plan, _ = fixture_plan("partition_probability", seed)
    scene = derive_scene(plan)
    room_of = {i: r.id for r in scene.ground_truth.rooms for i in r.planes}
    inside = [w for w in scene.ground_truth.walls if room_of[w.planes[0]] == room_of[w.planes[1]]]
    assert len(inside) >= 5
    assert all(PARTITION_THICKNESS[0] <= abs(wall_thickness(scene, w)) <= PARTITION_THICKNESS[1] + 1e-5 for w in inside)
    assert nx.is_connected(door_graph(plan, scene))


@pytest.mark.parametrize("seed", SEEDS[1:])
def test_shafts_fill_corners_and_leave_every_room_reachable(seed):
    plan, bare = fixture_plan("shaft_probability", seed)
    scene, bare_scene = derive_scene(plan), derive_scene(bare)
    free = sum(Polygon(r.polygon).area for r in scene.ground_truth.rooms)
    bare_free = sum(Polygon(r.polygon).area for r in bare_scene.ground_truth.rooms)
    assert len(plan.walls) == len(bare.walls) and free < bare_free - 5 * 0.25
    assert len(scene.planes) >= len(bare_scene.planes) + 5
    assert len(scene.ground_truth.rooms) == len(bare_scene.ground_truth.rooms)
    assert nx.is_connected(door_graph(plan, scene))


@pytest.mark.parametrize("seed", SEEDS)
def test_apartment_rooms_have_up_to_twenty_faces(seed):
    counts = plane_counts(generated("apartment", seed)[1])
    assert {4, 6} <= set(counts) and max(counts) >= 12

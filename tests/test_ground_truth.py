"""Ground truth of hand-built plans, worked out by hand (DESIGN.md §5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString

from conftest import centreline_plan
from f3dsg.floorplan import Floorplan, Wall, derive_scene, door_graph, read_floorplan, write_floorplan
from f3dsg.floorplan.model import wall_footprint


def _planes_by_position(scene):
    return {(round(p.centroid[0], 3), round(p.centroid[1], 3)): p for p in scene.planes}


def test_two_rooms_one_door(two_room_plan):
    scene = derive_scene(two_room_plan)
    planes = _planes_by_position(scene)
    expected = {
        # room at x in [0.1, 3.9]: left, bottom, right (towards the door wall), top
        (0.1, 2.0): ((1, 0), 3.8),
        (2.0, 0.1): ((0, 1), 3.8),
        (3.9, 2.0): ((-1, 0), 3.8),
        (2.0, 3.9): ((0, -1), 3.8),
        (4.1, 2.0): ((1, 0), 3.8),
        (6.0, 0.1): ((0, 1), 3.8),
        (7.9, 2.0): ((-1, 0), 3.8),
        (6.0, 3.9): ((0, -1), 3.8),
    }
    assert set(planes) == set(expected)
    for key, (normal, length) in expected.items():
        assert np.allclose(planes[key].normal[:2], normal, atol=1e-9)
        assert planes[key].length == pytest.approx(length, abs=1e-9)
        assert planes[key].centroid[2] == pytest.approx(1.25)
    gt = scene.ground_truth
    assert len(gt.rooms) == 2
    centroids = sorted(r.centroid for r in gt.rooms)
    assert np.allclose(centroids, [(2.0, 2.0), (6.0, 2.0)], atol=1e-3)
    rooms = sorted({frozenset(r.planes) for r in gt.rooms}, key=min)
    left = frozenset(planes[k].id for k in [(0.1, 2.0), (2.0, 0.1), (3.9, 2.0), (2.0, 3.9)])
    assert left in rooms
    assert len(gt.walls) == 1
    wall = gt.walls[0]
    assert set(wall.planes) == {planes[(3.9, 2.0)].id, planes[(4.1, 2.0)].id}
    assert np.allclose(wall.centroid, (4.0, 2.0), atol=1e-3)
    doors = door_graph(two_room_plan, scene)
    assert sorted(doors.nodes) == sorted(r.id for r in gt.rooms)
    assert [set(edge) for edge in doors.edges] == [{r.id for r in gt.rooms}]  # the one door joins the two rooms


def test_wide_opening_splits_the_faces():
    outline = [((0, 0), (8, 0)), ((8, 0), (8, 4)), ((8, 4), (0, 4)), ((0, 4), (0, 0))]
    plan = centreline_plan(outline + [((4, 0), (4, 4))], doors=[((4, 1.0), (4, 3.2))])
    scene = derive_scene(plan)
    on_door_wall = sorted(
        (round(p.centroid[1], 3), round(p.length, 3)) for p in scene.planes if abs(p.centroid[0] - 4.0) < 0.2
    )
    # 2.2 m opening >= MERGE_GAP: each face of x = 4 (y 0.1..3.9) becomes y 0.1..1.0 and y 3.2..3.9
    assert on_door_wall == [(0.55, 0.9), (0.55, 0.9), (3.55, 0.7), (3.55, 0.7)]
    assert len(scene.planes) == 10
    assert len(scene.ground_truth.walls) == 2


def test_l_shaped_room_centroid_is_the_area_centroid():
    corners = [(0, 0), (6, 0), (6, 3), (3, 3), (3, 6), (0, 6)]
    plan = centreline_plan([(corners[i], corners[(i + 1) % 6]) for i in range(6)])
    scene = derive_scene(plan)
    assert len(scene.planes) == 6
    (room,) = scene.ground_truth.rooms
    # cell = the L shrunk by 0.1 m: a 5.8 x 2.8 rectangle plus a 2.8 x 3.0 one
    a, b = 5.8 * 2.8, 2.8 * 3.0
    expected = ((a * 3.0 + b * 1.5) / (a + b), (a * 1.5 + b * 4.4) / (a + b))
    assert np.allclose(room.centroid, expected, atol=1e-3)
    mean_of_planes = np.mean([p.centroid[:2] for p in scene.planes], axis=0)
    assert np.linalg.norm(mean_of_planes - np.array(expected)) > 0.3
    assert scene.ground_truth.walls == ()


def test_corridor_face_is_one_plane_in_three_walls():
    outline = [((0, 0), (12, 0)), ((12, 0), (12, 6)), ((12, 6), (0, 6)), ((0, 6), (0, 0))]
    inner = [((0, 2), (12, 2)), ((4, 2), (4, 6)), ((8, 2), (8, 6))]
    doors = [((1.5, 2), (2.4, 2)), ((5.5, 2), (6.4, 2)), ((9.5, 2), (10.4, 2))]
    scene = derive_scene(centreline_plan(outline + inner, doors))
    corridor_face = [p for p in scene.planes if abs(p.centroid[1] - 1.9) < 1e-6]
    assert len(corridor_face) == 1
    face = corridor_face[0]
    assert face.length == pytest.approx(11.8)
    walls = [w for w in scene.ground_truth.walls if face.id in w.planes]
    assert len(walls) == 3
    assert sorted(round(w.centroid[0], 3) for w in walls) == [2.0, 6.0, 10.0]
    assert all(w.centroid[1] == pytest.approx(2.0) for w in walls)
    assert len(scene.ground_truth.rooms) == 4
    assert len(scene.ground_truth.walls) == 5  # three against the corridor, two between the rooms


def test_centreline_plan_round_trips_through_geojson(tmp_path, two_room_plan):
    write_floorplan(two_room_plan, tmp_path / "plan.geojson")
    again = read_floorplan(tmp_path / "plan.geojson")
    assert again.walls[0].thickness == pytest.approx(0.2)
    assert derive_scene(again).to_dict() == derive_scene(two_room_plan).to_dict()


def test_column_inside_a_room_gives_faces_facing_into_the_room():
    outline = [((0, 0), (6, 0)), ((6, 0), (6, 6)), ((6, 6), (0, 6)), ((0, 6), (0, 0))]
    column = [((2.5, 3), (3.5, 3))]
    scene = derive_scene(centreline_plan(outline + column, thickness=0.6))
    (room,) = scene.ground_truth.rooms
    assert len(room.planes) == 8
    inner = [p for p in scene.planes if 2.0 < p.centroid[0] < 4.0 and 2.0 < p.centroid[1] < 4.0]
    assert len(inner) == 4
    for p in inner:  # normals point away from the column, into the room
        assert (np.array(p.centroid[:2]) - (3.0, 3.0)) @ np.array(p.normal[:2]) > 0


@pytest.mark.parametrize("joined", [True, False])
def test_faces_at_a_reflex_corner_of_centreline_walls_have_their_full_length(joined):
    """An L-shaped room drawn on centrelines with 0.2 m walls: the two faces that meet at its reflex corner
    are 3.0 m, as on the centrelines (each wall's square cap closes the corner); the faces that end at convex
    corners lose half a thickness at each end (5.8 and 2.8 m)."""
    outline = [(0, 0), (6, 0), (6, 3), (3, 3), (3, 6), (0, 6), (0, 0)]
    lines = [outline] if joined else [outline[k : k + 2] for k in range(6)]
    walls = tuple(Wall(wall_footprint(LineString(line), 0.2), LineString(line), 0.2) for line in lines)
    scene = derive_scene(Floorplan(walls))
    assert sorted(round(p.length, 6) for p in scene.planes) == [2.8, 2.8, 3.0, 3.0, 5.8, 5.8]
    reflex = [p for p in scene.planes if math.isclose(p.length, 3.0)]
    assert all(np.isclose(p.segment, 2.9).all(axis=1).any() for p in reflex)  # each ends at the corner (2.9, 2.9)


def _two_rooms_split_by(*walls) -> Floorplan:
    """An 8 × 4 m box with the given wall footprints between its two halves."""
    outer = shapely.box(-0.2, -0.2, 8.2, 4.2).difference(shapely.box(0, 0, 8, 4))
    return Floorplan((Wall(outer), *(Wall(w) for w in walls)))


def test_a_wall_drawn_a_little_thicker_along_part_of_one_face_is_one_wall():
    """R2V draws a wall as rectangles that meet a few millimetres off: here the last metre of a 0.13 m wall is
    1.8 cm thicker on one side. That face stays one plane (its jog is within the 2 cm straightness) and runs
    slightly askew, so part of the strip between the faces is free space; the wall is still one GT wall."""
    scene = derive_scene(_two_rooms_split_by(shapely.box(3.935, 0, 4.065, 3.0), shapely.box(3.935, 3.0, 4.083, 4.0)))
    middle = sorted(p.id for p in scene.planes if 3.5 < p.centroid[0] < 4.5)
    assert len(scene.planes) == 8 and len(middle) == 2
    assert [w.planes for w in scene.ground_truth.walls] == [tuple(middle)]


def test_two_faces_with_free_space_between_them_are_no_wall():
    """Two 0.15 m walls with a 0.1 m shaft between them (a 0.4 m² sliver, no room): the rooms' faces look away
    from each other 0.4 m apart, but a quarter of the strip between them is free space, so they are no wall."""
    scene = derive_scene(_two_rooms_split_by(shapely.box(3.75, 0, 3.9, 4), shapely.box(4.0, 0, 4.15, 4)))
    assert scene.meta["sliver_cells"] == 1 and len(scene.ground_truth.rooms) == 2
    assert scene.ground_truth.walls == ()

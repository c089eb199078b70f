"""Robot runs: the simulator, the front end, the iSAM2 backend with concept factors, and the run's metrics."""

import math
import re

import gtsam
import numpy as np
import pytest
from shapely.geometry import LineString, Point

from f3dsg.concepts.detector import graph_changes
from f3dsg.errors import InvalidInputError
from f3dsg.evaluate.slam import aligned, run_metrics
from f3dsg.factors import ConceptFactors, plane_key, room_key
from f3dsg.floorplan.model import Floorplan, Opening, Wall, wall_footprint
from f3dsg.geometry import segment_endpoints, tangent
from f3dsg.scene import Concept, ConceptGraph
from f3dsg.slam.backend import Backend, odometry_factor, plane_factor, pose_key, start_prior
from f3dsg.slam.extraction import extract_segments
from f3dsg.slam.frontend import FrontEndSettings, MapPlanes, associate, converged_pairs
from f3dsg.slam.lidar import LidarSettings, cast, scan
from f3dsg.slam.odometry import OdometrySettings, measure_odometry, pose3, relative_motion
from f3dsg.slam.run import Association, Mapper, RunSettings, record, run_method, run_methods
from f3dsg.slam.trajectory import TrajectorySettings, plan_trajectory
from f3dsg.slam.world import NO_FACE, World

EXTERIOR, PARTITION = 0.2, 0.15
NOISELESS = RunSettings(
    lidar=LidarSettings(range_noise=0.0, dropout=0.0),
    odometry=OdometrySettings(translation=0.0, heading_per_metre=0.0, rotation=0.0, tight=1e-7),
)


def _wall(points, thickness):
    line = LineString(points)
    return Wall(wall_footprint(line, thickness), line, thickness)


def two_rooms(door: float = 0.9, third_room: bool = False) -> Floorplan:
    """An 8 x 4 m box split at x = 4 by a partition with a door at y 1.5 … 1.5 + door (centrelines; walls
    0.2 m outside, 0.15 m inside); optionally a closed third room at x 8 … 10 behind a door of ``door`` too."""
    walls = [_wall([(0, 0), (8, 0), (8, 4), (0, 4), (0, 0)], EXTERIOR), _wall([(4, 0), (4, 4)], PARTITION)]
    openings = [Opening.on_centreline(LineString([(4, 1.5), (4, 1.5 + door)]), PARTITION)]
    if third_room:
        walls.append(_wall([(8, 0), (10, 0), (10, 4), (8, 4)], EXTERIOR))
        openings.append(Opening.on_centreline(LineString([(8, 2.5), (8, 2.5 + 0.5)]), EXTERIOR))
    return Floorplan(tuple(walls), tuple(openings))


@pytest.fixture(scope="module")
def world():
    return World.of(two_rooms())


@pytest.fixture(scope="module")
def noisy_recording(world):
    return record(world, RunSettings(), seed=3)


def test_ray_casting_in_a_box_gives_the_exact_ranges(world):
    bearings = np.radians([-90.0, 0.0, 90.0, 180.0])
    ranges, surfaces = cast(world, np.array([2.0, 1.0, 0.0]), bearings, 20.0)
    inner = 0.5 * EXTERIOR
    np.testing.assert_allclose(ranges, [1 - inner, 4 - 0.5 * PARTITION - 2, 4 - inner - 1, 2 - inner], atol=1e-12)
    assert np.all(surfaces >= 0)
    turned, _ = cast(world, np.array([2.0, 1.0, math.pi / 2]), bearings, 20.0)  # the scan turns with the robot
    np.testing.assert_allclose(turned, np.roll(ranges, -1), atol=1e-12)
    short, missed = cast(world, np.array([2.0, 1.0, 0.0]), bearings, 1.0)
    assert np.isinf(short[1:]).all() and (missed[1:] == -1).all() and short[0] == pytest.approx(1 - inner)
    nothing, none = cast(world, np.array([2.0, 1.0, 0.0]), bearings, 0.5)
    assert np.isinf(nothing).all() and (none == -1).all()


def test_rays_pass_through_an_opening(world):
    ranges, surfaces = cast(world, np.array([2.0, 1.95, 0.0]), np.array([0.0]), 20.0)
    assert ranges[0] == pytest.approx(8 - 0.5 * EXTERIOR - 2)  # the far wall of the other room
    assert world.surface_faces[surfaces[0]] != NO_FACE


def test_a_scan_from_a_noiseless_sensor_recovers_the_room_faces(world):
    lidar = LidarSettings(range_noise=0.0, dropout=0.0)
    pose = np.array([2.0, 1.0, 0.4])
    sensed = scan(world, pose, lidar, np.random.default_rng(0))
    segments = extract_segments(sensed.ranges, sensed.bearings, lidar.range_noise)
    room = next(r for r in world.truth.ground_truth.rooms if r.centroid[0] < 4)
    rotation = np.array([[math.cos(pose[2]), -math.sin(pose[2])], [math.sin(pose[2]), math.cos(pose[2])]])
    for face_id in room.planes:
        face = world.truth.plane(face_id)
        found = [s for s in segments if np.bincount(np.maximum(sensed.faces[s.beams], 0)).argmax() == face_id]
        assert len(found) == 1, f"face {face_id} seen as {len(found)} segments"
        normal = rotation @ found[0].normal
        ends = found[0].ends @ rotation.T + pose[:2]
        assert math.degrees(math.acos(min(1.0, normal @ face.normal_2d))) < 0.5
        assert np.abs((ends - face.centroid[:2]) @ face.normal_2d).max() < 0.01
        # the partition's face runs on past the door: one plane, as the ground truth has it (DESIGN.md §5)
        assert found[0].length == pytest.approx(face.length, abs=0.05)


def test_the_two_faces_of_a_wall_never_become_one_plane(world, noisy_recording):
    association = Association()
    run_method(noisy_recording, "planes", association=association)
    segments = [s for frame in noisy_recording.segments for s in frame]
    keyframes = [k for k, frame in enumerate(noisy_recording.segments) for _ in frame]
    planes = [p for frame in association.planes for p in frame]
    poses = noisy_recording.trajectory.poses
    normals: dict[int, list[np.ndarray]] = {}
    for segment, k, plane in zip(segments, keyframes, planes):
        c, s = math.cos(poses[k][2]), math.sin(poses[k][2])
        normals.setdefault(plane, []).append(np.array([[c, -s], [s, c]]) @ segment.normal)
    for plane, seen in normals.items():
        assert min(a @ b for a in seen for b in seen) > 0.9, f"plane {plane} joins segments facing opposite ways"
    walls = world.truth.ground_truth.walls
    assert walls and len(normals) >= len(world.truth.planes)


def test_perfect_odometry_and_noiseless_scans_give_an_ate_under_a_millimetre(world):
    recording = record(world, NOISELESS, seed=0)
    runs = run_methods(recording, ["odometry", "planes"], NOISELESS)
    for run in runs.values():
        assert run_metrics(recording, run).ate_rmse < 1e-3
    assert run_metrics(recording, runs["planes"]).map.rmse < 2e-3


def test_two_runs_with_one_seed_are_identical(world):
    first, second = record(world, RunSettings(), seed=11), record(world, RunSettings(), seed=11)
    np.testing.assert_array_equal(first.trajectory.poses, second.trajectory.poses)
    np.testing.assert_array_equal(first.motion_sigmas, second.motion_sigmas)
    for a, b in zip(first.scans, second.scans):
        np.testing.assert_array_equal(a.ranges, b.ranges)
    runs = [run_method(r, "planes") for r in (first, second)]
    np.testing.assert_array_equal(runs[0].poses, runs[1].poses)
    assert runs[0].scene == runs[1].scene
    other = record(world, RunSettings(), seed=12)
    assert not np.array_equal(other.scans[0].ranges, first.scans[0].ranges, equal_nan=True)


def test_odometry_drifts_as_configured():
    settings = OdometrySettings()
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]] * 1)
    rng = np.random.default_rng(0)
    motions = [measure_odometry(poses, settings, rng)[0] for _ in range(4000)]
    errors = np.array([[m.x() - 1.0, m.y(), m.rotation().yaw()] for m in motions])
    np.testing.assert_allclose(errors.std(axis=0), [0.02, 0.02, math.radians(1.0)], rtol=0.06)
    np.testing.assert_allclose(
        relative_motion(np.array([1.0, 2.0, math.pi / 2]), np.array([1.0, 3.0, math.pi])),
        [1.0, 0.0, math.pi / 2],
        atol=1e-12,
    )


def test_the_route_visits_every_reachable_room_with_clearance_and_keyframes_as_configured():
    plan = two_rooms(third_room=True)
    world = World.of(plan)
    settings = TrajectorySettings()
    trajectory = plan_trajectory(world, settings)
    rooms = {r.id for r in world.truth.ground_truth.rooms}
    assert len(rooms) == 3 and len(trajectory.unreachable) == 1  # a 0.5 m door leaves no 0.3 m clearance
    assert set(trajectory.rooms) == rooms - set(trajectory.unreachable)
    steps = np.diff(trajectory.poses, axis=0)
    assert np.all(np.hypot(steps[:, 0], steps[:, 1]) <= settings.keyframe_distance + 1e-9)
    turns = np.abs(np.remainder(steps[:, 2] + math.pi, math.tau) - math.pi)
    assert np.all(turns <= settings.keyframe_angle + 1e-9)
    assert np.all(np.diff(trajectory.times) > 0)
    solid = plan.walls_union().difference(plan.openings[0].region)
    assert solid.distance(LineString(trajectory.path)) >= settings.clearance - settings.resolution
    # the route ends by entering the first room after the start again
    first = world.cells[trajectory.rooms[1]]
    inside = [k for k, p in enumerate(trajectory.path) if first.contains(Point(*p))]
    assert inside[-1] == len(trajectory.path) - 1 and min(inside) < 0.5 * len(trajectory.path)


def test_a_plan_without_room_for_the_robot_is_refused():
    narrow = Floorplan((_wall([(0, 0), (3, 0), (3, 0.5), (0, 0.5), (0, 0)], 0.1),))
    with pytest.raises(InvalidInputError, match="clearance"):
        plan_trajectory(World.of(narrow))
    with pytest.raises(InvalidInputError, match="resolution"):
        TrajectorySettings(resolution=0.5)


def _room_graph(backend, planes):
    """Four planes of a 4 x 4 m room seen from two keyframes, and its classic room factor."""
    noise = [0.01, 0.01, 0.02]
    backend.add(("start",), start_prior(gtsam.Pose3(), 1e-4))
    backend.insert(pose_key(0), gtsam.Pose3())
    backend.add(
        ("odometry", 1),
        odometry_factor(1, gtsam.Pose3(gtsam.Rot3(), np.array([1.0, 0, 0])), [1e-3, 1e-3, 0.02, 0.02, 0.02, 1e-3]),
    )
    backend.insert(pose_key(1), gtsam.Pose3(gtsam.Rot3(), np.array([1.05, 0.02, 0])))
    for j, (n, d) in enumerate(planes):
        measurement = np.array([*n, 0.0, d])
        backend.insert(plane_key(j), gtsam.OrientedPlane3(measurement))
        for k in (0, 1):
            seen = gtsam.OrientedPlane3(measurement).transform(gtsam.Pose3(gtsam.Rot3(), np.array([k, 0, 0])))
            backend.add(("plane", k, j), plane_factor(k, j, seen.planeCoefficients(), noise))


def test_removing_a_room_factor_leaves_a_graph_that_still_optimises():
    from f3dsg.scene import Plane

    backend = Backend()
    walls = [((1.0, 0.0), 2.0), ((-1.0, 0.0), 2.0), ((0.0, 1.0), 2.0), ((0.0, -1.0), 2.0)]
    _room_graph(backend, walls)
    planes = [Plane(j, (-d * n[0], -d * n[1], 0.5), (n[0], n[1], 0.0), 4.0) for j, (n, d) in enumerate(walls)]
    room = Concept(7, (0, 1, 2, 3), (0.3, -0.2), ((1e-3, 0.0), (0.0, 1e-3)), 1.0)
    backend.insert(room_key(7), np.array(room.centroid))
    backend.add(("concept", "room", 7), ConceptFactors("classic").factor("room", room, planes))
    backend.update()
    assert np.allclose(backend.estimate.atPoint2(room_key(7)), 0.0, atol=1e-3)  # the room's centre
    backend.remove(("concept", "room", 7))
    backend.update(iterations=2)
    assert room_key(7) in backend.held and not backend.has(("concept", "room", 7))
    assert backend.pose(1).x() == pytest.approx(1.0, abs=1e-3)
    remaining = gtsam.NonlinearFactorGraph()
    factors = backend.isam.getFactorsUnsafe()
    for i in range(factors.size()):
        if factors.exists(i):
            remaining.add(factors.at(i))
    assert remaining.size() == factors.nrFactors()
    start = gtsam.Values(backend.estimate)
    start.update(pose_key(1), gtsam.Pose3(gtsam.Rot3.Yaw(0.05), np.array([1.3, -0.2, 0.0])))
    result = gtsam.LevenbergMarquardtOptimizer(remaining, start, gtsam.LevenbergMarquardtParams()).optimize()
    assert result.atPose3(pose_key(1)).x() == pytest.approx(1.0, abs=1e-3)
    assert remaining.error(result) < remaining.error(start)


class ScriptedConcepts:
    """A concept layer that makes rooms and walls appear, change and vanish on a script of steps."""

    def __init__(self):
        self.graph, self.step = ConceptGraph(), 0

    def update(self, scene):
        ids = sorted(p.id for p in scene.planes)

        def concept(cid, members):
            return Concept(cid, tuple(members), (0.0, 0.0), ((0.01, 0.0), (0.0, 0.01)), 0.9)

        script = [
            ConceptGraph((concept(1, ids[:3]),), (concept(5, ids[:2]),)),
            ConceptGraph((concept(1, ids[:4]), concept(2, ids[-3:])), (concept(5, ids[:2]),)),
            ConceptGraph((concept(2, ids[-3:]),), ()),
            ConceptGraph((concept(3, ids[1:4]),), (concept(6, ids[2:4]),)),
            ConceptGraph(),
        ]
        before, self.graph = self.graph, script[min(self.step, len(script) - 1)]
        self.step += 1
        return graph_changes(before, self.graph)


def _factor_planes(mapper) -> dict:
    """The plane keys of each live concept factor in the backend, by (kind, id)."""
    return {(tag[1], tag[2]): mapper.backend.keys_of[tag][1:] for tag in mapper.backend.tags("concept")}


def test_live_concept_factors_always_equal_the_concept_graph(noisy_recording):
    association = Association()
    run_method(noisy_recording, "planes", association=association)
    settings = RunSettings(detect_every=4)
    mapper = Mapper(noisy_recording, "classic", settings, association, ScriptedConcepts)
    seen = set()
    for k in range(len(noisy_recording.trajectory.poses)):
        mapper.step(k)
        live = mapper.live_concepts()
        graph = mapper.concepts.graph
        expected = {("room", c.id): c.planes for c in graph.rooms} | {("wall", c.id): c.planes for c in graph.walls}
        assert live == set(expected) and _factor_planes(mapper) == {
            k: tuple(map(plane_key, v)) for k, v in expected.items()
        }
        seen |= live
    assert mapper.concepts.step >= 5 and {("room", 1), ("room", 2), ("room", 3), ("wall", 5), ("wall", 6)} <= seen
    result = mapper.result()
    assert result.concept_steps == mapper.concepts.step and np.all(np.isfinite(result.poses))


def test_the_learned_run_keeps_its_factors_equal_to_its_detections(noisy_recording):
    association = Association()
    run_method(noisy_recording, "planes", association=association)
    mapper = Mapper(noisy_recording, "learned", RunSettings(), association, None)
    for k in range(len(noisy_recording.trajectory.poses)):
        mapper.step(k)
        graph = mapper.concepts.graph
        expected = {("room", c.id): c.planes for c in graph.rooms} | {("wall", c.id): c.planes for c in graph.walls}
        assert mapper.live_concepts() == set(expected)
        assert _factor_planes(mapper) == {k: tuple(map(plane_key, v)) for k, v in expected.items()}
    result = mapper.result()
    metrics = run_metrics(noisy_recording, result)
    assert result.graph.rooms and metrics.rooms["iou"] > 0.5
    assert metrics.ate_rmse < 0.05


class ScenesSeen:
    """A concept layer that keeps the plane sets it is given and finds nothing."""

    def __init__(self):
        self.scenes, self.graph = [], ConceptGraph()

    def update(self, scene):
        self.scenes.append(scene)
        return graph_changes(self.graph, self.graph)


def test_the_concept_layer_is_given_a_plane_anew_only_once_it_has_moved(noisy_recording):
    # every backend update moves every plane by a hair; the concept layer sees a plane again as it was until it has
    # moved more than the tolerance, so that an incremental detector redoes only what really changed
    mapper = Mapper(noisy_recording, "classic", RunSettings(), _association(noisy_recording), ScenesSeen)
    for k in range(len(noisy_recording.trajectory.poses)):
        mapper.step(k)
    kept = moved = 0
    for before, after in zip(mapper.concepts.scenes, mapper.concepts.scenes[1:]):
        old = {p.id: p for p in before.planes}
        for plane in after.planes:
            if plane.id in old and plane == old[plane.id]:
                kept += 1
            elif plane.id in old:
                ends = [
                    segment_endpoints(np.array([p.centroid[:2]]), np.array([p.normal[:2]]), np.array([p.length]))[0]
                    for p in (plane, old[plane.id])
                ]
                assert np.linalg.norm(ends[0] - ends[1], axis=1).max() > RunSettings().report_tolerance
                moved += 1
    assert kept > moved > 0


def test_the_oracle_finds_the_ground_truth_of_the_map(noisy_recording):
    run = run_method(noisy_recording, "oracle", association=_association(noisy_recording))
    metrics = run_metrics(noisy_recording, run)
    assert metrics.rooms["iou"] == 1.0 and metrics.walls["iou"] == 1.0
    # its classic factors put each centroid at the mean of the planes, which the run's graph reports
    assert metrics.centroids.rooms.matched == 2
    assert metrics.centroids.rooms.rmse == pytest.approx(metrics.centroids.rooms.mean_of_planes_rmse, abs=0.01)
    assert {len(r.planes) for r in run.scene.ground_truth.rooms} >= {4}


def _association(recording):
    association = Association()
    run_method(recording, "planes", association=association)
    return association


def test_a_segment_joins_the_plane_it_overlaps_not_the_one_it_only_continues():
    planes = MapPlanes(
        np.array([0, 1]),
        np.array([[0.0, -1.0], [0.0, -1.0]]),
        np.array([3.0, 3.0]),
        np.array([-4.0, 0.15]),
        np.array([-0.15, 4.0]),
    )  # y = 3 seen from below, x < -0.15 and x > 0.15
    from f3dsg.slam.extraction import Segment

    def segment(x0, x1):
        ends = np.array([[x0, 3.0], [x1, 3.0]])
        return Segment(ends.mean(0), np.array([0.0, -1.0]), x1 - x0, ends, 0.01, 0.01, np.arange(10))

    found = associate(
        [segment(-2.0, -0.2), segment(0.5, 1.5), segment(-0.1, 0.1), segment(4.02, 5.0)],
        np.zeros(3),
        np.diag([1e-4, 1e-4, 1e-4]),
        planes,
        FrontEndSettings(),
    )
    assert found == [0, 1, None, None]
    assert converged_pairs(planes, FrontEndSettings()) == ([], [])
    overlapping = MapPlanes(
        np.array([0, 1]), planes.normals, np.array([3.0, 3.01]), np.array([-4.0, -1.0]), np.array([0.0, 4.0])
    )
    assert converged_pairs(overlapping, FrontEndSettings()) == ([(0, 1)], [])


def test_a_short_plane_that_lies_on_a_longer_one_merges_into_it_though_its_normal_is_degrees_off():
    """A 0.5 m plane turned 6° (a wall end's few scan points) on a 4 m plane's line merges into it, named as the
    plane that lies on the other, older or not; 10 cm in front of it, or mostly beyond its end, it does not; two
    long planes 6° apart do not converge."""

    def planes(*rows):  # (centroid, angle of the normal from -y, length) per plane
        normals = np.array([[math.sin(a), -math.cos(a)] for _, a, _ in rows])
        centroids = np.array([c for c, _, _ in rows])
        middle = np.einsum("ki,ki->k", centroids, tangent(normals))
        lengths = np.array([length for *_, length in rows])
        return MapPlanes(
            np.arange(len(rows)),
            normals,
            -np.einsum("ki,ki->k", centroids, normals),
            middle - lengths / 2,
            middle + lengths / 2,
        )

    wall, tilt = ((0.0, 3.0), 0.0, 4.0), math.radians(6.0)
    assert converged_pairs(planes(wall, ((1.0, 3.0), tilt, 0.5)), FrontEndSettings()) == ([(0, 1)], [1])
    assert converged_pairs(planes(((1.0, 3.0), tilt, 0.5), wall), FrontEndSettings()) == ([(0, 1)], [0])
    assert converged_pairs(planes(wall, ((1.0, 2.9), tilt, 0.5)), FrontEndSettings()) == ([], [])
    assert converged_pairs(planes(wall, ((2.15, 3.0), tilt, 0.5)), FrontEndSettings()) == ([], [])
    assert converged_pairs(planes(wall, ((1.0, 3.0), tilt, 0.5)), FrontEndSettings(lie_on_angle=0.05)) == ([], [])
    assert converged_pairs(planes(wall, ((0.5, 3.0), tilt, 3.0)), FrontEndSettings()) == ([], [])


def test_a_plane_that_lies_on_a_longer_one_shapes_the_merged_extent_but_measures_it_no_more(world):
    """Seed 0's run merges a short plane into a longer one it lies on (its normal degrees off): its segments leave
    the backend but stay in the map, every other segment still measures its plane, and a replay of the run's
    decisions gives the same trajectory."""
    recording = record(world, RunSettings(), seed=0)
    association = Association()
    mapper = Mapper(recording, "planes", RunSettings(), association, None)
    for k in range(len(recording.trajectory.poses)):
        mapper.step(k)
    run = mapper.result()
    assert [p for planes in association.lying.values() for p in planes] == [10]
    shaping, segments = mapper.shaping, range(len(mapper.map.plane))
    assert shaping and all(mapper.map.plane[m] != 10 for m in shaping)
    assert all(
        mapper.backend.has(("plane", mapper.map.keyframe[m], mapper.map.index[m])) != (m in shaping) for m in segments
    )
    planes = mapper._map_planes()
    for m in shaping:
        row = int(np.searchsorted(planes.ids, mapper.map.plane[m]))
        along = mapper.map.placed.view()[m] @ tangent(planes.normals[row])
        assert planes.lo[row] - 1e-9 <= along.min() and along.max() <= planes.hi[row] + 1e-9
    assert np.array_equal(run_method(recording, "planes", association=association).poses, run.poses)


def test_the_ate_alignment_removes_a_rigid_motion():
    truth = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.5], [0, 2, 1.0]], dtype=float)
    c, s = math.cos(0.3), math.sin(0.3)
    moved = np.column_stack([truth[:, :2] @ np.array([[c, s], [-s, c]]) + [2.0, -1.0], truth[:, 2] + 0.3])
    _, _, ate = aligned(truth, moved, np.arange(4.0))
    assert ate < 1e-9
    _, _, off = aligned(truth, moved + [0.1, 0, 0] * np.array([[1], [0], [0], [0]]), np.arange(4.0))
    assert off > 0.01
    assert pose3(np.array([1.0, 2.0, 0.5])).rotation().yaw() == pytest.approx(0.5)


def test_tuning_the_factor_covariances_runs_every_setting_on_the_same_recordings(tmp_path):
    from f3dsg.datasets import PlanSource
    from f3dsg.evaluate.slam_report import tune_slam
    from f3dsg.floorplan import write_floorplan

    write_floorplan(two_rooms(), tmp_path / "plan.geojson")
    grid = {"alpha": (1e-4, 1.0), "classic_variance": (1e-3, 1e-1)}
    result = tune_slam([(PlanSource("two rooms", path=str(tmp_path / "plan.geojson")), 4)], grid, progress=False)
    assert [r.method for r in result.rows] == ["planes", "learned", "learned", "classic", "classic"]
    assert result.mean_ate["alpha"] == {v: r.ate_rmse for r in result.rows if r.knob == "alpha" for v in [r.value]}
    assert set(result.mean_ate["classic_variance"]) == {1e-3, 1e-1}
    assert result.best["alpha"] in grid["alpha"] and result.best["classic_variance"] in grid["classic_variance"]
    assert all(0 < r.ate_rmse < 0.05 for r in result.rows)
    assert "best classic_variance:" in str(result) and result.as_dict()["rows"][0]["method"] == "planes"


def test_concept_factors_with_free_centroids_leave_the_trajectory_where_the_planes_put_it(noisy_recording):
    """κ = ρ' − f(planes) on a free ρ' can always be zeroed by ρ' alone, so it adds no information on the
    planes or the poses: the oracle's rooms and walls (the ceiling) leave the planes-only estimate unchanged."""
    association = _association(noisy_recording)
    planes = run_method(noisy_recording, "planes", association=association)
    oracle = run_method(noisy_recording, "oracle", association=association)
    assert oracle.concept_steps > 3 and oracle.graph.rooms
    np.testing.assert_allclose(oracle.poses, planes.poses, atol=1e-5)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: LidarSettings(range_noise=-0.01), "LidarSettings.range_noise must be a finite number at least 0"),
        (lambda: LidarSettings(dropout=1.0), "dropout must lie in [0, 1)"),
        (lambda: TrajectorySettings(speed=float("nan")), "TrajectorySettings.speed must be a finite number above 0"),
        (lambda: OdometrySettings(translation=True), "OdometrySettings.translation must be a finite number"),
        (lambda: RunSettings(alpha=0.0), "RunSettings.alpha must be a finite number above 0"),
        (lambda: RunSettings(detect_every=0), "detect_every must be a positive integer"),
        (
            lambda: RunSettings(report_tolerance=-0.01),
            "RunSettings.report_tolerance must be a finite number at least 0",
        ),
        (lambda: FrontEndSettings(min_overlap="0.1"), "FrontEndSettings.min_overlap must be a finite number"),
    ],
)
def test_settings_that_cannot_run_are_refused_by_name(make, message):
    with pytest.raises(InvalidInputError, match=re.escape(message)):
        make()


class RoomOfPlanes:
    """A concept layer whose one room is a fixed pair of planes, as long as both are in the map."""

    def __init__(self, pair):
        self.pair, self.graph = pair, ConceptGraph()

    def update(self, scene):
        present = {p.id for p in scene.planes}
        members = tuple(p for p in self.pair if p in present)
        rooms = (Concept(1, members, (0.0, 0.0), ((1e-3, 0.0), (0.0, 1e-3)), 1.0),) if len(members) == 2 else ()
        before, self.graph = self.graph, ConceptGraph(rooms)
        return graph_changes(before, self.graph)


def test_merging_the_planes_of_a_concept_keeps_the_run_going(noisy_recording):
    """Two map planes of one face merge while a room holds exactly these two (the oracle meets this when a face
    was mapped twice): the merged plane keeps only a weak prior, and the room's factor goes in the same update."""
    association = _association(noisy_recording)
    step, merges = min(association.merges.items())
    pair = merges[0]
    settings = RunSettings(detect_every=5)
    mapper = Mapper(noisy_recording, "classic", settings, association, lambda: RoomOfPlanes(pair))
    for k in range(step + 6):
        mapper.step(k)
        if k >= step:
            assert mapper.live_concepts() == set() and plane_key(pair[1]) in mapper.backend.held
    assert np.all(np.isfinite(mapper.result().poses))


def test_a_run_with_no_wall_to_count_leaves_the_mean_wall_iou_defined():
    from f3dsg.evaluate.slam_report import REPORT_METRICS, summarise

    def run(walls_iou):
        metrics = {key: 1.0 for _, key, _ in REPORT_METRICS}
        return {"set": "r2v", "methods": {"learned": {**metrics, "walls_iou": walls_iou}}}

    summary = summarise([run(0.5), run(float("nan")), run(0.7)])
    assert summary["r2v"]["learned"]["walls_iou"] == pytest.approx(0.6)
    assert summary["all"]["learned"]["rooms_iou"] == 1.0

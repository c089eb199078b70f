"""R2V LIFULL importer: real fixture plans, the full data set when it is there, malformed files."""

from __future__ import annotations

import json
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString

from f3dsg.errors import InvalidInputError
from f3dsg.floorplan import r2v
from f3dsg.floorplan.r2v import (
    R2V_ENV_VAR,
    R2VPlanError,
    find_r2v_root,
    import_r2v_dataset,
    import_r2v_plan,
    r2v_plan_ids,
    r2v_plan_path,
    r2v_split,
    read_r2v,
    snap_wall_ends,
)
from f3dsg.scene import Scene

FIXTURES = Path(__file__).parent / "fixtures" / "r2v"
HAND_CHECKED = "03b1679c72ca802a4390dc1b2d60f792/0004"
REJECTED_OPEN = {
    "09ec84fddc3b9e2acb4f43d450f23c99/0002",
    "00dab7edf9064557f56462f661acae5a/0002",
    "08c0bf2757e0352d22a5baf692a6ee8a/0001",
}
KNOWN_REASONS = {
    "empty file",
    "malformed line",
    "malformed file",
    "missing file",
    "unknown category",
    "no walls",
    "no room labels",
    "no enclosed rooms",
    "open to the outside",
    "leaking rooms",
    "invalid plan",
    "implausible extent",
}


@pytest.fixture(scope="module")
def fixture_report():
    return import_r2v_dataset(FIXTURES, progress=False)


def _write(tmp_path: Path, text: str, name: str = "plan.txt") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


BOX_PLAN = (
    "0\t0\t100\t0\twall\t1\t1\n"
    "100\t0\t100\t80\twall\t1\t1\n"
    "100\t80\t0\t80\twall\t1\t1\n"
    "0\t80\t0\t0\twall\t1\t1\n"
    "40\t30\t60\t50\tbedroom\t1\t1\n"
)


# --------------------------------------------------------------------------------------------------
# Fixtures: layout, licence, ids


def test_fixture_folder_keeps_the_dataset_layout():
    assert (FIXTURES / "LICENSE").read_text().startswith("MIT License")
    assert "MIT" in (FIXTURES / "README.md").read_text()
    ids = r2v_plan_ids(FIXTURES)
    assert len(ids) == 28
    assert ids == sorted(ids) and len(set(ids)) == len(ids)
    for plan_id in ids:
        path = r2v_plan_path(FIXTURES, plan_id)
        assert path.is_file()
        assert path.relative_to(FIXTURES).parts[:2] == ("data", "floorplan_representation")
        assert r2v.r2v_plan_id(path) == plan_id
    # the dataset folder or its data/floorplan_representation give the same ids
    assert r2v_plan_ids(FIXTURES / "data" / "floorplan_representation") == ids


def test_plan_ids_reject_bad_input(tmp_path):
    with pytest.raises(InvalidInputError, match="no R2V plan files"):
        r2v_plan_ids(tmp_path)
    with pytest.raises(InvalidInputError, match="not an R2V plan id"):
        r2v_plan_path(FIXTURES, "../../etc/passwd")


# --------------------------------------------------------------------------------------------------
# One plan checked by hand
#
# 03b1679c…/0004 is a 1K flat, 410 × 1121 px. Walls (px): the outline x = 19 / 429, y = 188 / 1309;
# x = 205 from y 246 to 730 with rooms to its left at y 246–499 (bathroom), 499–641 (restroom),
# 641–730 (closet); y = 730 across (bedroom below, 410 × 579 px); the kitchen and entrance share the
# L-shaped cell right of x = 205 (x = 291 and y = 268 cut its top-left corner). The top-left corner
# holds three cells of 0.05–0.4 m² (one with a closet label): below MIN_ROOM_AREA, so no rooms.
# Scale: doors 64, 82, 87, 96, 108, 114, 169, 266 px → lower quartile 85.75 px ↦ 0.70 m; toilet 103
# px ↦ 0.75 m; bathtub 164 px ↦ 1.20 m; the median of the three is the bathtub's, 1.2 / 164 m/px.
# Faces (walls 0.12 m = 16.4 px thick): 4 planes in each rectangle, 6 in the L (no door reaches
# 2 m: the widest, 266 px, is 1.95 m); 22 planes. Walls: y = 499, y = 641, y = 730 twice (closet and
# kitchen against the bedroom's one face), x = 205 three times: 7.


def test_hand_checked_plan():
    path = r2v_plan_path(FIXTURES, HAND_CHECKED)
    plan, scene = import_r2v_plan(path, HAND_CHECKED)
    s = 1.2 / 164
    assert plan.meta["metres_per_pixel"] == pytest.approx(s)
    assert plan.meta["scale_rule"] == "cues"
    assert plan.meta["scale_cues"] == pytest.approx({"door": 0.70 / 85.75, "toilet": 0.75 / 103, "bathtub": s})
    assert plan.meta["plan_id"] == HAND_CHECKED and plan.meta["split"] == r2v_split(HAND_CHECKED)
    assert len(plan.walls) == 14 and len(plan.openings) == 8 and len(plan.rooms) == 7
    assert all(w.thickness == r2v.WALL_THICKNESS for w in plan.walls)
    assert sorted(o.width for o in plan.openings) == pytest.approx(
        sorted(v * s for v in (114, 82, 87, 108, 96, 64, 169, 266))
    )

    gt = scene.ground_truth
    assert len(scene.planes) == 22
    assert len(gt.rooms) == 5
    assert len(gt.walls) == 7
    labels = {v: k for k, v in scene.meta["room_labels"].items()}
    assert set(labels) == {"bedroom", "bathroom", "restroom", "closet", "entrance+kitchen"}
    rooms = {r.id: r for r in gt.rooms}
    plane_counts = {name: len(rooms[int(rid)].planes) for name, rid in labels.items()}
    assert plane_counts == {"bedroom": 4, "bathroom": 4, "restroom": 4, "closet": 4, "entrance+kitchen": 6}

    t = r2v.WALL_THICKNESS
    bedroom = rooms[int(labels["bedroom"])]
    lengths = sorted(scene.plane(i).length for i in bedroom.planes)
    assert lengths == pytest.approx([410 * s - t] * 2 + [579 * s - t] * 2)
    assert shapely.Polygon(bedroom.polygon).area == pytest.approx((410 * s - t) * (579 * s - t))
    # image (224, 1019.5) → map ((224 − 19)·s, (1309 − 1019.5)·s)
    assert bedroom.centroid == pytest.approx((205 * s, 289.5 * s))
    bathroom = rooms[int(labels["bathroom"])]
    assert sorted(scene.plane(i).length for i in bathroom.planes) == pytest.approx(
        [186 * s - t] * 2 + [253 * s - t] * 2
    )

    stats = r2v.plan_stats(plan, scene)
    assert stats["labels_outside"] == 1
    assert stats["labels_outside_where"] == {"small cell": 1}
    assert stats["labels_outside_categories"] == {"closet": 1}
    assert stats["rooms_unlabelled"] == 0 and stats["rooms_leaking"] == 0


def test_map_frame_is_y_up_and_starts_at_the_origin():
    plan = read_r2v(r2v_plan_path(FIXTURES, HAND_CHECKED))
    minx, miny, maxx, maxy = shapely.union_all([w.centreline for w in plan.walls]).bounds
    s = plan.meta["metres_per_pixel"]
    assert (minx, miny) == pytest.approx((0.0, 0.0))
    assert (maxx, maxy) == pytest.approx((410 * s, 1121 * s))
    centre = {r.label: r.polygon.centroid for r in plan.rooms}
    # the entrance is at the top of the image (y = 254 px), the bedroom near its bottom (y = 984 px)
    assert centre["entrance"].y > centre["kitchen"].y > centre["bedroom"].y
    assert centre["entrance"].y == pytest.approx((1309 - 254.5) * s)


def test_every_face_normal_points_into_its_room(fixture_report):
    for plan_id, scene in fixture_report.scenes.items():
        for room in scene.ground_truth.rooms:
            polygon = shapely.Polygon(room.polygon)
            for pid in room.planes:
                plane = scene.plane(pid)
                probe = np.array(plane.centroid[:2]) + 0.05 * np.array(plane.normal[:2])
                assert polygon.covers(shapely.Point(probe)), (plan_id, room.id, pid)


# --------------------------------------------------------------------------------------------------
# Fixture set


def test_fixtures_import_or_are_rejected_with_a_reason(fixture_report):
    report = fixture_report
    ids = r2v_plan_ids(FIXTURES)
    assert report.plan_ids == ids
    assert set(report.scenes) | set(report.failures) == set(ids)
    assert not set(report.scenes) & set(report.failures)
    assert set(report.failures) == REJECTED_OPEN
    for plan_id, failure in report.failures.items():
        assert failure.reason == "open to the outside"
        assert str(r2v_plan_path(FIXTURES, plan_id)) in failure.message and "line " in failure.message
    summary = report.summary()
    assert summary["plans"] == 28 and summary["imported"] == 25 and summary["rejected"] == 3
    assert summary["rejected_by_reason"] == {"open to the outside": 3}
    assert summary["planes"] == sum(len(s.planes) for s in report.scenes.values())
    assert summary["rooms"] == sum(summary["rooms_by_plane_count"].values())
    assert summary["scale_rules"] == {"cues": 24, "extent fallback": 1}
    for plan_id, scene in report.scenes.items():
        assert scene.planes and scene.ground_truth.rooms, plan_id
        assert all(room.planes for room in scene.ground_truth.rooms), plan_id
        text = json.dumps(scene.to_dict(), allow_nan=False)
        assert Scene.from_dict(json.loads(text)).to_dict() == scene.to_dict()


def test_an_imported_plan_survives_geojson(tmp_path):
    from f3dsg.floorplan import derive_scene, read_floorplan, write_floorplan

    plan, scene = import_r2v_plan(r2v_plan_path(FIXTURES, HAND_CHECKED), HAND_CHECKED)
    write_floorplan(plan, tmp_path / "plan.geojson")
    back = read_floorplan(tmp_path / "plan.geojson")
    assert back.meta == json.loads(json.dumps(plan.meta))
    again = derive_scene(back)
    assert len(again.planes) == len(scene.planes)
    for a, b in zip(again.planes, scene.planes):
        assert a.length == pytest.approx(b.length) and a.centroid == pytest.approx(b.centroid)
        assert a.normal == pytest.approx(b.normal)
    assert [w.planes for w in again.ground_truth.walls] == [w.planes for w in scene.ground_truth.walls]
    assert again.meta["room_labels"] == scene.meta["room_labels"]


def test_rejected_plans_import_when_asked():
    for plan_id in REJECTED_OPEN:
        plan, scene = import_r2v_plan(r2v_plan_path(FIXTURES, plan_id), plan_id, reject_open=False)
        hits = r2v.label_rooms(plan, scene)
        assert "open" in r2v.label_places(plan, hits)


def test_leaking_rooms_are_counted_and_can_be_rejected(fixture_report):
    leaking = {i for i, s in fixture_report.stats.items() if s["rooms_leaking"]}
    assert "02557a7f9b6cd413c28725c164464c78/0001" in leaking
    report = import_r2v_dataset(FIXTURES, progress=False, reject_leaking=True)
    assert {i for i, f in report.failures.items() if f.reason == "leaking rooms"} == leaking


def test_apartment_sizes_are_plausible(fixture_report):
    by_label: dict[str, list[float]] = {}
    for plan_id, stats in fixture_report.stats.items():
        total = sum(stats["room_areas"])
        assert 10.0 < total < 160.0, (plan_id, total)
        ids = [r.id for r in fixture_report.scenes[plan_id].ground_truth.rooms]
        for rid, labels in stats["room_labels_by_id"].items():
            if len(labels) == 1:
                by_label.setdefault(labels[0], []).append(stats["room_areas"][ids.index(int(rid))])
    # annotations are real: a few 'bedrooms' are box rooms of 2–4 m²
    assert all(1.5 < a < 30.0 for a in by_label["bedroom"]), by_label["bedroom"]
    assert all(0.6 < a < 6.0 for a in by_label["restroom"] + by_label["bathroom"])
    # a Japanese bedroom is mostly 6 jō (9.7 m²), a toilet room about 0.8 × 1.4 m
    assert 7.0 < float(np.median(by_label["bedroom"])) < 13.0
    assert 0.9 < float(np.median(by_label["restroom"])) < 1.8


def test_non_axis_walls_give_non_axis_planes(fixture_report):
    scene = fixture_report.scenes["03687638392e51ab3c179728b8ef8c24/0002"]
    normals = np.array([p.normal[:2] for p in scene.planes])
    oblique = np.abs(normals).min(axis=1) > 0.1
    # 14 non-axis walls; the short pieces of the curved balcony give faces under 0.3 m
    assert oblique.sum() == 8


def test_odd_but_valid_lines_are_read():
    # 6-field lines (no dump2), point marks, non-integer coordinates, a zero-length door
    for plan_id in (
        "0172ea0a75a4e24d680e7c47110a9b11/0001",
        "067da21aa1d6f5d5f1a1819f7f70e85f/0001",
        "0114f8b3423d953fafd3bc930f9bdeb9/0002",
    ):
        plan, scene = import_r2v_plan(r2v_plan_path(FIXTURES, plan_id), plan_id)
        assert scene.planes
    plan = read_r2v(r2v_plan_path(FIXTURES, "005792699c92c6bf4bf1595200b63ab7/0001"))
    assert plan.meta["zero_length_segments"] == {"door": 1}


def test_scale_fallback_and_override():
    path = r2v_plan_path(FIXTURES, "097a18750ffb2505bff81e48b0d1b182/0001")
    plan = read_r2v(path)
    assert plan.meta["scale_rule"] == "extent fallback" and plan.meta["scale_cues"] == {}
    minx, miny, maxx, maxy = shapely.union_all([w.centreline for w in plan.walls]).bounds
    assert max(maxx - minx, maxy - miny) == pytest.approx(r2v.FALLBACK_EXTENT)
    given = read_r2v(path, metres_per_pixel=0.02)
    assert given.meta["scale_rule"] == "given" and given.meta["metres_per_pixel"] == 0.02
    with pytest.raises(InvalidInputError):
        read_r2v(path, metres_per_pixel=0.0)
    with pytest.raises(InvalidInputError):
        read_r2v(path, thickness=float("nan"))
    with pytest.raises(InvalidInputError, match="enlarge must be positive"):
        read_r2v(path, enlarge=-1.0)


def test_a_plan_enlarged_keeps_its_doors_as_wide():
    """``enlarge`` 2: the plan at twice its estimated scale, every door as wide as at that scale, at twice the
    distance from the origin (larger rooms, not wider doors); at twice the scale given, doors twice as wide."""
    path = r2v_plan_path(FIXTURES, "005792699c92c6bf4bf1595200b63ab7/0001")
    plain = read_r2v(path)
    s = plain.meta["metres_per_pixel"]
    larger = read_r2v(path, enlarge=2.0)
    wider = read_r2v(path, metres_per_pixel=2 * s)
    assert larger.meta["metres_per_pixel"] == 2 * s and larger.meta["scale_rule"] == plain.meta["scale_rule"]
    assert (larger.meta["enlarged"], plain.meta["enlarged"]) == (2.0, 1.0)
    assert len(plain.openings) == len(larger.openings) > 3
    for a, b, c in zip(plain.openings, larger.openings, wider.openings):
        assert b.width == pytest.approx(a.width) and c.width == pytest.approx(2 * a.width)
        assert np.allclose(b.line.centroid.coords, 2 * np.asarray(a.line.centroid.coords))


def test_a_wall_far_beyond_any_building_is_refused_by_its_line(tmp_path):
    path = _write(tmp_path, BOX_PLAN + "0\t0\t5e4\t0\twall\t1\t1\n")  # 50 km at 1 m per pixel
    with pytest.raises(
        R2VPlanError, match=r"plan.txt: line 6: the walls span .* more than a building \(10 km\)"
    ) as err:
        read_r2v(path, metres_per_pixel=1.0)
    assert err.value.reason == "implausible extent"


def test_snapping_closes_an_offset_corner():
    # 002cbb7f…/0004: the restroom's bottom wall stops at x = 196 px where the bedroom's wall turns
    # down, but the restroom's right wall runs at x = 214 px, 0.13 m further: a 2 cm leak into the
    # kitchen, closed by extending the wall end onto x = 214.
    plan_id = "002cbb7f512dfa609a646d6c591dc369/0004"
    path = r2v_plan_path(FIXTURES, plan_id)
    raw = r2v.plan_stats(*import_r2v_plan(path, plan_id, snap_tolerance=0.0))
    snapped = r2v.plan_stats(*import_r2v_plan(path, plan_id))
    raw_labels = sorted(tuple(v) for v in raw["room_labels_by_id"].values())
    snapped_labels = sorted(tuple(v) for v in snapped["room_labels_by_id"].values())
    assert ("entrance", "kitchen", "restroom") in raw_labels
    assert ("restroom",) in snapped_labels and ("entrance", "kitchen") in snapped_labels
    assert snapped["rooms"] == raw["rooms"] + 1 == 6


# --------------------------------------------------------------------------------------------------
# Wall-end snapping on made-up lines


def _ends(lines):
    return [tuple(np.round(np.asarray(line.coords), 6).ravel()) for line in lines]


def test_snap_extends_an_end_that_stops_short():
    lines = [LineString([(0, 0), (0, 3)]), LineString([(0.2, 1), (3, 1)])]
    out, moved = snap_wall_ends(lines, 0.3)
    assert moved == 1 and _ends(out)[1] == (0, 1, 3, 1)


def test_snap_leaves_a_wide_gap_alone():
    lines = [LineString([(0, 0), (0, 3)]), LineString([(0.5, 1), (3, 1)])]
    out, moved = snap_wall_ends(lines, 0.3)
    assert moved == 0 and _ends(out) == _ends(lines)


def test_snap_trims_an_overshoot_and_keeps_a_t_junction():
    lines = [LineString([(0, 0), (0, 3)]), LineString([(-0.1, 1), (3, 1)]), LineString([(0, 2), (3, 2)])]
    out, moved = snap_wall_ends(lines, 0.3)
    assert moved == 1
    assert _ends(out) == [(0, 0, 0, 3), (0, 1, 3, 1), (0, 2, 3, 2)]


def test_snap_joins_collinear_walls_and_closes_an_open_corner():
    collinear = [LineString([(0, 0), (1, 0)]), LineString([(1.2, 0), (3, 0)])]
    out, moved = snap_wall_ends(collinear, 0.3)
    assert moved == 2 and shapely.union_all(out).length == pytest.approx(3.0)
    corner = [LineString([(-2, 0), (-0.1, 0)]), LineString([(0, 0.15), (0, 2)])]
    out, moved = snap_wall_ends(corner, 0.3)
    assert moved == 2 and _ends(out) == [(-2, 0, 0, 0), (0, 0, 0, 2)]


def test_snap_extends_past_an_l_corner_onto_a_nearby_wall():
    # an L corner at (1, 0) whose neighbour x = 1.15 runs a little to the right: the end goes on
    lines = [LineString([(0, 0), (1, 0)]), LineString([(1, 0), (1, -2)]), LineString([(1.15, 1), (1.15, -0.1)])]
    out, moved = snap_wall_ends(lines, 0.3)
    assert _ends(out)[0] == (0, 0, 1.15, 0)


# --------------------------------------------------------------------------------------------------
# Splits


def test_split_is_a_fixed_function_of_the_id():
    ids = r2v_plan_ids(FIXTURES)
    first = [r2v_split(i) for i in ids]
    assert first == [r2v_split(i) for i in reversed(ids)][::-1]
    assert set(first) == {"train", "val", "test"}
    # pinned: a change of the rule would silently move plans between train and test
    assert r2v_split(HAND_CHECKED) == "train"
    assert r2v_split("00dab7edf9064557f56462f661acae5a/0002") == "val"
    assert r2v_split("08c0bf2757e0352d22a5baf692a6ee8a/0001") == "test"
    assert Counter(first) == {"train": 14, "val": 7, "test": 7}


def test_split_is_roughly_80_10_10_over_many_ids():
    import hashlib

    ids = [hashlib.md5(str(k).encode()).hexdigest() + "/0001" for k in range(20000)]
    shares = Counter(r2v_split(i) for i in ids)
    assert shares["train"] / len(ids) == pytest.approx(0.8, abs=0.015)
    assert shares["val"] / len(ids) == pytest.approx(0.1, abs=0.01)
    assert shares["test"] / len(ids) == pytest.approx(0.1, abs=0.01)


def test_split_over_the_full_set():
    root = find_r2v_root(required=False)
    if root is None:
        pytest.skip(f"R2V data set not found: set {R2V_ENV_VAR} to check the split over all 1,279 plans")
    ids = r2v_plan_ids(root)
    shares = Counter(r2v_split(i) for i in ids)
    assert shares["train"] / len(ids) == pytest.approx(0.8, abs=0.03)
    assert shares["val"] / len(ids) == pytest.approx(0.1, abs=0.02)
    assert shares["test"] / len(ids) == pytest.approx(0.1, abs=0.02)
    if len(ids) == 1279:  # the published set: 1,046 / 114 / 119
        assert shares == {"train": 1046, "val": 114, "test": 119}


def test_split_filter(fixture_report):
    report = import_r2v_dataset(FIXTURES, split="test", progress=False)
    assert report.plan_ids == [i for i in r2v_plan_ids(FIXTURES) if r2v_split(i) == "test"]
    with pytest.raises(InvalidInputError, match="unknown split"):
        import_r2v_dataset(FIXTURES, split="dev", progress=False)


# --------------------------------------------------------------------------------------------------
# Finding the data set


def test_find_root_from_the_environment(monkeypatch):
    monkeypatch.setenv(R2V_ENV_VAR, str(FIXTURES))
    assert find_r2v_root() == FIXTURES
    monkeypatch.setenv(R2V_ENV_VAR, str(FIXTURES / "nowhere"))
    with pytest.raises(InvalidInputError, match=R2V_ENV_VAR):
        find_r2v_root(required=False)


def test_find_root_absent(monkeypatch, tmp_path):
    monkeypatch.delenv(R2V_ENV_VAR, raising=False)
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    monkeypatch.setattr(r2v, "_repo_root", lambda: tmp_path / "repo")
    assert find_r2v_root(required=False) is None
    with pytest.raises(InvalidInputError) as err:
        find_r2v_root()
    message = str(err.value)
    assert R2V_ENV_VAR in message and str(tmp_path / "shared" / "realdata" / r2v.R2V_DIRNAME) in message


def test_find_root_from_the_working_directory(monkeypatch, tmp_path):
    monkeypatch.delenv(R2V_ENV_VAR, raising=False)
    target = tmp_path / "shared" / "realdata" / r2v.R2V_DIRNAME / "data" / "floorplan_representation"
    target.mkdir(parents=True)
    (tmp_path / "main").mkdir()
    monkeypatch.chdir(tmp_path / "main")
    assert find_r2v_root() == tmp_path / "shared" / "realdata" / r2v.R2V_DIRNAME


# --------------------------------------------------------------------------------------------------
# Malformed files


@pytest.mark.parametrize(
    ("text", "line", "pattern"),
    [
        ("0\t0\t100\t0\twall\t1\t1\n0\t0\t100\twall\n", 2, "got 4"),
        (BOX_PLAN + "0\t0\t1\t1\twall\t1\t1\textra\n", 6, "got 8"),
        ("0\t0\t100\t0\twall\t1\t1\n\n0\tabc\t100\t80\twall\t1\t1\n", 3, "field 2 is not a number: 'abc'"),
        ("0\t0\t100\t0\twall\t1\t1\n0\t0\tnan\t80\twall\t1\t1\n", 2, "field 3 is not finite"),
        ("0\t0\t100\t0\twall\t1\t1\n0\t0\t1\tinf\twall\t1\t1\n", 2, "field 4 is not finite"),
        (BOX_PLAN + "1e308\t1\t2\t2\tkitchen\t1\t1\n", 6, "field 1 is an absurd pixel coordinate: '1e308'"),
        (BOX_PLAN + "1\t1\t2\t2\twindow\t1\t1\n", 6, "unknown category 'window'"),
    ],
)
def test_malformed_lines_name_file_and_line(tmp_path, text, line, pattern):
    path = _write(tmp_path, text)
    with pytest.raises(InvalidInputError, match=pattern) as err:
        read_r2v(path)
    assert f"{path}: line {line}:" in str(err.value)
    assert isinstance(err.value, R2VPlanError)


@pytest.mark.parametrize("text", ["", "\n\n  \t\n"])
def test_empty_file(tmp_path, text):
    path = _write(tmp_path, text)
    with pytest.raises(InvalidInputError, match="file is empty") as err:
        read_r2v(path)
    assert str(path) in str(err.value) and err.value.reason == "empty file"


def test_missing_file(tmp_path):
    with pytest.raises(InvalidInputError, match="no such file"):
        read_r2v(tmp_path / "absent.txt")


def test_plans_without_walls_labels_or_rooms_are_rejected(tmp_path):
    with pytest.raises(R2VPlanError, match="no wall segments") as err:
        read_r2v(_write(tmp_path, "40\t30\t60\t50\tbedroom\t1\t1\n5\t5\t5\t5\twall\t1\t1\n"))
    assert err.value.reason == "no walls"
    with pytest.raises(R2VPlanError, match="no room labels") as err:
        read_r2v(_write(tmp_path, "".join(BOX_PLAN.splitlines(keepends=True)[:4])))
    assert err.value.reason == "no room labels"
    with pytest.raises(R2VPlanError, match="enclose no room") as err:
        import_r2v_plan(_write(tmp_path, "0\t0\t100\t0\twall\t1\t1\n10\t10\t20\t20\tkitchen\t1\t1\n"))
    assert err.value.reason == "no enclosed rooms"


def test_a_box_plan_gives_one_room(tmp_path):
    plan, scene = import_r2v_plan(_write(tmp_path, BOX_PLAN))
    assert plan.meta["scale_rule"] == "extent fallback"
    assert len(scene.planes) == 4 and len(scene.ground_truth.rooms) == 1
    assert scene.meta["room_labels"] == {"0": "bedroom"}


def test_dataset_import_records_malformed_plans(tmp_path):
    root = tmp_path / "r2v"
    good = r2v_plan_path(root, HAND_CHECKED)
    good.parent.mkdir(parents=True)
    good.write_text(r2v_plan_path(FIXTURES, HAND_CHECKED).read_text())
    bad_id = "ffffffffffffffffffffffffffffffff/0001"
    bad = r2v_plan_path(root, bad_id)
    bad.parent.mkdir(parents=True)
    bad.write_text("0\t0\t10\t0\twall\t1\t1\n0\t0\tten\t0\twall\t1\t1\n")
    report = import_r2v_dataset(root, progress=False)
    assert set(report.scenes) == {HAND_CHECKED}
    assert report.failures[bad_id].reason == "malformed line"
    assert "line 2" in report.failures[bad_id].message
    assert report.summary()["rejected_by_reason"] == {"malformed line": 1}


# --------------------------------------------------------------------------------------------------
# The full data set (1,279 plans), when it is there


def test_every_plan_of_the_full_set_imports_or_is_rejected_with_a_reason(capsys):
    root = find_r2v_root(required=False)
    if root is None:
        pytest.skip(f"R2V data set not found: set {R2V_ENV_VAR} to run this test on all 1,279 plans")
    start = time.perf_counter()
    report = import_r2v_dataset(root, progress=False)
    elapsed = time.perf_counter() - start
    ids = r2v_plan_ids(root)
    assert report.plan_ids == ids
    assert set(report.scenes) | set(report.failures) == set(ids)
    for plan_id, failure in report.failures.items():
        assert failure.reason in KNOWN_REASONS, (plan_id, failure)
        assert str(r2v_plan_path(root, plan_id)) in failure.message
    summary = report.summary()
    assert summary["imported"] >= 0.95 * summary["plans"]
    for plan_id, scene in report.scenes.items():
        assert scene.planes and scene.ground_truth.rooms, plan_id
    areas = [sum(s["room_areas"]) for s in report.stats.values()]
    assert 25.0 < float(np.median(areas)) < 60.0
    with capsys.disabled():
        print(f"\nR2V full set: {json.dumps(summary)}")
        print(f"R2V full set: {elapsed:.1f} s, {1000 * elapsed / len(ids):.1f} ms per plan")


@pytest.mark.parametrize("limit", [-1, 1.5, True])
def test_a_bad_number_of_r2v_plans_is_refused_before_importing(limit):
    from f3dsg.datasets import r2v_scenes

    with pytest.raises(InvalidInputError, match="number of R2V plans"):
        r2v_scenes("val", limit=limit)

"""The detector with the shipped Sem-GAT weights: batch, online, and through the CLI."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import matplotlib.image
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import run_cli, storey_above
from f3dsg.concepts import ConceptDetector, detect
from f3dsg.corruption import corrupt
from f3dsg.evaluate.detection import evaluate_graph
from f3dsg.floorplan import derive_scene
from f3dsg.floorplan.synthetic import generate_floorplan
from f3dsg.models.loading import load_sem_gat
from f3dsg.scene import ConceptGraph, Plane, Scene, read_scene, write_scene


@pytest.fixture(scope="module")
def model():
    return load_sem_gat()


@pytest.fixture(scope="module")
def office():
    return corrupt(derive_scene(generate_floorplan("rect", seed=77)), "frontend", seed=77)


def test_detect_finds_the_rooms_and_walls_of_a_corrupted_plan(model, office):
    graph = detect(office, model)
    metrics = evaluate_graph(office, graph)
    assert metrics["rooms"].total.iou > 0.8
    assert metrics["walls"].total.iou > 0.8
    assert all(len(w.planes) == 2 for w in graph.walls)
    assert all(0.0 <= r.confidence <= 1.0 for r in graph.rooms)


@pytest.mark.parametrize("n", [0, 1, 2])
def test_tiny_inputs_give_an_empty_or_small_graph(model, n):
    planes = [Plane(i, (float(i), 0.0, 1.0), (0.0, 1.0, 0.0), 1.0) for i in range(n)]
    graph = detect(Scene(tuple(planes)), model)
    assert graph.rooms == () and graph.walls == ()


def test_online_ids_are_stable_and_nodes_need_two_sightings(model, office):
    detector = ConceptDetector(model)
    first = detector.update(office)
    assert first.added.rooms == () and first.added.walls == ()  # tentative after one sighting
    second = detector.update(office)
    assert len(second.added.rooms) > 5 and len(second.added.walls) > 5
    ids = {r.id for r in detector.graph.rooms}
    third = detector.update(office)
    # each step draws new MC passes, so a community may first reach its second sighting now (here a
    # 2-plane room that the first step's passes merged into its neighbour), but no node goes or is renumbered
    assert third.removed.rooms == () and third.removed.walls == ()
    assert ids <= {r.id for r in detector.graph.rooms}
    for _ in range(4):
        detector.update([])
    assert detector.graph.rooms == () and detector.graph.walls == ()


def test_an_online_run_may_start_with_no_planes(model, office):
    """A robot's first map can be empty: the next update with planes detects them (as a fresh detector would)."""
    detector = ConceptDetector(model)
    assert detector.update([]).added.rooms == ()
    detector.update(office)
    second = detector.update(office)
    fresh = ConceptDetector(model)
    fresh.update(office)
    assert [r.planes for r in second.added.rooms] == [r.planes for r in fresh.update(office).added.rooms] != []


def test_online_graph_refers_only_to_the_current_planes(model, office):
    # the front end merges or drops planes: a node missed for a step keeps its id but loses the gone planes
    detector = ConceptDetector(model)
    detector.update(office)
    detector.update(office)
    room = max(detector.graph.rooms, key=lambda r: len(r.planes))
    wall = detector.graph.walls[0]
    gone = {room.planes[0], wall.planes[0]}
    rest = Scene(tuple(p for p in office.planes if p.id not in gone))
    diff = detector.update(rest)
    detector.graph.check_planes(rest)
    assert not any(gone & set(c.planes) for c in detector.graph.rooms + detector.graph.walls)
    assert wall.id not in {w.id for w in detector.graph.walls} and wall.id in {w.id for w in diff.removed.walls}
    assert room.id in {r.id for r in detector.graph.rooms}


def test_detect_and_evaluate_commands(tmp_path, office):
    write_scene(office, tmp_path / "scene.json")
    result = run_cli(
        "detect", str(tmp_path / "scene.json"), "-o", str(tmp_path / "graph.json"), "--png", str(tmp_path / "g.png")
    )
    assert result.returncode == 0, result.stderr
    graph = json.loads((tmp_path / "graph.json").read_text())
    assert graph["format"] == "f3dsg.graph/1" and graph["rooms"]
    assert (tmp_path / "g.png").stat().st_size > 20_000
    result = run_cli("evaluate", str(tmp_path / "scene.json"), str(tmp_path / "graph.json"), "--json")
    assert result.returncode == 0, result.stderr
    metrics = json.loads(result.stdout)
    assert 0.8 < metrics["rooms"]["iou"] <= 1.0
    assert "by_planes" in metrics["rooms"]
    # the fast setting: a smaller graph, still a good one
    result = run_cli(
        "detect", str(tmp_path / "scene.json"), "-o", str(tmp_path / "fast.json"), "--k", "15", "--linkage", "0.45"
    )
    assert result.returncode == 0, result.stderr
    metrics = json.loads(
        run_cli("evaluate", str(tmp_path / "scene.json"), str(tmp_path / "fast.json"), "--json").stdout
    )
    assert 0.8 < metrics["rooms"]["iou"] <= 1.0
    # the unweighted linkage (every pair alike): also a good graph
    result = run_cli(
        "detect",
        str(tmp_path / "scene.json"),
        "-o",
        str(tmp_path / "unweighted.json"),
        "--spread-floor",
        "inf",
        "--linkage",
        "0.4",
    )
    assert result.returncode == 0, result.stderr
    metrics = json.loads(
        run_cli("evaluate", str(tmp_path / "scene.json"), str(tmp_path / "unweighted.json"), "--json").stdout
    )
    assert 0.8 < metrics["rooms"]["iou"] <= 1.0
    # bfloat16 Sem-GAT: the same rooms and walls on this plan
    result = run_cli("detect", str(tmp_path / "scene.json"), "-o", str(tmp_path / "bf16.json"), "--bf16")
    assert result.returncode == 0, result.stderr
    half = json.loads((tmp_path / "bf16.json").read_text())
    for kind in ("rooms", "walls"):
        assert sorted(c["planes"] for c in half[kind]) == sorted(c["planes"] for c in graph[kind])
    for bad, message in (
        (["--k", "0"], "must be at least 1"),
        (["--linkage", "1.5"], "linkage must lie in (0, 1]"),
        (["--linkage", "nan"], "linkage must lie in (0, 1]"),
        (["--spread-floor", "0"], "spread_floor must be positive"),
        (["--tau-e", "2"], "tau_e must lie in [0, 1]"),
    ):
        result = run_cli("detect", str(tmp_path / "scene.json"), "-o", str(tmp_path / "bad.json"), *bad)
        assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr


def test_bf16_warns_where_the_cpu_has_no_bfloat16_units(monkeypatch, capsys):
    import f3dsg.models.loading as loading
    from f3dsg.cli import _sem_gat

    monkeypatch.setattr(loading, "native_bfloat16", lambda: False)
    assert _sem_gat(argparse.Namespace(bf16=True, weights=None)).dtype == torch.bfloat16
    assert "no bfloat16 units" in capsys.readouterr().err
    assert _sem_gat(argparse.Namespace(bf16=False, weights=None)).dtype == torch.float32
    assert capsys.readouterr().err == ""


def test_detected_concepts_carry_learned_centroids_and_covariances(model):
    from f3dsg.concepts.covariance import factor_covariance
    from f3dsg.concepts.detector import located, observe
    from f3dsg.concepts.location import Locator
    from f3dsg.evaluate.detection import centroid_errors

    scene = corrupt(derive_scene(generate_floorplan("l-shaped", seed=91)), "frontend", seed=91)
    locator = Locator()
    graph = detect(scene, model, locator=locator)
    errors = centroid_errors(scene, graph)
    assert errors.rooms.matched >= 10 and errors.walls.matched >= 20
    assert errors.rooms.rmse < 0.6 * errors.rooms.mean_of_planes_rmse
    # a wall is centred on the plan's overlap, which a face seen in part hides (l-shaped test walls: ratio 0.44)
    assert errors.walls.rmse < 0.5 * errors.walls.mean_of_planes_rmse
    assert errors.as_dict()["walls"]["matched"] == errors.walls.matched
    assert errors.rooms.rmse < errors.rooms.hull_rmse
    assert 0.8 <= errors.rooms.in_95_ellipse <= 1.0 and 0.8 <= errors.walls.in_95_ellipse <= 1.0
    # a map in another frame (a robot's, drifted) is carried onto the plan before its centroids are compared
    angle, shift = 0.4, np.array([3.0, -2.0])
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, -s], [s, c]])
    moved = Scene(scene.transformed(angle, shift).planes, scene.ground_truth)
    graph_moved = ConceptGraph(
        *(
            tuple(
                replace(
                    k,
                    centroid=tuple(rotation @ np.array(k.centroid) + shift),
                    covariance=tuple(map(tuple, rotation @ np.array(k.covariance) @ rotation.T)),
                )
                for k in concepts
            )
            for concepts in (graph.rooms, graph.walls)
        )
    )
    carried = centroid_errors(moved, graph_moved, to_plan=(rotation.T, -rotation.T @ shift))
    for kind in ("rooms", "walls"):
        np.testing.assert_allclose(
            list(carried.as_dict()[kind].values()), list(errors.as_dict()[kind].values()), rtol=1e-9
        )
    assert centroid_errors(moved, graph_moved).rooms.rmse > 1.0
    certain = ConceptGraph(tuple(replace(k, covariance=((0.0, 0.0), (0.0, 0.0))) for k in graph.rooms), graph.walls)
    assert centroid_errors(scene, certain).rooms.in_95_ellipse == 0.0  # a zero covariance claims an exact centroid
    found = located(observe(model, scene), scene, locator)
    for (members, q, where), room in zip(found.rooms, graph.rooms):
        assert tuple(sorted(members)) == room.planes and where.learned
        np.testing.assert_allclose(room.covariance, factor_covariance(where.variance, q))
        np.testing.assert_allclose(room.centroid, where.centroid)


def test_copies_of_planes_are_detected_once_and_given_the_same_rooms_and_walls(model):
    from f3dsg.concepts.duplicates import near_duplicates
    from f3dsg.scene import Plane, Scene

    base = derive_scene(generate_floorplan("rect", seed=3)).planes
    rng = np.random.default_rng(0)
    copies = [
        Plane(1000 + k, (p.centroid[0] + rng.normal(0, 0.003), p.centroid[1], p.centroid[2]), p.normal, p.length * 0.98)
        for k, p in enumerate(base[:6])
    ]
    found = near_duplicates(Scene(tuple(base) + tuple(copies)))
    assert found.copies == {p.id: (1000 + k,) for k, p in enumerate(base[:6])}
    assert near_duplicates(Scene(tuple(base))).copies == {}  # faces of one plan are never copies of each other
    one = detect(Scene(tuple(base)), model)
    both = detect(Scene(tuple(base) + tuple(copies)), model)
    for room in one.rooms:
        extra = {1000 + k for k, p in enumerate(base[:6]) if p.id in room.planes}
        assert any(set(r.planes) == set(room.planes) | extra for r in both.rooms)
    assert len(both.walls) >= len(one.walls)
    assert {p for w in both.walls for p in w.planes} >= {
        1000 + k for k, p in enumerate(base[:6]) if any(p.id in w.planes for w in one.walls)
    }


def test_copies_found_step_by_step_are_those_found_whole():
    from f3dsg.concepts.duplicates import NearSegments, near_duplicates
    from f3dsg.scene import Plane, Scene

    base = list(derive_scene(generate_floorplan("rect", seed=3)).planes)
    rng = np.random.default_rng(1)
    near, planes, found = NearSegments(), list(base), []
    for step in range(8):
        if step:  # a copy comes (on its plane or off it), a plane moves, a plane goes
            p = base[int(rng.integers(len(base)))]
            offset = float(rng.choice([0.003, 0.5]))
            planes.append(Plane(1000 + step, (p.centroid[0] + offset, *p.centroid[1:]), p.normal, p.length))
            k = int(rng.integers(len(planes)))
            q = planes[k]
            planes[k] = Plane(q.id, (q.centroid[0] + 0.01, *q.centroid[1:]), q.normal, q.length)
            planes.pop(int(rng.integers(len(planes) - 1)))
        scene = Scene(tuple(planes))
        found.append(near_duplicates(scene, near).copies)
        assert found[-1] == near_duplicates(scene).copies
    assert any(found) and np.all(near.pairs[:, 0] < near.pairs[:, 1])


def test_a_thousand_copies_of_one_plane_detect_quickly(model):
    from f3dsg.scene import Plane, Scene

    graph = detect(Scene(tuple(Plane(i, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0), 2.0) for i in range(1000))), model)
    assert graph.rooms == () and graph.walls == ()  # one face seen a thousand times: no room, no wall


def test_a_map_far_from_its_origin_gets_the_same_rooms_walls_centroids_and_covariances(model, office):
    shift = np.array([99_950.0, -99_950.0])
    near, far = detect(office, model), detect(office.transformed(0.0, tuple(shift)), model)
    for kind in ("rooms", "walls"):
        a, b = getattr(near, kind), getattr(far, kind)
        assert [c.planes for c in a] == [c.planes for c in b] and a
        np.testing.assert_allclose(np.array([c.centroid for c in b]) - shift, [c.centroid for c in a], atol=1e-3)
        np.testing.assert_allclose([np.diag(c.covariance) for c in b], [np.diag(c.covariance) for c in a], rtol=1e-3)


@pytest.mark.parametrize("angle", [0.65, -2.4])
def test_a_turned_map_gets_the_same_rooms_and_walls_and_centroids_turned_with_it(model, office, angle):
    """A SLAM map's heading is wherever the robot started. The graph's features do not see it, so the rooms and walls
    are the same; the Met-GNN learned rotations from turned training sets, so its centroids turn with the map to well
    inside their own 1σ ellipses (R2V test rooms at 15°, 37° and 90°: RMSE 0.152–0.153 m, 0.152 m as drawn)."""
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    drawn, turned = detect(office, model), detect(office.transformed(angle, (3.0, -7.0)), model)
    for kind in ("rooms", "walls"):
        a, b = getattr(drawn, kind), getattr(turned, kind)
        assert [c.planes for c in a] == [c.planes for c in b] and a
        shifts = (np.array([c.centroid for c in b]) - (3.0, -7.0)) @ rotation - [c.centroid for c in a]
        mahalanobis = [np.sqrt(d @ np.linalg.solve(c.covariance, d)) for d, c in zip(shifts, a)]
        assert max(mahalanobis) < 1.0


@pytest.fixture(scope="module")
def warm_cli(tmp_path_factory):
    """``f3dsg detect`` run once, so that the imports it makes on first use are not counted as its memory."""
    from f3dsg.cli import main

    folder = tmp_path_factory.mktemp("warm")
    planes = [{"id": i, "centroid": [i, 0, 1], "normal": [1, 0, 0], "length": 2} for i in range(4)]
    (folder / "scene.json").write_text(json.dumps({"format": "f3dsg.scene/1", "planes": planes}))
    assert main(["detect", str(folder / "scene.json"), "-o", str(folder / "graph.json")]) == 0
    return main


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.lists(
        st.tuples(
            st.floats(-20, 20),
            st.floats(-20, 20),
            st.floats(0, 2 * np.pi),
            st.floats(0.3, 8),
            st.integers(1, 60),
            st.floats(0, 1.5),
        ),
        min_size=1,
        max_size=6,
    ),
    st.integers(0, 2**32 - 1),
)
def test_random_plane_sets_with_copies_and_overlaps_detect_in_bounded_memory(tmp_path, warm_cli, bases, seed):
    """Faces drawn again and again (a robot that sits still) and overlapping pieces: memory stays bounded by the
    pairs the graph keeps, the command exits 0 or 2 with no traceback, and every concept names known planes."""
    import tracemalloc

    rng = np.random.default_rng(seed)
    planes = []
    for x, y, angle, length, copies, slide in bases:
        normal = np.array([np.cos(angle), np.sin(angle)])
        along = np.array([-normal[1], normal[0]])
        for _ in range(copies):  # copies up to 1 mm off, or pieces slid up to ``slide`` along the face
            at = np.array([x, y]) + rng.normal(0, 0.001, 2) + along * rng.uniform(-slide, slide)
            planes.append(
                {
                    "id": len(planes),
                    "centroid": [float(at[0]), float(at[1]), 1.25],
                    "normal": [float(normal[0]), float(normal[1]), 0.0],
                    "length": length,
                }
            )
    path, out = tmp_path / f"planes-{seed}.json", tmp_path / f"graph-{seed}.json"
    path.write_text(json.dumps({"format": "f3dsg.scene/1", "planes": planes}))
    tracemalloc.start()
    try:
        code = warm_cli(["detect", str(path), "-o", str(out)])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert code == 0 and peak < 64 * 2**20, (code, peak / 2**20)  # 200 copies once took 3.3 GiB
    graph = json.loads(out.read_text())
    assert {p for c in graph["rooms"] + graph["walls"] for p in c["planes"]} <= set(range(len(planes)))


def test_a_building_is_detected_storey_by_storey(model, office):
    # two storeys with the same plan on top of each other: each gets the rooms and walls of the plan alone, and no
    # room or wall joins planes of both (in 2-D their faces coincide)
    alone, building = detect(office, model), detect(Scene(office.planes + storey_above(office.planes, 100_000)), model)
    for kind in ("rooms", "walls"):
        one, both = getattr(alone, kind), getattr(building, kind)
        assert len(both) == 2 * len(one) and one
        for storey, shift in ((both[: len(one)], 0), (both[len(one) :], 100_000)):
            assert [tuple(p - shift for p in c.planes) for c in storey] == [c.planes for c in one]
            np.testing.assert_allclose([c.centroid for c in storey], [c.centroid for c in one], atol=1e-9)
            np.testing.assert_allclose([c.confidence for c in storey], [c.confidence for c in one], atol=1e-9)


def test_detect_finds_a_building_storey_by_storey_with_every_method_that_reads_planes_alone(tmp_path):
    plan, one = tmp_path / "p.geojson", tmp_path / "one.json"
    assert run_cli("generate", "rect", "--seed", "5", "-o", str(plan)).returncode == 0
    assert run_cli("import-floorplan", str(plan), "-o", str(one)).returncode == 0
    floor = read_scene(one)
    write_scene(Scene(floor.planes + storey_above(floor.planes, 10_000)), tmp_path / "two.json")
    for method in ("learned", "geometric"):
        counts = {}
        for scene in ("one", "two"):
            out = tmp_path / f"{method}-{scene}.json"
            result = run_cli("detect", str(tmp_path / f"{scene}.json"), "--method", method, "-o", str(out))
            assert result.returncode == 0, result.stderr
            graph = json.loads(out.read_text())
            counts[scene] = (len(graph["rooms"]), len(graph["walls"]))
            assert len({c["id"] for c in graph["rooms"]}) == len(graph["rooms"])
        assert counts["two"] == (2 * counts["one"][0], 2 * counts["one"][1]) and counts["one"][0], method
        assert "on 2 storeys" in result.stdout
    # the picture: a panel per storey, side by side
    png, two = tmp_path / "two.png", str(tmp_path / "two.json")
    assert run_cli("detect", two, "-o", str(tmp_path / "g2.json"), "--png", str(png)).returncode == 0
    height, width = matplotlib.image.imread(png).shape[:2]
    assert width > 1.7 * height
    refused = run_cli("detect", two, "--method", "sgraphs", "--floorplan", str(plan), "-o", str(tmp_path / "g.json"))
    assert refused.returncode == 2 and "2 storeys" in refused.stderr and "Traceback" not in refused.stderr


def test_graph_changes_tell_added_updated_and_removed_concepts_by_id():
    from f3dsg.concepts.detector import graph_changes
    from f3dsg.scene import Concept

    def room(cid, confidence=0.8, x=1.0):
        return Concept(cid, (1, 2, 3), (x, 0.0), ((0.1, 0.0), (0.0, 0.1)), confidence)

    kept, same, doubted, moved, gone = room(0), room(1), room(2), room(3), room(4)
    before = ConceptGraph((kept, same, doubted, moved, gone))
    after = ConceptGraph((kept, room(1), room(2, confidence=0.5), room(3, x=2.0), room(5)))
    diff = graph_changes(before, after)
    assert [c.id for c in diff.added.rooms] == [5] and [c.id for c in diff.removed.rooms] == [4]
    updated = [(c.id, c.confidence, c.centroid) for c in diff.updated.rooms]
    assert updated == [(2, 0.5, (1.0, 0.0)), (3, 0.8, (2.0, 0.0))]  # an equal copy is not updated


@pytest.mark.parametrize("decimals", [4, 16])
def test_a_steady_map_updates_no_concept_once_its_confidences_settle(model, office, monkeypatch, decimals):
    """After a few planes move, the tracked confidences of the communities they reach settle towards their new
    values by the EMA. To ``CONFIDENCE_DECIMALS`` a concept is remade and listed as updated only while its
    confidence moves by a reportable amount; at full precision (16 decimals) the EMA is still moving in its last
    digits, and the concepts with it, steps after the map stopped changing."""
    import f3dsg.concepts.detector as detector_module

    monkeypatch.setattr(detector_module, "CONFIDENCE_DECIMALS", decimals)
    detector = ConceptDetector(model)
    for _ in range(3):
        detector.update(office)
    moved = [
        replace(p, centroid=(p.centroid[0] + 0.03 * p.normal[0], p.centroid[1] + 0.03 * p.normal[1], p.centroid[2]))
        if k < 4
        else p
        for k, p in enumerate(office.planes)
    ]
    steps = [detector.update(moved) for _ in range(25)]
    settled = steps[-1].updated.rooms + steps[-1].updated.walls
    assert steps[0].updated.rooms + steps[0].updated.walls  # the move reached some confidences
    graph = detector.graph
    for tracker, concepts in ((detector.room_tracks, graph.rooms), (detector.wall_tracks, graph.walls)):
        ema = {t.id: t.confidence for t in tracker.tracks}
        assert all(c.confidence == np.round(ema[c.id], decimals) for c in concepts)
    assert (settled == ()) == (decimals == 4)

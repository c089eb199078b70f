"""The detector with the shipped Sem-GAT weights: batch, online, and through the CLI."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
import torch

from conftest import run_cli
from f3dsg.concepts import ConceptDetector, detect
from f3dsg.corruption import corrupt
from f3dsg.evaluate.detection import evaluate_graph
from f3dsg.floorplan import derive_scene
from f3dsg.floorplan.synthetic import generate_floorplan
from f3dsg.models.loading import load_sem_gat
from f3dsg.scene import Plane, Scene, write_scene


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
    result = run_cli("detect", str(tmp_path / "scene.json"), "-o", str(tmp_path / "graph.json"), "--png", str(tmp_path / "g.png"))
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
    result = run_cli("detect", str(tmp_path / "scene.json"), "-o", str(tmp_path / "fast.json"), "--k", "15", "--linkage", "0.45")
    assert result.returncode == 0, result.stderr
    metrics = json.loads(run_cli("evaluate", str(tmp_path / "scene.json"), str(tmp_path / "fast.json"), "--json").stdout)
    assert 0.8 < metrics["rooms"]["iou"] <= 1.0
    # the unweighted linkage (every pair alike): also a good graph
    result = run_cli("detect", str(tmp_path / "scene.json"), "-o", str(tmp_path / "unweighted.json"), "--spread-floor", "inf",
                     "--linkage", "0.4")
    assert result.returncode == 0, result.stderr
    metrics = json.loads(run_cli("evaluate", str(tmp_path / "scene.json"), str(tmp_path / "unweighted.json"), "--json").stdout)
    assert 0.8 < metrics["rooms"]["iou"] <= 1.0
    # bfloat16 Sem-GAT: the same rooms and walls on this plan
    result = run_cli("detect", str(tmp_path / "scene.json"), "-o", str(tmp_path / "bf16.json"), "--bf16")
    assert result.returncode == 0, result.stderr
    half = json.loads((tmp_path / "bf16.json").read_text())
    for kind in ("rooms", "walls"):
        assert sorted(c["planes"] for c in half[kind]) == sorted(c["planes"] for c in graph[kind])
    for bad, message in ((["--k", "0"], "must be at least 1"), (["--linkage", "1.5"], "linkage must lie in (0, 1]"),
                         (["--linkage", "nan"], "linkage must lie in (0, 1]"),
                         (["--spread-floor", "0"], "spread_floor must be positive"), (["--tau-e", "2"], "tau_e must lie in [0, 1]")):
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
    assert errors["rooms"]["matched"] >= 10 and errors["walls"]["matched"] >= 20
    assert errors["rooms"]["rmse"] < 0.6 * errors["rooms"]["mean_of_planes_rmse"]
    assert errors["walls"]["rmse"] < 0.3 * errors["walls"]["mean_of_planes_rmse"]
    found = located(observe(model, scene), scene, locator)
    for (members, q, where), room in zip(found.rooms, graph.rooms):
        assert tuple(sorted(members)) == room.planes and where.learned
        np.testing.assert_allclose(room.covariance, factor_covariance(where.variance, q))
        np.testing.assert_allclose(room.centroid, where.centroid)

"""Threshold and tracker tuning on the validation split: the grids, the choice of the best, and the CLI."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace

import pytest

from conftest import run_cli
from f3dsg.concepts import DetectionSettings, TrackerSettings
from f3dsg.concepts.detector import ROOM_SETTINGS, found_rooms
from f3dsg.concepts.pairs import confident_classes
from f3dsg.datasets import synthetic_scenes
from f3dsg.evaluate.detection import EntityMetrics
from f3dsg.evaluate.replay import UNSTABILIZED, replay
from f3dsg.evaluate.tuning import (
    BETA,
    CONFIRM_HITS,
    LINKAGE,
    MAX_MISSES,
    RESOLUTION,
    SPREAD_FLOOR,
    TAU_E,
    TAU_J,
    TAU_SN,
    TIE,
    WALL_OVERLAPS,
    K,
    replay_observations,
    track_replay,
    tune_detection,
    tune_tracker,
)
from f3dsg.graph import build_proximity_graph


@pytest.fixture(scope="module")
def model():
    import torch

    from f3dsg.models.loading import load_sem_gat

    torch.set_num_threads(1)
    return load_sem_gat()


@pytest.fixture(scope="module")
def scene():
    return synthetic_scenes("val", 1, environments=["rect"], progress=False)[0].scene


def test_detection_grid_scores_every_setting_and_keeps_the_best(model, scene):
    result = tune_detection(model, [scene], progress=False)
    grid = result.grid
    assert result.knobs == ("linkage", "spread_floor")
    assert [tuple(p.values.values()) for p in grid] == list(
        itertools.product(K, TAU_E, WALL_OVERLAPS, LINKAGE, SPREAD_FLOOR)
    )
    assert list(grid[0].values) == ["k", "tau_e", "wall_overlap", "linkage", "spread_floor"]
    modularity = tune_detection(model, [scene], DetectionSettings(rooms="modularity"), ks=(15,), progress=False)
    assert modularity.knobs == ("resolution",)
    assert [tuple(p.values.values()) for p in modularity.grid] == list(
        itertools.product((15,), TAU_E, WALL_OVERLAPS, RESOLUTION)
    )
    for point in grid:
        assert 0.0 <= point.rooms_iou <= 1.0 and 0.0 <= point.walls_iou <= 1.0
        assert point.row()["score"] == pytest.approx(0.5 * (point.rooms_iou + point.walls_iou))
    # the best is the smallest k that ties the top score, at its own best setting
    top = max(p.score for p in grid)
    best, k = result.best, result.best.values["k"]
    assert best.score >= top - TIE and all(p.score < top - TIE for p in grid if p.values["k"] < k)
    assert best.score == max(p.score for p in grid if p.values["k"] == k)
    assert result.settings == replace(DetectionSettings(), **best.values)
    # the grid is not flat on a corrupted plan: the threshold matters
    assert max(p.score for p in grid) > min(p.score for p in grid)


def test_rooms_read_only_the_settings_the_grid_keys_them_by(model, scene):
    # the grid finds rooms once per value of ROOM_SETTINGS[method]: any other setting must not change them
    graph = build_proximity_graph(scene, k=20)
    probabilities, arrays = model.monte_carlo_probabilities(graph), scene.arrays()
    values = {"tau_e": (0.5, 0.85), "linkage": (0.2, 0.45), "spread_floor": (0.01, math.inf), "resolution": (1.0, 3.0)}

    def rooms(settings):
        found = found_rooms(arrays, confident_classes(probabilities, graph.pair_index, settings.tau_e), settings)
        return [(members, q) for members, q, _ in found]

    for method, read in ROOM_SETTINGS.items():
        assert set(read) <= set(values)
        for name in sorted(set(values) - set(read)):
            first, second = (rooms(DetectionSettings(rooms=method, **{name: v})) for v in values[name])
            assert first == second, (method, name)
    # and the linkage threshold does matter on this corrupted plan (with every pair weighed alike: at the shipped
    # ε, the pairs the passes agree on are near 0 or 1 and few means fall between the two thresholds)
    loose, tight = (DetectionSettings(linkage=t, spread_floor=math.inf) for t in (0.05, 0.9))
    assert rooms(loose) != rooms(tight)


def test_cached_replay_reproduces_the_online_replay(model, scene):
    steps = replay_observations(model, scene, seed=1)
    online = replay(model, scene, seed=1)
    assert len(steps) == online.steps
    rooms, walls = EntityMetrics(), EntityMetrics()
    assert track_replay(steps, TrackerSettings(), rooms, walls, {}) == pytest.approx(online.variance_stabilized)
    assert track_replay(steps, UNSTABILIZED, EntityMetrics(), EntityMetrics()) == pytest.approx(
        online.variance_unstabilized
    )
    # every step is scored against what is known then, so there is something to count
    assert rooms.total.tp > 0 and walls.total.tp > 0
    # memoised counts give the same totals as fresh ones
    again = EntityMetrics(), EntityMetrics()
    memo: dict = {}
    for _ in range(2):
        again = EntityMetrics(), EntityMetrics()
        track_replay(steps, TrackerSettings(), *again, memo)
    assert again[0].total.as_dict() == rooms.total.as_dict() and again[1].total.as_dict() == walls.total.as_dict()


def test_tracker_grid_best_is_the_least_variance_among_the_top_admissible(model):
    # a plan where rooms come and go between steps (on the small rect plan nothing beats no stabilization)
    office = synthetic_scenes("val", 1, environments=["dense-office"], progress=False)[0].scene
    grid = {"tau_j": (0.3, 0.6), "confirm_hits": (1, 2), "max_misses": (0, 2), "beta": (0.0, 0.5)}
    result = tune_tracker(model, [office], grid=grid, progress=False)
    points = result.grid
    assert len(points) == 16 and result.replays == 1 and result.steps > 5
    # fields not in the grid keep their default
    assert all(p.values["tau_sn"] == TrackerSettings().tau_sn for p in points)
    unstabilized = result.unstabilized.variance
    assert all(p.admissible == (p.variance < unstabilized) for p in points)
    admissible = [p for p in points if p.admissible]
    assert admissible, "some stabilization should reduce the community variance"
    best, top = result.best, max(p.score for p in admissible)
    assert best.admissible and best.score >= top - 0.002
    assert best.variance == min(p.variance for p in admissible if p.score >= top - 0.002)
    assert result.settings == TrackerSettings(**best.values) and "best: tau_j" in str(result)


def test_detection_tune_command_plots_and_writes_the_grid(tmp_path):
    png, grid = tmp_path / "grid.png", tmp_path / "grid.json"
    result = run_cli(
        "tune", "--per-environment", "1", "--r2v", "0", "--sets", "rect", "--png", str(png), "--grid", str(grid)
    )
    assert result.returncode == 0, result.stderr
    assert "best: k " in result.stdout and f"wrote {png}" in result.stdout
    assert png.stat().st_size > 20_000
    rows = json.loads(grid.read_text())  # strict JSON: the unweighted linkage's floor is the string "inf"
    assert {r["k"] for r in rows} == set(K) and "inf" in {r["spread_floor"] for r in rows}
    for k in K:  # the best setting of each k is printed, and it is the grid's
        top = max(r["score"] for r in rows if r["k"] == k)
        line = next(line for line in result.stdout.splitlines() if line.startswith(f"best at k {k} "))
        assert any(r["k"] == k and r["score"] == top and f"rooms IoU {r['rooms_iou']:.3f}" in line for r in rows)


def test_tune_command_on_a_tiny_validation_set(tmp_path):
    result = run_cli(
        "tune",
        "--what",
        "tracker",
        "--per-environment",
        "1",
        "--r2v",
        "0",
        "--sets",
        "rect",
        "--grid",
        str(tmp_path / "tracker.json"),
    )
    assert result.returncode == 0, result.stderr
    assert "1 replays" in result.stdout and "best: tau_j " in result.stdout
    rows = json.loads((tmp_path / "tracker.json").read_text())
    assert len(rows) == len(TAU_J) * len(CONFIRM_HITS) * len(MAX_MISSES) * len(BETA) * len(TAU_SN) and {
        "tau_j",
        "variance",
        "admissible",
    } <= set(rows[0])
    bad = run_cli("tune", "--per-environment", "1", "--r2v", "0", "--sets", "atlantis")
    assert bad.returncode == 2 and "unknown validation set(s) atlantis" in bad.stderr and "valid: rect," in bad.stderr
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    unwritable = run_cli(
        "tune", "--per-environment", "1", "--r2v", "0", "--sets", "rect", "--grid", str(blocked / "grid.json")
    )
    # refused before any validation scene is made
    assert unwritable.returncode == 2 and "cannot write" in unwritable.stderr and "validation" not in unwritable.stderr


def test_scene_sets_name_a_bad_split_and_take_only_the_environments_asked_for():
    from f3dsg.datasets import r2v_scenes, scene_sets
    from f3dsg.errors import InvalidInputError

    for make in (lambda: synthetic_scenes("tset", 1), lambda: r2v_scenes("tset", limit=1)):
        with pytest.raises(InvalidInputError, match="unknown split 'tset'"):
            make()
    sets = scene_sets("val", 1, r2v_limit=0, progress=False, environments=["triangular"])
    assert list(sets) == ["triangular"] and len(sets["triangular"]) == 1
    assert sets["triangular"][0].meta["corruption"]["profile"] == "frontend"  # recorded by name, not "custom"


@pytest.mark.parametrize("view, progress", [("r2v-thick", "thick walls: "), ("r2v-scaled", "thick walls, scaled")])
def test_detection_tune_on_thick_walled_r2v_plans_alone(tmp_path, monkeypatch, view, progress):
    """``--sets r2v-thick`` (or ``r2v-scaled``) tunes on the R2V plans at drawn wall thicknesses (and scales) only,
    not also at R2V's own, nor on the other view."""
    from pathlib import Path

    from f3dsg.floorplan.r2v import R2V_ENV_VAR

    monkeypatch.setenv(R2V_ENV_VAR, str(Path(__file__).parent / "fixtures" / "r2v"))
    grid = tmp_path / "grid.json"
    result = run_cli("tune", "--sets", view, "--r2v", "2", "--grid", str(grid))
    assert result.returncode == 0, result.stderr
    assert f"R2V val, {progress}" in result.stderr and "validation MC passes, k = 25: 100%|██████████| 2/2" in (
        result.stderr
    )
    assert {r["k"] for r in json.loads(grid.read_text())} == set(K) and "best: k " in result.stdout
    refused = run_cli("tune", "--what", "slam", "--sets", "r2v-thick")
    assert refused.returncode == 2 and "unknown validation set(s) r2v-thick" in refused.stderr

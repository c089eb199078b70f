"""``f3dsg benchmark paper``: every method and baseline on one robot run, through a Dask cluster, and its refusals."""

from __future__ import annotations

import json
import math

import pytest

from conftest import run_cli
from f3dsg.errors import InvalidInputError
from f3dsg.evaluate.paper_benchmark import (
    PAPER_METHODS,
    PaperRun,
    PaperSuite,
    by_room_size,
    pooled,
    pooled_centroids,
    summary,
)


def test_the_quick_benchmark_runs_every_method_on_a_dask_cluster(tmp_path):
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        result = run_cli("benchmark", "paper", "--quick", "--scheduler", cluster.scheduler_address, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    out = tmp_path / "f3dsg-paper-quick"
    results = json.loads((out / "results.json").read_text())
    (run,) = results["runs"]
    assert {"set", "plan", "seed", "keyframes", "planes"} <= set(run) and "set_name" not in run  # results.json's rows
    assert list(run["methods"]) == list(PAPER_METHODS)
    assert run["community_variance"]["stabilized"] >= 0 and run["community_variance"]["unstabilized"] >= 0
    rooms = {m: results["summary"]["sets"]["pooled"]["methods"][m]["rooms"]["iou"] for m in PAPER_METHODS[1:]}
    assert rooms["learned"] > 0.9 and rooms["learned"] >= max(rooms[m] for m in ("sgraphs", "hydra", "sghsgnn"))
    assert all(0 < run["methods"][m]["ate_rmse"] < 0.1 for m in PAPER_METHODS)
    report = (out / "REPORT.md").read_text()
    assert "Reproduce: `f3dsg benchmark paper --quick`" in report and "| pooled |" in report
    assert "Rooms' centroid RMSE (cm)" in report
    centroids = results["summary"]["sets"]["pooled"]["methods"]["learned"]["centroids"]["rooms"]
    assert centroids["matched"] > 5 and centroids["rmse"] < 0.5
    for png in ("rooms_by_planes.png", "ate.png", "stage_times.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    assert "paper benchmark" in result.stderr  # the progress bar


def test_pooled_counts_add_up_over_runs():
    rooms = {"tp": 3, "fp": 1, "fn": 0, "by_planes": {"4": {"tp": 3, "fp": 0, "fn": 0}}}
    other = {"tp": 1, "fp": 0, "fn": 3, "by_planes": {"4": {"tp": 1, "fp": 0, "fn": 3}}}
    centroids = (
        {"rooms": {"matched": 3, "rmse": 0.1}, "walls": {"matched": 0, "rmse": math.nan}},
        {"rooms": {"matched": 1, "rmse": 0.3}, "walls": {"matched": 0, "rmse": math.nan}},
    )
    rows = [
        PaperRun(
            name,
            "plan",
            0,
            10,
            4,
            {"learned": {"rooms": counts, "ate_rmse": ate, "median_seconds": {}, "centroids": where}},
        )
        for name, counts, ate, where in (("a", rooms, 0.01, centroids[0]), ("b", other, 0.03, centroids[1]))
    ]
    assert pooled(rows, "learned", "rooms").iou == pytest.approx(4 / 8)
    # the centroid RMSE pools the rooms, not the runs: sqrt((3 · 0.1² + 0.3²) / 4)
    assert pooled_centroids(rows, "learned", "rooms") == {"matched": 4, "rmse": pytest.approx(math.sqrt(0.03))}
    assert pooled_centroids(rows, "learned", "walls")["matched"] == 0
    assert by_room_size(rows, "learned") == {4: pytest.approx(4 / 7)}
    table = summary(rows)
    assert table["sets"]["pooled"]["methods"]["learned"]["ate_rmse"] == pytest.approx(0.02)
    assert table["sets"]["a"]["methods"]["learned"]["rooms"]["iou"] == pytest.approx(0.75)
    assert math.isnan(table["sets"]["a"]["community_variance"]["stabilized"])  # no learned tracker was probed


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--envs", "moon"], "unknown environment(s) 'moon'"),
        (["--envs", "", "--r2v", "0"], "nothing to run"),
        (["--quick", "--seeds", "2"], "--quick is one fixed run"),
        (["--seeds", "0"], "argument --seeds: must be at least 1, got 0"),
    ],
)
def test_bad_benchmark_input_exits_2_naming_it(arguments, message, tmp_path):
    result = run_cli("benchmark", "paper", *arguments, cwd=tmp_path)
    assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr


def test_paper_options_are_refused_for_other_targets():
    result = run_cli("benchmark", "factor", "--seeds", "2")
    assert result.returncode == 2 and "--seeds applies to paper only" in result.stderr


def test_an_unreachable_scheduler_is_a_clear_error(tmp_path):
    result = run_cli("benchmark", "paper", "--quick", "--scheduler", "tcp://127.0.0.1:9", cwd=tmp_path)
    assert result.returncode == 2 and "cannot reach the Dask scheduler" in result.stderr


def test_suite_settings_are_checked():
    with pytest.raises(InvalidInputError, match="seeds"):
        PaperSuite(per_environment=0)
    assert len(PaperSuite(environments=("rect", "mixed"), per_environment=2, r2v=0).sources()) == 4


def test_detect_runs_each_baseline_on_a_plane_set(tmp_path):
    """``f3dsg detect --method``: the baselines on a scene file (S-Graphs+ and Hydra in its plan's free space),
    each graph then scored by ``f3dsg evaluate``."""
    plan, scene = tmp_path / "p.geojson", tmp_path / "s.json"
    assert run_cli("generate", "rect", "--seed", "5", "-o", str(plan)).returncode == 0
    assert run_cli("import-floorplan", str(plan), "-o", str(scene)).returncode == 0
    for method in ("geometric", "sghsgnn", "sgraphs", "hydra"):
        graph = tmp_path / f"{method}.json"
        extra = ["--floorplan", str(plan)] if method in ("sgraphs", "hydra") else []
        result = run_cli("detect", str(scene), "--method", method, "-o", str(graph), *extra)
        assert result.returncode == 0, result.stderr
        metrics = json.loads(run_cli("evaluate", str(scene), str(graph), "--json").stdout)
        assert metrics["rooms"]["iou"] > 0.5, method
    refused = run_cli("detect", str(scene), "--method", "hydra", "-o", str(tmp_path / "g.json"))
    assert refused.returncode == 2 and "give the scene's plan with --floorplan" in refused.stderr
    refused = run_cli("detect", str(scene), "--method", "sghsgnn", "--k", "15", "-o", str(tmp_path / "g.json"))
    assert refused.returncode == 2 and "--k applies to learned only, not to sghsgnn" in refused.stderr

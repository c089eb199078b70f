"""The real ``f3dsg`` command in a subprocess: every command, and bad input exiting with status 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import centreline_plan, run_cli
from f3dsg.floorplan import write_floorplan

COMMANDS = [
    "demo",
    "simulate",
    "generate",
    "import-floorplan",
    "plot",
    "detect",
    "evaluate",
    "tune",
    "report",
    "train",
    "benchmark",
]


@pytest.mark.parametrize("command", COMMANDS)
def test_help_on_every_command(command):
    result = run_cli(command, "--help")
    assert result.returncode == 0
    assert "usage: f3dsg " + command in result.stdout


def test_detect_help_states_the_detection_defaults():
    from f3dsg.concepts import DetectionSettings

    defaults = DetectionSettings()
    text = " ".join(run_cli("detect", "--help").stdout.split())
    for default in (defaults.k, defaults.linkage, defaults.spread_floor, defaults.tau_e, defaults.wall_overlap):
        assert f"(default: {default:g};" in text


def test_import_and_plot_a_hand_built_plan(tmp_path, two_room_plan):
    write_floorplan(two_room_plan, tmp_path / "plan.geojson")
    result = run_cli("import-floorplan", str(tmp_path / "plan.geojson"), "-o", str(tmp_path / "scene.json"))
    assert result.returncode == 0, result.stderr
    assert "8 planes, 2 rooms, 1 walls" in result.stdout
    scene = json.loads((tmp_path / "scene.json").read_text())
    assert scene["format"] == "f3dsg.scene/1" and len(scene["planes"]) == 8
    graph = {
        "format": "f3dsg.graph/1",
        "rooms": [
            {
                "id": 1,
                "planes": [0, 1, 2, 3],
                "centroid": [2, 2],
                "covariance": [[0.04, 0.01], [0.01, 0.02]],
                "confidence": 0.8,
            }
        ],
        "walls": [],
    }
    (tmp_path / "graph.json").write_text(json.dumps(graph))
    result = run_cli(
        "plot",
        str(tmp_path / "scene.json"),
        str(tmp_path / "graph.json"),
        "-o",
        str(tmp_path / "g.png"),
        "--floorplan",
        str(tmp_path / "plan.geojson"),
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "g.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _scene_text(planes):
    return json.dumps({"format": "f3dsg.scene/1", "planes": planes})


PLANE = {"id": 0, "centroid": [0, 0, 1], "normal": [1, 0, 0], "length": 2}
BAD_SCENES = {
    "nan": (
        '{"format": "f3dsg.scene/1", "planes": [{"id": 0, "centroid": [NaN, 0, 1], "normal": [1, 0, 0], "length": 2}]}',
        "NaN",
    ),
    "duplicate ids": (_scene_text([PLANE, PLANE]), "duplicate plane id 0"),
    "empty file": ("", "file is empty"),
    "not json": ("this is not json", "not valid JSON"),
    "wrong format": (json.dumps({"format": "f3dsg.graph/1", "planes": []}), "unsupported format 'f3dsg.graph/1'"),
    "zero normal": (_scene_text([{**PLANE, "normal": [0, 0, 0]}]), "plane 0 normal is not a unit vector"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
def test_bad_scene_exits_2_with_a_message(tmp_path, case):
    text, message = BAD_SCENES[case]
    path = tmp_path / "scene.json"
    path.write_text(text)
    result = run_cli("plot", str(path), "-o", str(tmp_path / "out.png"))
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "out.png").exists()


def test_unclosed_wall_polygon_exits_2(tmp_path):
    plan = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"kind": "wall", "id": "w1"},
                "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [4, 0], [4, 0.2], [0, 0.2]]]},
            }
        ],
    }
    (tmp_path / "plan.geojson").write_text(json.dumps(plan))
    result = run_cli("import-floorplan", str(tmp_path / "plan.geojson"), "-o", str(tmp_path / "s.json"))
    assert result.returncode == 2
    assert "feature 0 (id 'w1'): polygon ring 0 is not closed" in result.stderr
    assert "Traceback" not in result.stderr


def test_graph_with_unknown_planes_exits_2(tmp_path, two_room_plan):
    from f3dsg.floorplan import derive_scene
    from f3dsg.scene import write_scene

    write_scene(derive_scene(two_room_plan), tmp_path / "scene.json")
    graph = {
        "format": "f3dsg.graph/1",
        "rooms": [{"id": 1, "planes": [0, 99], "centroid": [0, 0], "covariance": [[1, 0], [0, 1]], "confidence": 0.5}],
        "walls": [],
    }
    (tmp_path / "graph.json").write_text(json.dumps(graph))
    result = run_cli("plot", str(tmp_path / "scene.json"), str(tmp_path / "graph.json"), "-o", str(tmp_path / "o.png"))
    assert result.returncode == 2
    assert "room 1 refers to unknown plane ids [99]" in result.stderr


def test_missing_file_and_bad_arguments_exit_2(tmp_path):
    result = run_cli("plot", str(tmp_path / "nope.json"), "-o", str(tmp_path / "o.png"))
    assert result.returncode == 2 and "no such file" in result.stderr
    result = run_cli("generate", "no-such-environment", "-o", str(tmp_path / "p.geojson"))
    assert result.returncode == 2 and "no-such-environment" in result.stderr
    result = run_cli("import-floorplan", str(tmp_path / "x.geojson"), "-o", "s.json", "--corruption", "wild")
    assert result.returncode == 2 and "invalid choice" in result.stderr
    result = run_cli("benchmark", "floorplan", "--repeat", "0")
    assert result.returncode == 2 and "must be at least 1" in result.stderr
    # refused while the arguments are read, before any work: seeds, counts, picture suffixes, output folders
    (tmp_path / "a-file").write_text("")
    for args, message in (
        (
            ["import-floorplan", "x.geojson", "-o", "s.json", "--seed", "-1"],
            "seed must be an integer in [0, 4294967295]",
        ),
        (["detect", "s.json", "-o", "g.json", "--seed", str(2**64)], "seed must be an integer in [0, 4294967295]"),
        (["tune", "--r2v", "-1"], "must be at least 0"),
        (["plot", "s.json", "-o", str(tmp_path / "out.xyz")], "needs an image suffix: "),
        (["plot", "s.json", "-o", str(tmp_path / "out")], "needs an image suffix: "),
        (["detect", "s.json", "-o", "g.json", "--png", "g.bmp"], "needs an image suffix: "),
        (["train", "sem-gat", "--quick", "--output", str(tmp_path / "a-file" / "w.pt")], "a-file is a file"),
        (["train", "sem-gat", "--quick", "--output", str(tmp_path)], "is a folder"),
        (["train", "met-gnn", "--quick", "--output", str(tmp_path / "a-file")], "a-file is a file"),
        (
            [
                "report",
                "detection",
                "--per-environment",
                "1",
                "--r2v",
                "0",
                "--out",
                str(tmp_path / "a-file" / "report"),
            ],
            "a-file is a file",
        ),
        (["tune", "--sets", "rect", "--per-environment", "1", "--r2v", "0", "--grid", str(tmp_path)], "is a folder"),
        (
            ["benchmark", "sem-gat", "--png", str(tmp_path / "new" / "t.png")],
            "--png applies to detect, slam and online only",
        ),
        (["tune", "--what", "detection", "--jobs", "2"], "--jobs applies to slam only"),
        (["tune", "--what", "slam", "--sets", "atlantis"], "unknown validation set(s) atlantis"),
        (["report", "detection", "--jobs", "2"], "--jobs applies to slam only"),
        (["report", "slam", "--replays", "2"], "--replays applies to detection only"),
        (["report", "sem-gat", "--draws", "2"], "--draws applies to detection only"),
        (["report", "detection", "--draws", "0"], "--draws"),
        (["benchmark", "factor", "--bf16"], "--bf16 applies to sem-gat, detect and online only, not to factor"),
        (["benchmark", "detect", "--rooms", "3"], "--rooms applies to floorplan only"),
        (["benchmark", "online", "--sampled", "hops"], "sampled must be one of all, decoder, got 'hops'"),
        (["benchmark", "slam", "--sampled", "decoder"], "--sampled applies to detect and online only"),
        (["tune", "--what", "tracker", "--png", str(tmp_path / "t.png")], "--png applies to detection only"),
    ):
        result = run_cli(*args)
        assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr, args
    assert not (tmp_path / "out.xyz").exists() and not (tmp_path / "new").exists()  # a refused command makes no folder


def test_a_reader_that_stops_early_gets_no_error(tmp_path, two_room_plan):
    # `f3dsg evaluate … | head -0`: the pipe closes before the metrics are printed
    from f3dsg.floorplan import derive_scene
    from f3dsg.scene import write_scene

    write_scene(derive_scene(two_room_plan), tmp_path / "scene.json")
    (tmp_path / "graph.json").write_text(json.dumps({"format": "f3dsg.graph/1", "rooms": [], "walls": []}))
    buffered = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # as a shell pipe buffers it
    process = subprocess.Popen(
        [sys.executable, "-m", "f3dsg.cli", "evaluate", str(tmp_path / "scene.json"), str(tmp_path / "graph.json")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=buffered,
    )
    process.stdout.close()
    stderr = process.communicate(timeout=120)[1].decode()
    assert process.returncode == 1 and stderr == ""


@pytest.mark.parametrize(
    "environment",
    ["rect", "l-shaped", "eight-plane", "triangular", "large-nonrect", "non-manhattan", "dense-office", "mixed"],
)
def test_every_environment_generates_converts_and_plots(tmp_path, environment):
    from f3dsg.corruption import corrupt
    from f3dsg.floorplan import derive_scene, read_floorplan
    from f3dsg.floorplan.synthetic import ENVIRONMENTS, generate_floorplan
    from f3dsg.plotting import plot_scene

    write_floorplan(generate_floorplan(environment), tmp_path / "plan.geojson")
    plan = read_floorplan(tmp_path / "plan.geojson")
    scene = corrupt(derive_scene(plan), ENVIRONMENTS[environment].corruption, seed=1)
    png = plot_scene(scene, tmp_path / "scene.png", floorplan=plan)
    assert png.stat().st_size > 20_000  # a real picture, not an empty canvas
    assert scene.summary()["rooms"] >= 10


def test_a_tall_building_is_drawn_four_storeys_to_a_row(tmp_path):
    """Six storeys: two rows of four panels (the last two left blank), not a strip of six."""
    import matplotlib.image

    from conftest import storey_above
    from f3dsg.floorplan import derive_scene
    from f3dsg.floorplan.synthetic import generate_floorplan
    from f3dsg.plotting import STOREY_COLUMNS, plot_scene
    from f3dsg.scene import Scene

    floor = derive_scene(generate_floorplan("triangular", seed=2)).planes
    building = Scene(floor + sum((storey_above(floor, 1000 * k, 3.0 * k) for k in range(1, 6)), ()))
    assert len(building.storeys()) == 6 and STOREY_COLUMNS == 4
    height, width = matplotlib.image.imread(plot_scene(building, tmp_path / "b.png")).shape[:2]
    assert 1.6 < width / height < 2.4


def test_generate_import_plot_chain_and_demo(tmp_path):
    plan, scene, png = tmp_path / "p.geojson", tmp_path / "s.json", tmp_path / "s.png"
    assert run_cli("generate", "triangular", "--seed", "4", "-o", str(plan)).returncode == 0
    result = run_cli("import-floorplan", str(plan), "-o", str(scene), "--corruption", "frontend")
    assert result.returncode == 0, result.stderr
    assert run_cli("plot", str(scene), "-o", str(png), "--floorplan", str(plan)).returncode == 0
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_the_demo_is_a_robot_run_with_planes_learned_and_classic_factors(tmp_path):
    demo = run_cli("demo", "--out", str(tmp_path / "demo"))
    assert demo.returncode == 0, demo.stderr
    assert "environment 'large-nonrect'" in demo.stdout and "rooms with" in demo.stdout and "ATE (cm)" in demo.stdout
    rows = {
        line.split()[0]: line.split()[1:]
        for line in demo.stdout.splitlines()
        if line.split()[:1] in (["planes"], ["learned"], ["classic"])
    }
    assert (
        set(rows) == {"planes", "learned", "classic"}
        and rows["planes"][3] == "—"
        and 0.5 < float(rows["learned"][3]) <= 1.0
    )
    assert (tmp_path / "demo" / "demo.png").stat().st_size > 20_000
    assert "of planes alone" in demo.stdout and "cannot move the trajectory" in demo.stdout
    metrics = json.loads((tmp_path / "demo" / "metrics.json").read_text())
    assert set(metrics["methods"]) == {"planes", "learned", "classic"} and metrics["keyframes"] > 100
    assert all(m["ate_rmse"] < 0.05 for m in metrics["methods"].values())
    # the centroids where each method's factors put them: the Met-GNN's against the mean of the planes
    learned, classic = (metrics["methods"][m] for m in ("learned", "classic"))
    assert learned["rooms_centroid_rmse"] < 0.5 * classic["rooms_centroid_rmse"]
    assert learned["walls_centroid_rmse"] < classic["walls_centroid_rmse"]
    # the learned covariances hold what they claim; the classic factor's fixed 3 cm does not
    assert learned["rooms_in_95_ellipse"] > 0.8 > 0.2 > classic["rooms_in_95_ellipse"]
    assert learned["centroids"]["rooms"]["matched"] >= 15 and metrics["methods"]["planes"]["centroids"] is None
    scene = json.loads((tmp_path / "demo" / "learned" / "scene.json").read_text())
    assert scene["format"] == "f3dsg.scene/1" and scene["ground_truth"]["rooms"]
    assert "keyframe" in demo.stderr  # the progress bars


def test_simulate_writes_every_method_and_its_metrics(tmp_path, two_room_plan):
    from evo.tools import file_interface

    write_floorplan(two_room_plan, tmp_path / "plan.geojson")
    out = tmp_path / "run"
    result = run_cli(
        "simulate",
        str(tmp_path / "plan.geojson"),
        "--methods",
        "oracle,odometry,planes",
        "--seed",
        "2",
        "--out",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics["methods"]) == ["odometry", "planes", "oracle"]  # in the order of METHODS
    assert metrics["keyframes"] > 10 and metrics["planes"] >= 8
    for name, m in metrics["methods"].items():
        assert {"ate_rmse", "ate_online_rmse", "map_rmse", "rooms_iou", "walls_iou", "seconds"} <= set(m)
        trajectory = file_interface.read_tum_trajectory_file(str(out / name / "trajectory.tum"))
        assert trajectory.num_poses == metrics["keyframes"]
        assert (out / name / "map.png").read_bytes()[:4] == b"\x89PNG"
    assert metrics["methods"]["oracle"]["rooms_iou"] == 1.0 and metrics["methods"]["planes"]["rooms_iou"] is None
    assert metrics["methods"]["planes"]["ate_rmse"] < metrics["methods"]["odometry"]["ate_rmse"]
    assert (out / "ate.png").read_bytes()[:4] == b"\x89PNG" and (out / "ground_truth.tum").is_file()


def test_simulate_refuses_bad_input_with_status_2(tmp_path, two_room_plan):
    write_floorplan(two_room_plan, tmp_path / "plan.geojson")
    closed = centreline_plan(
        [((0, 0), (3, 0)), ((3, 0), (3, 0.5)), ((3, 0.5), (0, 0.5)), ((0, 0.5), (0, 0))], thickness=0.1
    )
    write_floorplan(closed, tmp_path / "narrow.geojson")
    (tmp_path / "a-file").write_text("")
    for args, message in (
        ([str(tmp_path / "plan.geojson"), "--methods", "planes,teleport"], "unknown method(s) 'teleport'"),
        ([str(tmp_path / "narrow.geojson")], "no free space with 0.3 m clearance"),
        ([str(tmp_path / "missing.geojson")], "no such file"),
        (["no-such-environment"], "no such file"),
        ([str(tmp_path / "plan.geojson"), "--seed", "-3"], "seed must be an integer"),
        ([str(tmp_path / "plan.geojson"), "--out", str(tmp_path / "a-file")], "a-file is a file"),
    ):
        result = run_cli("simulate", *args, "--out", str(args[-1] if "--out" in args else tmp_path / "o"))
        assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr, (
            args,
            result.stderr,
        )


def test_r2v_text_plan_imports_through_the_cli(tmp_path):
    from pathlib import Path

    fixture = next((Path(__file__).parent / "fixtures" / "r2v").rglob("*.txt"))
    result = run_cli("import-floorplan", str(fixture), "-o", str(tmp_path / "s.json"))
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "s.json").read_text())["ground_truth"]["rooms"]


def test_a_plan_in_millimetres_is_refused_then_read_with_units_and_stray_features_are_warned_of(tmp_path):
    mm = centreline_plan(
        [((0, 0), (4000, 0)), ((4000, 0), (4000, 4000)), ((4000, 4000), (0, 4000)), ((0, 4000), (0, 0))],
        doors=[((9000, 0), (9900, 0))],
        thickness=200,
    )
    write_floorplan(mm, tmp_path / "mm.geojson")
    refused = run_cli("import-floorplan", str(tmp_path / "mm.geojson"), "-o", str(tmp_path / "s.json"))
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert "implausible in metres" in refused.stderr and "give --units mm" in refused.stderr
    assert not (tmp_path / "s.json").exists()
    read = run_cli("import-floorplan", str(tmp_path / "mm.geojson"), "-o", str(tmp_path / "s.json"), "--units", "mm")
    assert read.returncode == 0, read.stderr
    assert "4 planes, 1 rooms" in read.stdout
    assert "f3dsg: warning: " in read.stderr and "openings that touch no wall open nothing: features 4" in read.stderr
    bad = run_cli(
        "import-floorplan", str(tmp_path / "mm.geojson"), "-o", str(tmp_path / "t.json"), "--units", "furlong"
    )
    assert bad.returncode == 2 and "--units 'furlong'" in bad.stderr


def test_two_planes_back_to_back_are_a_wall_and_a_scene_without_truth_recalls_nothing(tmp_path):
    planes = [
        {"id": 4, "centroid": [0, 0.1, 1.25], "normal": [0, 1, 0], "length": 3},
        {"id": 9, "centroid": [0, -0.1, 1.25], "normal": [0, -1, 0], "length": 3},
    ]
    scene = {"format": "f3dsg.scene/1", "planes": planes, "ground_truth": {"rooms": [], "walls": []}}
    (tmp_path / "pair.json").write_text(json.dumps(scene))
    detected = run_cli("detect", str(tmp_path / "pair.json"), "-o", str(tmp_path / "g.json"))
    assert detected.returncode == 0, detected.stderr
    graph = json.loads((tmp_path / "g.json").read_text())
    assert graph["rooms"] == [] and [w["planes"] for w in graph["walls"]] == [[4, 9]]
    scored = run_cli("evaluate", str(tmp_path / "pair.json"), str(tmp_path / "g.json"), "--json")
    assert scored.returncode == 0, scored.stderr
    walls = json.loads(scored.stdout)["walls"]
    assert walls["fp"] == 2 and walls["recall"] == "nan" and walls["precision"] == 0.0
    assert json.loads(scored.stdout)["centroids"]["walls"]["matched"] == 0
    text = run_cli("evaluate", str(tmp_path / "pair.json"), str(tmp_path / "g.json"))
    assert "n/a" in text.stdout and "walls: 0 matched" in text.stdout


def test_quick_training_runs_and_leaves_the_shipped_weights_alone(tmp_path):
    from f3dsg.models.loading import SEM_GAT_WEIGHTS

    before = SEM_GAT_WEIGHTS.read_bytes()
    result = run_cli("train", "sem-gat", "--quick", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "f3dsg-train-quick" / "sem_gat.pt").is_file()
    report = (tmp_path / "f3dsg-train-quick" / "REPORT.md").read_text()
    assert "| rect |" in report and "Reproduce: `f3dsg train sem-gat --quick`" in report
    assert SEM_GAT_WEIGHTS.read_bytes() == before
    # the benchmark times any weights file, e.g. this one against the shipped model
    bench = run_cli(
        "benchmark", "sem-gat", "--weights", "f3dsg-train-quick/sem_gat.pt", "--repeat", "1", "--json", cwd=tmp_path
    )
    assert bench.returncode == 0, bench.stderr
    assert [row["batched_ms"] > 0 for row in json.loads(bench.stdout)["rows"]] == [True, True]
    missing = run_cli("benchmark", "sem-gat", "--weights", "nowhere.pt", cwd=tmp_path)
    assert missing.returncode == 2 and "nowhere.pt" in missing.stderr and "Traceback" not in missing.stderr


def test_rejected_r2v_plan_exits_2_with_its_reason(tmp_path):
    from pathlib import Path

    rejected = (
        Path(__file__).parent / "fixtures/r2v/data/floorplan_representation/09/ec/84fddc3b9e2acb4f43d450f23c99/0002.txt"
    )
    result = run_cli("import-floorplan", str(rejected), "-o", str(tmp_path / "s.json"))
    assert result.returncode == 2
    assert "open to the outside" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "s.json").exists()


def test_quick_met_gnn_training_and_the_factor_benchmark(tmp_path):
    from f3dsg.models.loading import met_gnn_weights

    before = met_gnn_weights("room").read_bytes()
    result = run_cli("train", "met-gnn", "--quick", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    for kind in ("room", "wall"):
        assert (tmp_path / "f3dsg-train-quick" / f"met_gnn_{kind}.pt").is_file()
    report = (tmp_path / "f3dsg-train-quick" / "met_gnn" / "REPORT.md").read_text()
    assert "Reproduce: `f3dsg train met-gnn --quick`" in report and "## Rooms by shape" in report
    assert (tmp_path / "f3dsg-train-quick" / "met_gnn" / "by_shape.png").read_bytes()[:4] == b"\x89PNG"
    assert met_gnn_weights("room").read_bytes() == before
    bench = run_cli("benchmark", "factor", "--repeat", "1", "--json")
    assert bench.returncode == 0, bench.stderr
    rows = json.loads(bench.stdout)["factors"]
    assert set(rows) == {"learned room", "classic room", "learned wall"} and rows["learned wall"]["planes"] == 2
    assert all(r["linearize_us"] > 0 for r in rows.values())


def test_only_the_shipped_recipe_writes_the_shipped_weights():
    from f3dsg.cli import QUICK_FOLDER, _own_folder, build_parser

    folders = [
        _own_folder(build_parser().parse_args(["train", model, *flags]))
        for model in ("sem-gat", "met-gnn")
        for flags in ([], ["--seed", "3"], ["--quick"], ["--quick", "--seed", "3"])
    ]
    assert folders == [None, Path("f3dsg-train-seed3"), QUICK_FOLDER, QUICK_FOLDER] * 2


def test_training_on_from_weights_is_refused_at_once_where_it_cannot_run(tmp_path):
    for argv, message in (
        (["sem-gat", "--start", "nowhere.pt"], "nowhere.pt: no such weights file"),
        (["met-gnn", "--start", "nowhere.pt"], "--start goes on training a Sem-GAT"),
        (["sem-gat", "--quick", "--start", "nowhere.pt"], "--start goes on training a Sem-GAT"),
        (["met-gnn", "--r2v-runs", "600"], "--r2v-runs sets a Sem-GAT's robot runs"),
        (["sem-gat", "--quick", "--r2v-runs", "600"], "--r2v-runs sets a Sem-GAT's robot runs"),
        (["sem-gat", "--r2v-runs", "0"], "must be at least 1"),
        (["sem-gat", "--scaled-r2v"], "--scaled-r2v scales the thick-walled R2V plans of a Sem-GAT --start"),
        (["met-gnn", "--scaled-r2v"], "--scaled-r2v scales the thick-walled R2V plans of a Sem-GAT --start"),
    ):
        result = run_cli("train", *argv, cwd=tmp_path)
        assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr


def test_a_training_report_names_the_command_that_reproduces_it(tmp_path):
    from f3dsg.cli import _train_command, build_parser

    w, r = tmp_path / "w", tmp_path / "r"
    for argv, command in (
        (["train", "sem-gat"], "f3dsg train sem-gat"),
        (["train", "sem-gat", "--start", "before.pt"], "f3dsg train sem-gat --start before.pt"),
        (
            ["train", "sem-gat", "--start", "before.pt", "--r2v-runs", "600"],
            "f3dsg train sem-gat --start before.pt --r2v-runs 600",
        ),
        (
            ["train", "sem-gat", "--start", "before.pt", "--r2v-runs", "600", "--scaled-r2v"],
            "f3dsg train sem-gat --start before.pt --r2v-runs 600 --scaled-r2v",
        ),
        (
            ["train", "met-gnn", "--seed", "3", "--output", str(w), "--report", str(r)],
            f"f3dsg train met-gnn --seed 3 --output {w} --report {r}",
        ),
    ):
        assert _train_command(build_parser().parse_args(argv)) == command


def test_the_detection_report_pools_front_end_draws(tmp_path, monkeypatch):
    """`report detection --draws 2`: every test plan under two front-end draws, counted together, with each draw's
    IoU beside (the pooled IoU, a mediant of the draws', lies between them)."""
    from f3dsg.floorplan.r2v import R2V_ENV_VAR

    monkeypatch.setenv(R2V_ENV_VAR, str(Path(__file__).parent / "fixtures" / "r2v"))
    out = tmp_path / "detection"
    result = run_cli(
        "report",
        "detection",
        "--per-environment",
        "1",
        "--r2v",
        "1",
        "--replays",
        "1",
        "--draws",
        "2",
        "--out",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    assert "front-end draw 1 of 2" in result.stdout and "front-end draw 2 of 2" in result.stdout
    report = (out / "REPORT.md").read_text()
    assert "--r2v 1 --draws 2`" in report and "Each test plan under 2 draws of the front end" in report
    assert "| rooms IoU by draw, mean ± sd | walls IoU by draw, mean ± sd |" in report
    detection = json.loads((out / "metrics.json").read_text())["detection"]
    assert {"rect", "mixed", "r2v", "r2v-thick", "r2v-scaled"} <= set(detection)
    for m in detection.values():
        assert m["scenes"] == 1 and m["draws"] == 2
        for entity in ("rooms", "walls"):
            by_draw = m["draw_iou"][entity]
            assert len(by_draw) == 2 and min(by_draw) - 1e-12 <= m[entity]["iou"] <= max(by_draw) + 1e-12


def test_a_shipped_model_report_is_rewritten_from_its_weights_without_training(tmp_path):
    """`report sem-gat` tests the shipped weights and writes the report `train sem-gat` would, the training's
    history and settings taken from the checkpoint (here on one plan per environment, no R2V)."""
    from f3dsg.floorplan.synthetic import ENVIRONMENTS
    from f3dsg.models.loading import SEM_GAT_WEIGHTS, load_checkpoint

    out = tmp_path / "sem_gat"
    result = run_cli("report", "sem-gat", "--per-environment", "1", "--r2v", "0", "--out", str(out))
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    checkpoint = load_checkpoint(SEM_GAT_WEIGHTS)
    assert metrics["history"]["best_val_score"] == checkpoint["history"]["best_val_score"]
    assert metrics["settings"] == json.loads(json.dumps(checkpoint["training"]))
    assert sorted(metrics["test"]) == sorted(ENVIRONMENTS)
    assert all(m["scenes"] == 1 and 0.85 < m["same-room"]["f1"] <= 1.0 for m in metrics["test"].values())
    report = (out / "REPORT.md").read_text()
    assert (out / "curves.png").is_file()
    assert (
        "Reproduce: `f3dsg train sem-gat --start sem_gat_runs.pt --r2v-runs 600`; these tables: `f3dsg report "
        "sem-gat --per-environment 1 --r2v 0` (32.8 min" in report
    )
    refused = run_cli("report", "met-gnn", "--replays", "2", "--out", str(tmp_path / "m"))
    assert refused.returncode == 2 and "--replays applies to detection only" in refused.stderr
    assert "Traceback" not in refused.stderr

"""The ``f3dsg`` command: a thin layer over the library. Bad input exits with status 2 and a message."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import math
import os
import sys
import warnings
from pathlib import Path

from f3dsg.errors import InvalidInputError, checked_seed
from f3dsg.evaluate import TEST_PLANS
from f3dsg.files import staged
from f3dsg.memory import keep_freed_memory, spare_loaded_objects

REPORT_FOLDERS = {"sem-gat": "reports/sem_gat", "met-gnn": "reports/met_gnn", "sghsgnn": "reports/sghsgnn"}
QUICK_FOLDER = Path("f3dsg-train-quick")
THREADS_HELP = (
    "CPU threads for the networks (default: 1: their small forwards gain little from more, and more "
    "threads than free cores made one detection 6x slower on a busy machine)"
)
BF16_HELP = (
    "run Sem-GAT in bfloat16: faster on CPUs with bfloat16 units (AVX512-BF16, AMX), nearly the same rooms and walls"
)


SAMPLED_HELP = (
    "which Sem-GAT layers a Monte-Carlo pass samples: decoder (the default: the hops run once) or all (the paper's "
    "MC dropout, 2-4x slower)"
)
UNITS_HELP = (
    "length unit of a GeoJSON plan (m, cm, mm, in, ft) or metres per unit; for an R2V .txt, metres per "
    "pixel (default: a GeoJSON plan must look like metres, an R2V plan's scale comes from its doors)"
)


def _load_floorplan(path: Path, units: str | None = None):
    """A floor plan and its derived scene; an R2V ``.txt`` goes through the importer's rejection rules."""
    from f3dsg.floorplan import UNITS, FloorplanWarning, derive_scene, read_floorplan
    from f3dsg.floorplan.r2v import import_r2v_plan

    scale = None if units is None else UNITS.get(units) or _metres_per_unit(units)
    if path.suffix.lower() == ".txt":
        if units in UNITS:
            raise InvalidInputError(f"--units {units}: an R2V plan is drawn in pixels; give metres per pixel")
        return import_r2v_plan(path, metres_per_pixel=scale)
    with warnings.catch_warnings(record=True, action="always", category=FloorplanWarning) as caught:
        plan = read_floorplan(path, scale)
    for w in caught:
        if issubclass(w.category, FloorplanWarning):
            print(f"f3dsg: warning: {path}: {w.message}", file=sys.stderr)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    return plan, derive_scene(plan)


def _metres_per_unit(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise InvalidInputError(f"--units {text!r}: expected m, cm, mm, in, ft or a positive number of metres per unit")
    return value


def _print_summary(scene, heading: str) -> None:
    s = scene.summary()
    print(f"{heading}: {s['planes']} planes, {s.get('rooms', 0)} rooms, {s.get('walls', 0)} walls")
    for size, count in s.get("rooms_by_planes", {}).items():
        print(f"  rooms with {size:2d} planes: {count}")


DEMO_ENVIRONMENT = "large-nonrect"
DEMO_METHODS = ("planes", "learned", "classic")


def cmd_demo(args: argparse.Namespace) -> int:
    from f3dsg.floorplan import write_floorplan
    from f3dsg.floorplan.synthetic import ENVIRONMENTS, generate_floorplan

    plan = generate_floorplan(args.environment, seed=args.seed)
    print(f"environment '{args.environment}' (seed {plan.meta['seed']}): {ENVIRONMENTS[args.environment].description}")
    simulation = _robot_run(plan, DEMO_METHODS, args.run_seed, Path(args.out), args.threads)
    write_floorplan(plan, Path(args.out) / "plan.geojson")
    learned = Path(args.out) / "learned" / "map.png"
    (Path(args.out) / "demo.png").write_bytes(learned.read_bytes())
    metrics = {name: m.as_dict() for name, m in simulation.metrics.items()}
    spread = max(abs(m["ate_rmse"] / metrics["planes"]["ate_rmse"] - 1) for m in metrics.values())
    rooms = ", ".join(
        f"{name} {100 * m['rooms_centroid_rmse']:.0f} cm" for name, m in metrics.items() if m["rooms_centroid_rmse"]
    )
    print(
        f"every method's ATE within {spread:.1%} of planes alone: concept factors locate the rooms and walls (room "
        f"centroids off the plan's by {rooms}), but on free centroids they cannot move the trajectory "
        "(docs/robot-runs.md §9)"
    )
    print(f"wrote plan.geojson, demo.png (the learned map) and the run's files in {args.out}")
    return 0


def _robot_run(plan, methods, seed: int, out: Path, threads: int = 1):
    """One robot run through ``plan`` with ``methods``: summary, comparison table, files in ``out``."""
    _torch_threads(threads)
    from f3dsg.evaluate.slam_report import format_table, simulate, write_simulation
    from f3dsg.slam.world import World

    world = World.of(plan)
    _spare_loaded_stack()
    _print_summary(world.truth, "floor plan")
    simulation = simulate(world, methods, seed=seed, progress=True)
    trajectory = simulation.recording.trajectory
    print(
        f"robot run (seed {seed}): {trajectory.length:.0f} m through {len(trajectory.rooms)} rooms, "
        f"{len(trajectory.poses)} keyframes"
        + (
            f"; {len(trajectory.unreachable)} rooms out of reach (rooms {', '.join(map(str, trajectory.unreachable))})"
            if trajectory.unreachable
            else ""
        )
    )
    print(format_table(simulation))
    write_simulation(simulation, out)
    return simulation


def cmd_simulate(args: argparse.Namespace) -> int:
    from f3dsg.evaluate.slam_report import checked_methods
    from f3dsg.floorplan.synthetic import ENVIRONMENTS, generate_floorplan

    methods = checked_methods(args.methods.split(","))
    if args.plan not in ENVIRONMENTS and not Path(args.plan).exists():
        raise InvalidInputError(f"{args.plan}: no such file, nor a reference environment ({', '.join(ENVIRONMENTS)})")
    if args.plan in ENVIRONMENTS and args.units is not None:
        raise InvalidInputError(f"--units applies to a plan file, not to the reference environment {args.plan!r}")
    plan = (
        generate_floorplan(args.plan) if args.plan in ENVIRONMENTS else _load_floorplan(Path(args.plan), args.units)[0]
    )
    _robot_run(plan, methods, args.seed, Path(args.out), args.threads)
    print(
        "wrote metrics.json, ate.png and per method trajectory.tum, online.tum, scene.json, graph.json, map.png "
        f"in {args.out}"
    )
    return 0


def cmd_generate(args: argparse.Namespace) -> int:
    from f3dsg.floorplan import write_floorplan
    from f3dsg.floorplan.synthetic import generate_floorplan

    plan = generate_floorplan(args.environment, seed=args.seed)
    write_floorplan(plan, args.output)
    print(
        f"wrote {args.output}: {len(plan.walls)} wall features, {len(plan.openings)} openings, {len(plan.rooms)} rooms"
    )
    return 0


def cmd_import_floorplan(args: argparse.Namespace) -> int:
    from f3dsg.corruption import corrupt
    from f3dsg.scene import write_scene

    _, scene = _load_floorplan(Path(args.input), args.units)
    scene = corrupt(scene, args.corruption, seed=args.seed)
    write_scene(scene, args.output)
    _print_summary(scene, f"wrote {args.output}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from f3dsg.plotting import plot_scene
    from f3dsg.scene import read_scene

    scene = read_scene(args.scene)
    graph = None
    if args.graph is not None:
        graph = _graph_of(args.graph, scene, args.scene)
    if args.floorplan is None and args.units is not None:
        raise InvalidInputError("--units applies to --floorplan, which was not given")
    plan = None if args.floorplan is None else _load_floorplan(Path(args.floorplan), args.units)[0]
    print(f"wrote {plot_scene(scene, args.output, graph=graph, floorplan=plan)}")
    return 0


def _refuse_unused(args: argparse.Namespace, target: str, options: dict[str, tuple[str, ...]]) -> None:
    """An option given for a target that does not use it is an error, not silently ignored."""
    for option, targets in options.items():
        if getattr(args, option.removeprefix("--").replace("-", "_")) not in (None, False) and target not in targets:
            names = targets[0] if len(targets) == 1 else f"{', '.join(targets[:-1])} and {targets[-1]}"
            raise InvalidInputError(f"{option} applies to {names} only, not to {target}")


def cmd_benchmark(args: argparse.Namespace) -> int:
    from f3dsg.evaluate.benchmark import benchmark_detect, benchmark_factor, benchmark_floorplan, benchmark_sem_gat

    _refuse_unused(
        args,
        args.target,
        {
            "--weights": ("sem-gat", "detect", "online"),
            "--bf16": ("sem-gat", "detect", "online"),
            "--png": ("detect", "slam", "online"),
            "--sampled": ("detect", "online"),
            "--rooms": ("floorplan",),
            **{option: ("paper",) for option in PAPER_OPTIONS},
        },
    )
    if args.target in ("paper", "slam", "online", "detect"):
        _spare_loaded_stack()
    if args.target == "paper":
        return _paper_benchmark(args)
    if args.target == "floorplan":
        result = benchmark_floorplan(rooms=args.rooms or 200, repeat=args.repeat)
    elif args.target == "sem-gat":
        result = benchmark_sem_gat(repeat=args.repeat, model=_sem_gat(args))
    elif args.target == "factor":
        result = benchmark_factor(repeat=200 * args.repeat)
    elif args.target == "slam":
        from f3dsg.evaluate.benchmark import benchmark_slam

        result = benchmark_slam(out_png=args.png)
    elif args.target == "online":
        from f3dsg.evaluate.benchmark import benchmark_online

        result = benchmark_online(repeat=args.repeat, out_png=args.png, model=_sem_gat(args), sampled=args.sampled)
    else:
        result = benchmark_detect(repeat=args.repeat, out_png=args.png, model=_sem_gat(args), sampled=args.sampled)
    print(json.dumps(result.as_dict(), indent=1, allow_nan=False) if args.json else result)
    return 0


PAPER_OPTIONS = ("--envs", "--r2v", "--seeds", "--jobs", "--out", "--quick", "--scheduler")
PAPER_OUT = Path("reports/paper")
PAPER_QUICK_OUT = Path("f3dsg-paper-quick")


def _paper_benchmark(args: argparse.Namespace) -> int:
    from f3dsg.evaluate.paper_benchmark import QUICK_SUITE, PaperSuite, run_paper_benchmark, write_paper_benchmark

    if args.quick and any(getattr(args, name) is not None for name in ("envs", "r2v", "seeds")):
        raise InvalidInputError("--quick is one fixed run: leave out --envs, --r2v and --seeds")
    default = PaperSuite()
    suite = (
        QUICK_SUITE
        if args.quick
        else PaperSuite(
            tuple(e for e in args.envs.split(",") if e) if args.envs is not None else default.environments,
            args.seeds or default.per_environment,
            default.r2v if args.r2v is None else args.r2v,
        )
    )
    out = args.out or (PAPER_QUICK_OUT if args.quick else PAPER_OUT)
    command = "f3dsg benchmark paper" + (
        " --quick"
        if args.quick
        else f" --envs {','.join(suite.environments)} --seeds {suite.per_environment} --r2v {suite.r2v}"
    )
    rows = run_paper_benchmark(suite, jobs=args.jobs or os.cpu_count() or 1, scheduler=args.scheduler)
    path = write_paper_benchmark(rows, command, out)
    print(path.read_text(encoding="utf-8"))
    print(f"wrote {path}")
    return 0


def _sem_gat(args: argparse.Namespace):
    """The Sem-GAT that ``--weights`` and ``--bf16`` ask for, with a warning where bfloat16 is emulated."""
    from f3dsg.models.loading import load_sem_gat, native_bfloat16

    if args.bf16 and not native_bfloat16():
        print(
            "f3dsg: warning: this CPU has no bfloat16 units (AVX512-BF16 or AMX); --bf16 is emulated and slower",
            file=sys.stderr,
        )
    return load_sem_gat(getattr(args, "weights", None), bfloat16=args.bf16)


LONG_RUN_MODULES = ("f3dsg.concepts", "f3dsg.slam.run")


def _spare_loaded_stack() -> None:
    """Import what a run over many detection steps loads (torch, PyG, GTSAM, the detector, the robot run) and leave
    it out of the collector's full collections (``memory.spare_loaded_objects``): one of them walked some 400,000
    objects, 0.2 s, every few online steps."""
    for module in LONG_RUN_MODULES:
        importlib.import_module(module)
    spare_loaded_objects()


def _torch_threads(threads: int) -> None:
    """Import torch (after the input is read: a bad file is refused before seconds of importing) on ``threads``."""
    import torch

    torch.set_num_threads(threads)


DETECT_METHODS = ("learned", "geometric", "sghsgnn", "sgraphs", "hydra")
LEARNED_OPTIONS = (
    "--weights",
    "--k",
    "--linkage",
    "--spread-floor",
    "--tau-e",
    "--wall-overlap",
    "--sampled",
    "--bf16",
)


def cmd_detect(args: argparse.Namespace) -> int:
    from f3dsg.scene import read_scene, write_graph

    _refuse_unused(
        args,
        args.method,
        {"--floorplan": ("sgraphs", "hydra"), **{option: ("learned",) for option in LEARNED_OPTIONS}},
    )
    if args.method in ("sgraphs", "hydra") and args.floorplan is None:
        raise InvalidInputError(f"--method {args.method} reads the free space: give the scene's plan with --floorplan")
    scene = read_scene(args.scene)
    _torch_threads(args.threads)
    graph = _detected(scene, args)
    with staged() as output:  # the graph and its picture land together or not at all
        write_graph(graph, output(args.output))
        if args.png:
            from f3dsg.plotting import plot_scene

            plot_scene(scene, output(args.png), graph=graph)
    storeys = len(scene.storeys())
    over = f"{len(scene.planes)} planes" + (f" on {storeys} storeys" if storeys > 1 else "")
    print(f"wrote {args.output}: {len(graph.rooms)} rooms, {len(graph.walls)} walls over {over}")
    if args.png:
        print(f"wrote {args.png}")
    return 0


def _detected(scene, args: argparse.Namespace):
    """The concept graph of ``scene`` by ``args.method``: the learned detector with its options, or a baseline."""
    from f3dsg import baselines

    if args.method == "learned":
        from f3dsg.concepts import DetectionSettings, detect

        settings = DetectionSettings(
            seed=args.seed,
            **{
                name: getattr(args, name)
                for name in ("k", "linkage", "spread_floor", "tau_e", "wall_overlap", "sampled")
                if getattr(args, name) is not None
            },
        )
        return detect(scene, _sem_gat(args), settings)
    planes_alone = {"geometric": baselines.geometric_concepts, "sghsgnn": baselines.sghsgnn_concepts}
    if args.method in planes_alone:
        return _storey_by_storey(scene, planes_alone[args.method])
    storeys = len(scene.storeys())
    if storeys > 1:
        raise InvalidInputError(
            f"--method {args.method} reads the free space of one floor plan, but the scene's planes lie on "
            f"{storeys} storeys (docs/method.md §6): give it one storey's planes"
        )
    free = baselines.FreeSpace.of_floorplan(_load_floorplan(Path(args.floorplan), args.units)[0])
    return (baselines.sgraphs_concepts if args.method == "sgraphs" else baselines.hydra_concepts)(scene, free)


def _storey_by_storey(scene, detect_one):
    """A baseline's rooms and walls found on each storey of ``scene`` (``Scene.storeys``), as the learned detector
    finds them, numbered in order."""
    from dataclasses import replace

    from f3dsg.scene import ConceptGraph

    graphs = [detect_one(storey) for storey in scene.storeys()]
    if len(graphs) == 1:
        return graphs[0]
    return ConceptGraph(
        *(
            tuple(replace(c, id=k) for k, c in enumerate(c for g in graphs for c in getattr(g, kind)))
            for kind in ("rooms", "walls")
        )
    )


def _graph_of(path: str, scene, scene_path: str):
    """The concept graph at ``path``, refused with both file names if it names planes the scene lacks."""
    from f3dsg.scene import read_graph

    graph = read_graph(path)
    try:
        graph.check_planes(scene)
    except InvalidInputError as err:
        raise InvalidInputError(f"{path}: {err} (planes of {scene_path})") from None
    return graph


def cmd_evaluate(args: argparse.Namespace) -> int:
    from f3dsg.evaluate.detection import centroid_errors, evaluate_graph, format_metrics
    from f3dsg.scene import json_ready, read_scene

    scene = read_scene(args.scene)
    graph = _graph_of(args.graph, scene, args.scene)
    metrics = {**evaluate_graph(scene, graph), "centroids": centroid_errors(scene, graph)}
    if args.json:
        print(json.dumps(json_ready({k: v.as_dict() for k, v in metrics.items()}), indent=1, allow_nan=False))
    else:
        print(format_metrics(metrics))
        print(metrics["centroids"])
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from f3dsg.datasets import scene_sets
    from f3dsg.evaluate.tuning import plot_detection_grid, tune_detection, tune_tracker
    from f3dsg.floorplan.synthetic import ENVIRONMENTS
    from f3dsg.models.loading import load_sem_gat

    _refuse_unused(args, args.what, {"--png": ("detection",), "--jobs": ("slam",)})
    default_sets = [*ENVIRONMENTS, "r2v"]
    views = ["r2v-thick", "r2v-scaled"]
    set_names = default_sets + (views if args.what != "slam" else [])
    unknown = sorted(set(args.sets or ()) - set(set_names))
    if unknown:
        raise InvalidInputError(f"unknown validation set(s) {', '.join(unknown)}; valid: {', '.join(set_names)}")
    chosen = args.sets or default_sets
    if args.what == "slam":
        return _tune_slam(args, chosen)
    args.per_environment = args.per_environment or 24
    sets = scene_sets(
        "val",
        args.per_environment,
        args.r2v if {"r2v", *views} & set(chosen) else 0,
        environments=[name for name in ENVIRONMENTS if name in chosen],
        thick_r2v=bool(set(views) & set(chosen)),
    )
    scenes = [s for name, found in sets.items() if name in chosen for s in found]
    result = (tune_tracker if args.what == "tracker" else tune_detection)(load_sem_gat(), scenes)
    print(result)
    _write_grid([point.row() for point in result.grid], args.grid)
    if args.png:
        plot_detection_grid(result, args.png)
        print(f"wrote {args.png}")
    return 0


def _tune_slam(args: argparse.Namespace, chosen: list[str]) -> int:
    from f3dsg.datasets import plan_sources
    from f3dsg.evaluate.slam_report import tune_slam
    from f3dsg.floorplan.synthetic import ENVIRONMENTS

    r2v = (2 if args.r2v is None else args.r2v) if "r2v" in chosen else 0
    sources = plan_sources("val", args.per_environment or 1, r2v, [name for name in ENVIRONMENTS if name in chosen])
    result = tune_slam(sources, jobs=args.jobs or 1)
    print(result)
    _write_grid(result.as_dict()["rows"], args.grid)
    return 0


def _write_grid(rows: list[dict], path: str | None) -> None:
    """Every setting of a tuning grid with its scores, as JSON (an infinite spread floor as the string "inf")."""
    from f3dsg.scene import json_ready, write_json

    if path is None:
        return
    write_json(json_ready(rows), path)
    print(f"wrote {path}")


SLAM_REPORT = {"per_environment": 3, "r2v": 10, "out": "reports/slam"}
"""Defaults of ``f3dsg report slam``: 3 test plans per environment and 10 R2V test plans."""


def cmd_report(args: argparse.Namespace) -> int:
    _refuse_unused(args, args.what, {"--replays": ("detection",), "--draws": ("detection",), "--jobs": ("slam",)})
    if args.what == "slam":
        return _slam_report(args)
    args.per_environment = args.per_environment or TEST_PLANS
    if args.what in REPORT_FOLDERS:
        from f3dsg.training.reproduce import report_shipped

        out = args.out or Path(REPORT_FOLDERS[args.what])
        print(f"wrote {report_shipped(args.what, out, args.per_environment, args.r2v)}")
        return 0
    args.replays = args.replays or 2
    args.out = args.out or Path("reports/detection")
    from f3dsg.concepts import DetectionSettings
    from f3dsg.datasets import scene_sets
    from f3dsg.evaluate.detection_report import detection_metrics, pooled_draws, replay_metrics, write_detection_report
    from f3dsg.models.loading import load_sem_gat

    model, settings, draws = load_sem_gat(), DetectionSettings(), []
    for draw in range(args.draws or 1):
        if args.draws:
            print(f"front-end draw {draw + 1} of {args.draws}", flush=True)
        sets = scene_sets("test", args.per_environment, args.r2v, thick_r2v=True, draw=draw)
        draws.append(detection_metrics(model, sets, settings))
        if draw == 0:
            replays = replay_metrics(model, sets, per_set=args.replays, settings=settings)
    results = pooled_draws(draws)
    command = f"f3dsg report detection --per-environment {args.per_environment} --replays {args.replays}" + (
        f" --r2v {args.r2v}" if args.r2v is not None else ""
    )
    command += f" --draws {args.draws}" if args.draws else ""
    path = write_detection_report(results, replays, settings, command, args.out)
    for name, m in results.items():
        print(
            f"  {name:14s} rooms IoU {m['rooms'].total.iou:.3f} (baseline {m['baseline_rooms'].total.iou:.3f})  "
            f"walls IoU {m['walls'].total.iou:.3f} (baseline {m['baseline_walls'].total.iou:.3f})"
        )
    print(f"wrote {path}")
    return 0


def _slam_report(args: argparse.Namespace) -> int:
    from f3dsg.datasets import plan_sources
    from f3dsg.evaluate.slam_report import run_report, write_slam_report
    from f3dsg.slam import F3DSG_METHODS

    per_environment = args.per_environment or SLAM_REPORT["per_environment"]
    r2v = SLAM_REPORT["r2v"] if args.r2v is None else args.r2v
    out = args.out or Path(SLAM_REPORT["out"])
    command = f"f3dsg report slam --per-environment {per_environment} --r2v {r2v}"
    _spare_loaded_stack()
    results = run_report(plan_sources("test", per_environment, r2v), F3DSG_METHODS, jobs=args.jobs or 1)
    path = write_slam_report(results, command, out)
    print(path.read_text(encoding="utf-8"))
    print(f"wrote {path}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from f3dsg.datasets import R2V_SCALE_RANGE
    from f3dsg.models.loading import SEM_GAT_WEIGHTS, WEIGHTS_DIR
    from f3dsg.training.met_gnn import MetGNNTraining
    from f3dsg.training.reproduce import (
        quick_met_gnn,
        quick_sem_gat,
        quick_sghsgnn,
        reproduce_met_gnn,
        reproduce_sem_gat,
        reproduce_sghsgnn,
        thick_walls_sem_gat,
        with_r2v_runs,
    )
    from f3dsg.training.sem_gat import SemGATTraining
    from f3dsg.training.sghsgnn import SghsGnnTraining

    sem_gat = args.model == "sem-gat"
    problem = args.output and _writable(Path(args.output), folder=not sem_gat)
    if problem:
        raise InvalidInputError(f"cannot write {args.output!r}: {problem}")
    if args.start is not None:
        from f3dsg.models.loading import load_sem_gat

        if not sem_gat or args.quick:
            raise InvalidInputError("--start goes on training a Sem-GAT (not with --quick)")

        load_sem_gat(args.start)  # a file that is no Sem-GAT is refused now, not after the data are made
    if args.r2v_runs is not None and (not sem_gat or args.quick):
        raise InvalidInputError("--r2v-runs sets a Sem-GAT's robot runs (not with --quick, which drives none)")
    if args.scaled_r2v and args.start is None:
        raise InvalidInputError("--scaled-r2v scales the thick-walled R2V plans of a Sem-GAT --start")
    own = _own_folder(args)
    report = args.report or (
        own / ("" if sem_gat else args.model.replace("-", "_")) if own else REPORT_FOLDERS[args.model]
    )
    if sem_gat:
        if args.start is not None:
            settings = thick_walls_sem_gat(args.start, args.seed)
        else:
            settings = quick_sem_gat(args.seed) if args.quick else SemGATTraining(seed=args.seed)
        if args.r2v_runs is not None:
            settings = with_r2v_runs(settings, args.r2v_runs)
        if args.scaled_r2v:
            settings = dataclasses.replace(settings, r2v_scale_range=R2V_SCALE_RANGE)
        weights = args.output or (own / "sem_gat.pt" if own else SEM_GAT_WEIGHTS)
        written = reproduce_sem_gat(settings, weights, report, _train_command(args), quick=args.quick)
    else:
        quick, full, reproduce = {
            "met-gnn": (quick_met_gnn, MetGNNTraining, reproduce_met_gnn),
            "sghsgnn": (quick_sghsgnn, SghsGnnTraining, reproduce_sghsgnn),
        }[args.model]
        settings = quick(args.seed) if args.quick else full(seed=args.seed)
        folder = args.output or own or WEIGHTS_DIR
        written = reproduce(settings, folder, report, _train_command(args), quick=args.quick)
    print(f"wrote {written}")
    return 0


def _own_folder(args: argparse.Namespace) -> Path | None:
    """Where a run that is not the shipped recipe writes what it is not told where to write: a smoke run
    (``--quick``) or another seed never overwrites the shipped weights or reports."""
    if args.quick:
        return QUICK_FOLDER
    return Path(f"f3dsg-train-seed{args.seed}") if args.seed else None


def _train_command(args: argparse.Namespace) -> str:
    """The command line that reproduces a training run, for its report."""
    given = [
        f" --{name.replace('_', '-')}" + ("" if getattr(args, name) is True else f" {getattr(args, name)}")
        for name in ("start", "r2v_runs", "scaled_r2v", "output", "report")
        if getattr(args, name) not in (None, False)
    ]
    flags = (" --quick" if args.quick else "") + (f" --seed {args.seed}" if args.seed else "")
    return f"f3dsg train {args.model}{flags}" + "".join(given)


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def _int_at_least(text: str, low: int) -> int:
    value = _int(text)
    if value < low:
        raise argparse.ArgumentTypeError(f"must be at least {low}, got {value}")
    return value


def _positive_int(text: str) -> int:
    return _int_at_least(text, 1)


def _count(text: str) -> int:
    return _int_at_least(text, 0)


def _seed(text: str) -> int:
    value = _int(text)
    try:
        return checked_seed(value)
    except InvalidInputError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _writable(path: Path, folder: bool) -> str | None:
    """Why ``path`` (a file, or a ``folder``) could not be written, or None: its nearest existing folder must
    let us write, and nothing there may be of the other kind. Checked, not made, while the arguments are read."""
    if path.exists() and path.is_dir() != folder:
        return f"{path} is {'a file' if folder else 'a folder'}"
    if path.exists() and not folder:  # a file to replace, or a device or pipe to write into
        return None if os.access(path, os.W_OK) else f"{path} is not writable"
    existing = next(p for p in (path, *path.parents) if p.exists())
    if not existing.is_dir():
        return f"{existing} is a file"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"{existing} is not writable"
    return None


def _output_type(folder: bool):
    """An argparse type for a file or folder to write, refused before the work and not after it."""

    def checked(text: str) -> Path:
        problem = _writable(Path(text), folder)
        if problem:
            raise argparse.ArgumentTypeError(f"cannot write {text!r}: {problem}")
        return Path(text)

    return checked


_output_path, _output_folder = _output_type(folder=False), _output_type(folder=True)


def _image_path(text: str) -> Path:
    """A picture's path, refused at once unless matplotlib can write its suffix (not after the work is done)."""
    from matplotlib.backend_bases import FigureCanvasBase

    formats = FigureCanvasBase.get_supported_filetypes()
    if Path(text).suffix.lower().removeprefix(".") not in formats:
        raise argparse.ArgumentTypeError(
            f"{text!r} needs an image suffix: {', '.join('.' + f for f in sorted(formats))}"
        )
    return _output_path(text)


def build_parser() -> argparse.ArgumentParser:
    from f3dsg.corruption import PROFILES
    from f3dsg.floorplan.synthetic import ENVIRONMENTS
    from f3dsg.slam import METHODS

    parser = argparse.ArgumentParser(prog="f3dsg", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "demo", help="a robot run through a reference environment with planes, learned and classic factors"
    )
    p.add_argument(
        "--environment",
        default=DEMO_ENVIRONMENT,
        choices=sorted(ENVIRONMENTS),
        metavar="ENV",
        help=f"reference environment (default: {DEMO_ENVIRONMENT})",
    )
    p.add_argument("--seed", type=_seed, default=None, help="fresh plan of the environment (default: its own seed)")
    p.add_argument("--run-seed", type=_seed, default=0, help="seed of the sensor and odometry noise (default: 0)")
    p.add_argument("--out", default="f3dsg-demo", type=_output_folder, help="output folder (default: f3dsg-demo)")
    p.add_argument("--threads", type=_positive_int, default=1, help=THREADS_HELP)
    p.set_defaults(run=cmd_demo)

    p = sub.add_parser(
        "simulate", help="a robot run through a floor plan, mapped by each method: ATE, map, rooms, walls"
    )
    p.add_argument(
        "plan", metavar="ENV|plan.geojson|plan.txt", help="a reference environment, a GeoJSON plan or an R2V .txt"
    )
    p.add_argument(
        "--methods", default="all", help=f"comma-separated methods of {', '.join(METHODS)}, or all (default: all)"
    )
    p.add_argument(
        "--seed", type=_seed, default=0, help="seed of the sensor and odometry noise and of the MC passes (default: 0)"
    )
    p.add_argument(
        "--out", default="f3dsg-simulate", type=_output_folder, help="output folder (default: f3dsg-simulate)"
    )
    p.add_argument("--threads", type=_positive_int, default=1, help=THREADS_HELP)
    p.add_argument("--units", default=None, help=UNITS_HELP)
    p.set_defaults(run=cmd_simulate)

    p = sub.add_parser("generate", help="write a synthetic floor plan (GeoJSON)")
    p.add_argument("environment", metavar="ENV", help="reference environment name")
    p.add_argument("--seed", type=_seed, default=None, help="fresh variant (default: the environment's own seed)")
    p.add_argument("-o", "--output", required=True, type=_output_path, help="output .geojson")
    p.set_defaults(run=cmd_generate)

    p = sub.add_parser("import-floorplan", help="floor plan (GeoJSON or R2V .txt) -> scene.json with ground truth")
    p.add_argument("input", help="plan.geojson or an R2V plan.txt")
    p.add_argument("-o", "--output", required=True, type=_output_path, help="output scene .json")
    p.add_argument(
        "--corruption", default="none", choices=sorted(PROFILES), help="front-end corruption (default: none)"
    )
    p.add_argument("--seed", type=_seed, default=0, help="seed of the corruption (default: 0)")
    p.add_argument("--units", default=None, help=UNITS_HELP)
    p.set_defaults(run=cmd_import_floorplan)

    p = sub.add_parser("plot", help="top-down picture of a scene and, optionally, a concept graph")
    p.add_argument("scene", help="scene .json")
    p.add_argument("graph", nargs="?", default=None, help="concept graph .json (optional)")
    p.add_argument("-o", "--output", required=True, type=_image_path, help="output .png")
    p.add_argument("--floorplan", default=None, help="draw this floor plan's walls and doors underneath")
    p.add_argument("--units", default=None, help=UNITS_HELP)
    p.set_defaults(run=cmd_plot)

    p = sub.add_parser("detect", help="planes in, rooms and walls out (concept graph JSON)")
    p.add_argument("scene", help="scene .json")
    p.add_argument("-o", "--output", required=True, type=_output_path, help="output concept graph .json")
    p.add_argument("--png", default=None, type=_image_path, help="also draw the detected graph here")
    p.add_argument(
        "--method",
        choices=DETECT_METHODS,
        default="learned",
        help="f3dsg's learned detector (default) or a baseline: the geometric rule, SghsGnn, S-Graphs+ or Hydra",
    )
    p.add_argument(
        "--floorplan",
        default=None,
        help="sgraphs, hydra: the scene's floor plan, whose drivable space they read (rasterised at 0.1 m)",
    )
    p.add_argument("--units", default=None, help="--floorplan's units: " + UNITS_HELP)
    p.add_argument("--weights", default=None, help="Sem-GAT weights (default: the shipped ones)")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the Monte-Carlo dropout passes")
    p.add_argument(
        "--k",
        type=_positive_int,
        default=None,
        help="neighbours per plane of the proximity graph (default: 25; 15 is faster, with fewer rooms right)",
    )
    p.add_argument(
        "--linkage",
        type=float,
        default=None,
        help="least weighted mean P(same-room) for two clusters to merge (default: 0.4; f3dsg tune chooses it)",
    )
    p.add_argument(
        "--spread-floor",
        type=float,
        default=None,
        help="weigh each pair in the linkage by 1 / (1 + s / this), s the spread of its P(same-room) over the "
        "MC passes (default: 0.02; inf weighs all alike)",
    )
    p.add_argument(
        "--tau-e",
        type=float,
        default=None,
        help="least edge confidence for a same-wall pair to count (default: 0.75; f3dsg tune chooses it)",
    )
    p.add_argument(
        "--wall-overlap",
        type=float,
        default=None,
        help="least overlap (m) of a wall's two faces along it (default: -2; negative: faces seen in part may be "
        "that far apart)",
    )
    p.add_argument("--sampled", default=None, metavar="LAYERS", help=SAMPLED_HELP)
    p.add_argument("--bf16", action="store_true", help=BF16_HELP)
    p.add_argument("--threads", type=_positive_int, default=1, help=THREADS_HELP)
    p.set_defaults(run=cmd_detect)

    p = sub.add_parser(
        "evaluate",
        help="plane-level precision / recall / IoU of a concept graph against the scene's ground truth, and the "
        "centroid RMSE of the rooms and walls found as the plan has them",
    )
    p.add_argument("scene", help="scene .json with ground truth")
    p.add_argument("graph", help="concept graph .json")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(run=cmd_evaluate)

    p = sub.add_parser("tune", help="choose the detection thresholds on the validation split")
    p.add_argument(
        "--what",
        choices=["detection", "tracker", "slam"],
        default="detection",
        help="detection: k x tau_e x the linkage threshold x its spread floor (default); tracker: the tracker "
        "settings, on online replays; slam: the learned covariance's alpha and the classic factor's "
        "variance, against ATE on validation robot runs",
    )
    p.add_argument(
        "--per-environment",
        type=_positive_int,
        default=None,
        help="validation plans per environment (default: 24; slam: 1)",
    )
    p.add_argument("--r2v", type=_count, default=None, help="R2V validation plans (default: all; slam: 2)")
    p.add_argument(
        "--jobs", type=_positive_int, default=None, help="slam: validation runs in parallel processes (default: 1)"
    )
    p.add_argument(
        "--sets",
        nargs="+",
        default=None,
        metavar="SET",
        help="only these validation sets (environment names, r2v; for detection and tracker also r2v-thick, "
        "the R2V plans with walls 0.05-0.6 m thick, and r2v-scaled, those also at 0.8-1.6x their scale with doors "
        "as wide; default: every environment and r2v)",
    )
    p.add_argument(
        "--png",
        default=None,
        type=_image_path,
        help="detection: also plot room IoU against the linkage threshold for each k here",
    )
    p.add_argument(
        "--grid",
        default=None,
        type=_output_path,
        help="also write every setting of the grid with its scores here (.json)",
    )
    p.set_defaults(run=cmd_tune)

    p = sub.add_parser(
        "report",
        help="test-split reports: detection accuracy against the baseline with the online replay, robot runs with "
        "every method, or a shipped model's training report (its test tables, without the training)",
    )
    p.add_argument("what", choices=["detection", "slam", *sorted(REPORT_FOLDERS)], help="which report")
    p.add_argument(
        "--per-environment",
        type=_positive_int,
        default=None,
        help=f"test plans per environment (default: {TEST_PLANS}, for slam 3)",
    )
    p.add_argument("--r2v", type=_count, default=None, help="R2V test plans (default: the whole split, for slam 10)")
    p.add_argument(
        "--replays", type=_positive_int, default=None, help="detection: replayed scenes per test set (default: 2)"
    )
    p.add_argument(
        "--draws",
        type=_positive_int,
        default=None,
        help="detection: each test plan under this many draws of the front end, pooled, with each draw's IoU "
        "(default: 1)",
    )
    p.add_argument("--jobs", type=_positive_int, default=None, help="slam: runs in parallel processes (default: 1)")
    p.add_argument(
        "--out",
        default=None,
        type=_output_folder,
        help="report folder (default: reports/detection, reports/slam, reports/sem_gat, reports/met_gnn or "
        "reports/sghsgnn)",
    )
    p.set_defaults(run=cmd_report)

    p = sub.add_parser("train", help="train a model and write its weights and training report")
    p.add_argument(
        "model", choices=sorted(REPORT_FOLDERS), help="which model (met-gnn, sghsgnn: the room and the wall model)"
    )
    p.add_argument("--seed", type=_seed, default=0, help="training seed (default: 0, the shipped weights)")
    p.add_argument(
        "--output",
        default=None,
        help="weights file (sem-gat) or folder (met-gnn, sghsgnn) (default: the package's shipped weights)",
    )
    p.add_argument(
        "--report",
        default=None,
        type=_output_folder,
        help="report folder (default: reports/sem_gat, reports/met_gnn or reports/sghsgnn)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a seconds-long smoke run on a handful of plans, written to f3dsg-train-quick/",
    )
    p.add_argument(
        "--start",
        default=None,
        help="sem-gat: go on training these weights for 8 epochs with R2V's walls 0.05-0.6 m thick (the shipped "
        "weights' recipe, from the ones before them, with --r2v-runs 600: docs/method.md)",
    )
    p.add_argument(
        "--r2v-runs",
        type=_positive_int,
        default=None,
        metavar="N",
        help="sem-gat: R2V training plans driven as robot runs, whose map planes it learns from (default: 200)",
    )
    p.add_argument(
        "--scaled-r2v",
        action="store_true",
        help="sem-gat with --start: the thick-walled R2V plans each also at 0.8-1.6x its estimated scale, doors "
        "as wide (R2V's rooms are small)",
    )
    p.set_defaults(run=cmd_train)

    p = sub.add_parser(
        "benchmark",
        help="time a stage: floor-plan generation + conversion, Sem-GAT, detect, an online step, a factor, or a robot "
        "run; or the paper's comparison of every method and baseline on the same robot runs",
    )
    p.add_argument(
        "target",
        choices=["floorplan", "sem-gat", "detect", "online", "factor", "slam", "paper"],
        help="what to time (paper: rooms, walls, ATE, tracker variance and time of every method on robot runs)",
    )
    p.add_argument(
        "--png",
        default=None,
        type=_image_path,
        help="detect: also plot the time per stage against graph order here; slam: the iSAM2 update against map "
        "planes; online: the step time against map planes",
    )
    p.add_argument("--rooms", type=_positive_int, default=None, help="floorplan: rooms in the plan (default: 200)")
    p.add_argument("--repeat", type=_positive_int, default=5, help="repetitions (default: 5; factor: 200× that)")
    p.add_argument(
        "--weights", default=None, help="sem-gat, detect, online: Sem-GAT weights to time (default: the shipped ones)"
    )
    p.add_argument("--bf16", action="store_true", help="sem-gat, detect, online: " + BF16_HELP)
    p.add_argument("--sampled", default=None, metavar="LAYERS", help="detect, online: " + SAMPLED_HELP)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument(
        "--envs", default=None, metavar="A,B", help="paper: reference environments (default: all; '' for none)"
    )
    p.add_argument("--r2v", type=_count, default=None, help="paper: R2V test plans (default: 10)")
    p.add_argument("--seeds", type=_positive_int, default=None, help="paper: runs per environment (default: 3)")
    p.add_argument(
        "--jobs", type=_positive_int, default=None, help="paper: runs in parallel processes (default: one per CPU)"
    )
    p.add_argument("--out", type=_output_folder, default=None, help="paper: report folder (default: reports/paper)")
    p.add_argument(
        "--quick", action="store_true", help="paper: one run with every method (a smoke test, under 3 minutes)"
    )
    p.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="paper: run on the Dask cluster at this address"
    )
    p.set_defaults(run=cmd_benchmark)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    keep_freed_memory()
    try:
        code = args.run(args)
        sys.stdout.flush()  # a pipe's reader that stopped early fails this write, here and not at exit
        return code
    except InvalidInputError as err:
        print(f"f3dsg: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader stopped early (`f3dsg evaluate … | head`): nothing to report
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as err:
        print(f"f3dsg: error: {err.filename or ''}: {err.strerror or err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""Robot runs end to end: one run with every method and its files (``f3dsg simulate``, ``f3dsg demo``), and the
report over the test plans (``f3dsg report slam``): every reference environment on several plans, and R2V
test plans, ATE and map accuracy per method, rooms and walls of the final maps.
"""

from __future__ import annotations

import math
import statistics
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from f3dsg.datasets import PlanSource
from f3dsg.evaluate.result import Result, markdown_table
from f3dsg.evaluate.slam import RunMetrics, run_metrics
from f3dsg.files import write_text
from f3dsg.scene import json_ready, write_graph, write_json, write_scene
from f3dsg.slam.run import METHODS, MethodRun, Recording, RunSettings, record, run_methods
from f3dsg.slam.world import World

TABLE_METRICS = (
    ("ATE (cm)", "ate_rmse", 100.0),
    ("online ATE (cm)", "ate_online_rmse", 100.0),
    ("map RMSE (cm)", "map_rmse", 100.0),
    ("rooms IoU", "rooms_iou", 1.0),
    ("walls IoU", "walls_iou", 1.0),
    ("room centroid (cm)", "rooms_centroid_rmse", 100.0),
    ("wall centroid (cm)", "walls_centroid_rmse", 100.0),
    ("time (s)", "seconds", 1.0),
)
"""What the comparison table shows: a title, the key of ``RunMetrics.as_dict`` and its scale. The centroids are
the RMSE over the rooms and walls found as the plan has them (``evaluate.detection.centroid_errors``)."""
REPORT_METRICS = (
    *TABLE_METRICS[:-1],
    ("rooms in the 95 % ellipse of their factor", "rooms_in_95_ellipse", 1.0),
    ("walls in the 95 % ellipse of their factor", "walls_in_95_ellipse", 1.0),
    TABLE_METRICS[-1],
)
"""What ``report slam`` tabulates: the table's metrics and how often the true centroid lies inside the 95 % ellipse of
the factor's covariance (0.95 if the factor claims what it knows)."""


@dataclass(frozen=True)
class Simulation:
    """One robot run mapped by several methods, with each method's metrics."""

    recording: Recording
    runs: dict[str, MethodRun]
    metrics: dict[str, RunMetrics]

    def as_dict(self) -> dict:
        """``{"keyframes", "planes", "methods": {name: metrics}}``, ``planes`` being the map planes of the run."""
        planes = next((len(r.scene.planes) for r in self.runs.values() if r.scene.planes), 0)
        return {
            "keyframes": len(self.recording.trajectory.poses),
            "planes": planes,
            "path_length": self.recording.trajectory.length,
            "unreachable_rooms": list(self.recording.trajectory.unreachable),
            "methods": {name: m.as_dict() for name, m in self.metrics.items()},
        }


def checked_methods(methods) -> list[str]:
    """``methods`` in ``METHODS`` order (``"all"`` for every one); an unknown name is an error naming it."""
    from f3dsg.errors import InvalidInputError

    names = list(METHODS) if methods == "all" or methods == ["all"] else list(methods)
    unknown = [m for m in names if m not in METHODS]
    if unknown or not names:
        raise InvalidInputError(
            f"unknown method(s) {', '.join(map(repr, unknown)) or '(none given)'}; valid: {', '.join(METHODS)} or all"
        )
    return [m for m in METHODS if m in names]


def simulate(
    world: World, methods, seed: int = 0, settings: RunSettings = RunSettings(), progress: bool = False
) -> Simulation:
    """Record one run through ``world`` and map it with each of ``methods``."""
    methods = checked_methods(methods)
    recording = record(world, settings, seed, progress=progress)
    runs = run_methods(recording, methods, settings, progress=progress)
    return Simulation(recording, runs, {name: run_metrics(recording, run) for name, run in runs.items()})


def format_table(simulation: Simulation) -> str:
    """The comparison table of one run, a line per method."""
    widths = [len(title) + 2 for title, _, _ in TABLE_METRICS]
    lines = [f"{'method':14s}" + "".join(f"{title:>{w}s}" for (title, _, _), w in zip(TABLE_METRICS, widths))]
    for name, metrics in simulation.metrics.items():
        row = metrics.as_dict()
        cells = "".join(
            f"{'—':>{w}s}" if row[key] is None else f"{row[key] * scale:{w}.3f}"
            for (_, key, scale), w in zip(TABLE_METRICS, widths)
        )
        lines.append(f"{name:14s}{cells}")
    return "\n".join(lines)


def write_simulation(simulation: Simulation, out: Path) -> list[Path]:
    """Per method ``NAME/trajectory.tum`` (final), ``NAME/online.tum``, ``NAME/scene.json``, ``NAME/graph.json``
    and ``NAME/map.png``; ``ground_truth.tum``, ``metrics.json`` and ``ate.png`` beside them."""
    from evo.tools import file_interface

    from f3dsg.evaluate.slam import _evo_trajectory
    from f3dsg.plotting import plot_bars, plot_scene

    out = Path(out)
    recording = simulation.recording
    times, truth = recording.trajectory.times, recording.trajectory.poses
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "ground_truth.tum", out / "metrics.json", out / "ate.png"]
    file_interface.write_tum_trajectory_file(str(written[0]), _evo_trajectory(truth, times))
    write_json(json_ready(simulation.as_dict()), written[1])
    for name, run in simulation.runs.items():
        folder = out / name
        folder.mkdir(exist_ok=True)
        for file, poses in (("trajectory.tum", run.poses), ("online.tum", run.online)):
            file_interface.write_tum_trajectory_file(str(folder / file), _evo_trajectory(poses, times))
        write_scene(run.scene, folder / "scene.json")
        write_graph(run.graph, folder / "graph.json")
        metrics = simulation.metrics[name]
        title = f"{name}: ATE {100 * metrics.ate_rmse:.2f} cm" + (
            ""
            if metrics.rooms is None
            else f", rooms IoU {metrics.rooms['iou']:.3f}, walls IoU {metrics.walls['iou']:.3f}"
        )
        plot_scene(
            run.scene,
            folder / "map.png",
            graph=run.graph if run.concept_steps else None,
            floorplan=recording.world.plan,
            title=title,
            trajectories={"ground truth": truth, name: run.poses},
        )
        written += [folder / f for f in ("trajectory.tum", "online.tum", "scene.json", "graph.json", "map.png")]
    plot_bars(
        {
            "ATE": {n: 100 * m.ate_rmse for n, m in simulation.metrics.items()},
            "online ATE": {n: 100 * m.ate_online_rmse for n, m in simulation.metrics.items()},
        },
        written[2],
        "cm",
        f"trajectory error, {len(truth)} keyframes",
        log=True,
    )
    return written


def _run_source(job: tuple[PlanSource, int, tuple[str, ...], RunSettings]) -> dict:
    source, seed, methods, settings = job
    import torch

    torch.set_num_threads(1)
    simulation = simulate(World.of(source.floorplan()), methods, seed, settings)
    return {"set": source.set_name, "plan": source.name, "seed": seed, **simulation.as_dict()}


def run_report(
    sources: list[tuple[PlanSource, int]],
    methods,
    settings: RunSettings = RunSettings(),
    jobs: int = 1,
    progress: bool = True,
) -> list[dict]:
    """Every plan of ``sources`` simulated with ``methods``, on ``jobs`` processes; one dict per run."""
    from tqdm import tqdm

    methods = tuple(checked_methods(methods))
    work = [(source, seed, methods, settings) for source, seed in sources]
    if jobs <= 1:
        return [_run_source(job) for job in tqdm(work, desc="robot runs", unit="run", disable=not progress)]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(
            tqdm(pool.map(_run_source, work), total=len(work), desc="robot runs", unit="run", disable=not progress)
        )


def summarise(results: list[dict]) -> dict[str, dict[str, dict[str, float]]]:
    """Mean of each metric per set and method, and over all runs as ``all``; a run's metric that is ``None`` or
    undefined (nan: a map with no ground-truth wall and no wall found has no wall IoU) is left out."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for group in [*dict.fromkeys(r["set"] for r in results), "all"]:
        rows = [r for r in results if group in ("all", r["set"])]
        out[group] = {}
        for method in dict.fromkeys(m for r in rows for m in r["methods"]):
            values = {}
            for _, key, _ in REPORT_METRICS:
                found = [
                    r["methods"][method][key]
                    for r in rows
                    if method in r["methods"] and _defined(r["methods"][method][key])
                ]
                if found:
                    values[key] = statistics.fmean(found)
            out[group][method] = values
    return out


def _defined(value) -> bool:
    return value is not None and math.isfinite(value)


def write_slam_report(results: list[dict], command: str, out: str | Path) -> Path:
    """``REPORT.md``, ``metrics.json`` (every run) and ``ate.png`` (mean ATE per set and method) in ``out``."""
    from f3dsg.plotting import plot_bars

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(results)
    write_json(json_ready({"command": command, "summary": summary, "runs": results}), out / "metrics.json")
    plot_bars(
        {
            group: {m: 100 * v["ate_rmse"] for m, v in methods.items() if "ate_rmse" in v}
            for group, methods in summary.items()
            if group != "all"
        },
        out / "ate.png",
        "ATE (cm)",
        "ATE per reference environment and method (mean over runs)",
        log=True,
    )
    methods = list(dict.fromkeys(m for r in results for m in r["methods"]))
    lines = [
        "# Robot runs: trajectory, map, rooms and walls",
        "",
        f"Reproduce: `{command}`",
        "",
        f"{len(results)} runs ({sum(r['keyframes'] for r in results)} keyframes, "
        f"{sum(r['path_length'] for r in results) / 1000:.1f} km).",
        "",
    ]
    for title, key, scale in REPORT_METRICS:
        rows = (
            [group, *(f"{by[m][key] * scale:.3f}" if m in by and key in by[m] else "—" for m in methods)]
            for group, by in summary.items()
        )
        lines += [f"## {title}", "", *markdown_table(["set", *methods], rows), ""]
    for method in (m for m in methods if m not in ("odometry", "planes")):
        change = relative_change(summary, method, "planes")
        if change:
            lines.append(
                f"- ATE of `{method}` against `planes`: "
                + ", ".join(f"{g} {100 * v:+.1f} %" for g, v in change.items())
            )
    lines += ["", "![ATE per set](ate.png)", ""]
    write_text(out / "REPORT.md", "\n".join(lines))
    return out / "REPORT.md"


def relative_change(summary: dict, method: str, reference: str, key: str = "ate_rmse") -> dict[str, float]:
    """``method``'s mean ``key`` over ``reference``'s, minus one, per set (negative: lower)."""
    return {
        group: by_method[method][key] / by_method[reference][key] - 1.0
        for group, by_method in summary.items()
        if method in by_method
        and reference in by_method
        and by_method[reference].get(key)
        and math.isfinite(by_method[reference][key])
    }


SLAM_GRID = {"alpha": (1e-4, 1e-2, 1.0, 1e2), "classic_variance": (1e-4, 1e-3, 1e-2)}
"""What ``tune_slam`` tries: α of the learned covariance (the paper's 1e-4 to ours, 1, and beyond) and the
classic factor's variance per axis (m²) around the paper's 1e-3."""


SLAM_KNOBS = {"alpha": "learned", "classic_variance": "classic"}
"""Each knob of ``SLAM_GRID`` and the method that reads it."""


@dataclass(frozen=True)
class TunedRun:
    """ATE of one method on one validation run, at ``value`` of its ``knob`` (None for ``planes``)."""

    set_name: str
    method: str
    knob: str | None
    value: float | None
    ate_rmse: float


@dataclass(frozen=True)
class SlamTuning(Result):
    """``tune_slam``'s runs, the mean ATE at each value of each knob, and the chosen values."""

    runs: int
    planes_ate_rmse: float
    rows: tuple[TunedRun, ...]
    mean_ate: dict[str, dict[float, float]]
    best: dict[str, float]

    def __str__(self) -> str:
        lines = [f"{self.runs} validation runs; planes: ATE {100 * self.planes_ate_rmse:.4f} cm"]
        for knob, means in self.mean_ate.items():
            lines += [f"  {SLAM_KNOBS[knob]} {knob} {value:g}: ATE {100 * ate:.4f} cm" for value, ate in means.items()]
            lines.append(f"best {knob}: {self.best[knob]:g}")
        return "\n".join(lines)


def _tune_source(job: tuple[PlanSource, int, dict]) -> list[TunedRun]:
    from dataclasses import replace

    import torch

    from f3dsg.evaluate.slam import aligned
    from f3dsg.slam.run import Association, run_method

    torch.set_num_threads(1)
    source, seed, grid = job
    recording = record(World.of(source.floorplan()), seed=seed)
    truth, times = recording.trajectory.poses, recording.trajectory.times
    association = Association()
    planes = run_method(recording, "planes", association=association)
    rows = [TunedRun(source.set_name, "planes", None, None, aligned(truth, planes.poses, times)[2])]
    for knob, method in SLAM_KNOBS.items():
        for value in grid[knob]:
            run = run_method(recording, method, replace(RunSettings(), **{knob: value}), association=association)
            rows.append(TunedRun(source.set_name, method, knob, value, aligned(truth, run.poses, times)[2]))
    return rows


def tune_slam(
    sources: list[tuple[PlanSource, int]], grid: dict | None = None, jobs: int = 1, progress: bool = True
) -> SlamTuning:
    """Mean ATE of ``learned`` at each α and of ``classic`` at each classic variance over validation runs,
    beside ``planes``; the best value of each, ties going to the default."""
    from tqdm import tqdm

    from f3dsg.concepts.covariance import ALPHA, CLASSIC_VARIANCE

    grid = grid or SLAM_GRID
    work = [(source, seed, grid) for source, seed in sources]
    if jobs <= 1:
        rows = [
            r for job in tqdm(work, desc="validation runs", unit="run", disable=not progress) for r in _tune_source(job)
        ]
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            rows = [
                r
                for out in tqdm(
                    pool.map(_tune_source, work),
                    total=len(work),
                    desc="validation runs",
                    unit="run",
                    disable=not progress,
                )
                for r in out
            ]
    mean_ate, best = {}, {}
    for knob, default in (("alpha", ALPHA), ("classic_variance", CLASSIC_VARIANCE)):
        means = {v: statistics.fmean(r.ate_rmse for r in rows if r.knob == knob and r.value == v) for v in grid[knob]}
        mean_ate[knob] = means
        top = min(means.values())
        best[knob] = default if means.get(default, math.inf) <= top * (1 + 1e-6) else min(means, key=means.get)
    planes = statistics.fmean(r.ate_rmse for r in rows if r.method == "planes")
    return SlamTuning(len(sources), planes, tuple(rows), mean_ate, best)

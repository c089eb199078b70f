"""Benchmarks reported in the README (measured, never asserted by a test)."""

from __future__ import annotations

import dataclasses
import functools
import statistics
import time
from dataclasses import dataclass
from typing import Any, Callable

from tqdm import tqdm

from f3dsg.evaluate.result import Result


def _sampling(sampled: str | None):
    """Detection's settings with Sem-GAT sampling ``sampled`` layers (its default if None)."""
    from f3dsg.concepts import DetectionSettings

    return DetectionSettings() if sampled is None else DetectionSettings(sampled=sampled)


def _timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def _on_one_thread(benchmark: Callable[..., Any]) -> Callable[..., Any]:
    """``benchmark`` timed on one torch thread; the process gets its threads back afterwards."""

    @functools.wraps(benchmark)
    def on_one_thread(*args, **kwargs):
        import torch

        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            return benchmark(*args, **kwargs)
        finally:
            torch.set_num_threads(threads)

    return on_one_thread


def _dtype_name(model) -> str:
    return str(model.dtype).removeprefix("torch.")


@dataclass(frozen=True)
class FloorplanTiming(Result):
    """Median seconds to make one synthetic plan and its scene."""

    environment: str
    rooms: float
    planes: float
    repeat: int
    generate_s: float
    derive_s: float
    """Planes and ground truth from the plan."""
    corrupt_s: float
    generate_and_convert_s: float

    def __str__(self) -> str:
        return (
            f"{self.environment}, {self.rooms:.0f} rooms, {self.planes:.0f} planes (median of {self.repeat}): "
            f"generate {self.generate_s:.3f} s, derive planes + ground truth {self.derive_s:.3f} s, "
            f"generate + convert {self.generate_and_convert_s:.3f} s, corrupt {self.corrupt_s:.3f} s"
        )


def benchmark_floorplan(rooms: int = 200, repeat: int = 5, environment: str = "dense-office") -> FloorplanTiming:
    """Median seconds to generate a plan of ``rooms`` rooms and to derive its planes and ground truth."""
    from f3dsg.corruption import corrupt
    from f3dsg.floorplan import derive_scene
    from f3dsg.floorplan.synthetic import ENVIRONMENTS, generate_floorplan

    config = dataclasses.replace(ENVIRONMENTS[environment].config, rooms=rooms)
    times: dict[str, list[float]] = {"generate": [], "derive": [], "corrupt": []}
    sizes = []
    for seed in tqdm(range(repeat), desc=f"{environment}, {rooms} rooms", unit="plan"):
        plan, t_gen = _timed(lambda: generate_floorplan(environment, seed=seed, config=config))
        scene, t_der = _timed(lambda: derive_scene(plan))
        _, t_cor = _timed(lambda: corrupt(scene, ENVIRONMENTS[environment].corruption, seed=seed))
        times["generate"].append(t_gen)
        times["derive"].append(t_der)
        times["corrupt"].append(t_cor)
        sizes.append(scene.summary())
    median = {k: statistics.median(v) for k, v in times.items()}
    return FloorplanTiming(
        environment,
        statistics.median(s["rooms"] for s in sizes),
        statistics.median(s["planes"] for s in sizes),
        repeat,
        median["generate"],
        median["derive"],
        median["corrupt"],
        statistics.median(g + d for g, d in zip(times["generate"], times["derive"])),
    )


def scene_with_planes(planes: int, seed: int = 0):
    """A corrupted ``dense-office`` scene with about ``planes`` planes (for timing against graph order)."""
    from f3dsg.corruption import corrupt
    from f3dsg.floorplan import derive_scene
    from f3dsg.floorplan.synthetic import ENVIRONMENTS, generate_floorplan

    config = dataclasses.replace(ENVIRONMENTS["dense-office"].config, rooms=max(1, round(planes / 4.2)))
    return corrupt(derive_scene(generate_floorplan("dense-office", seed=seed, config=config)), "frontend", seed=seed)


@dataclass(frozen=True)
class SemGatTiming:
    """Median ms of Sem-GAT's MC forward on one graph: as shipped, as one forward of all passes, as a loop."""

    planes: int
    pairs: int
    forwards: int
    """Forwards the shipped passes are split into (``MC_BATCH_ROWS``)."""
    batched_ms: float
    one_forward_ms: float
    loop_ms: float
    speed_up: float
    """Loop over shipped."""
    one_forward_speed_up: float


@dataclass(frozen=True)
class SemGatBenchmark(Result):
    passes: int
    k: int
    dtype: str
    rows: tuple[SemGatTiming, ...]

    def __str__(self) -> str:
        return "\n".join(
            f"Sem-GAT ({self.dtype}), M = {self.passes}, {r.planes} planes at k = {self.k} ({r.pairs} pairs), "
            f"1 thread: batched {r.batched_ms:.1f} ms"
            + (
                f" in {r.forwards} forwards (one forward of all passes {r.one_forward_ms:.1f} ms, "
                f"{r.one_forward_speed_up:.1f}x the loop)"
                if r.forwards > 1
                else " in one forward"
            )
            + f", loop of {self.passes} passes {r.loop_ms:.1f} ms ({r.speed_up:.1f}x)"
            for r in self.rows
        )


@_on_one_thread
def benchmark_sem_gat(
    sizes=(100, 1000), passes: int | None = None, repeat: int = 30, model=None, k: int | None = None
) -> SemGatBenchmark:
    """Median ms of Sem-GAT's batched Monte-Carlo forward on one CPU thread, as shipped (passes split
    into batches of at most ``MC_BATCH_ROWS`` edge rows) and as one forward over all passes, against a
    loop of single passes, on proximity graphs of ``k`` neighbours per plane (default: detection's,
    ``DETECTION_K``) (``model``: the shipped one by default; pass a bfloat16 one to time that)."""
    from f3dsg.graph import DETECTION_K, build_proximity_graph
    from f3dsg.models.loading import load_sem_gat
    from f3dsg.models.mc_dropout import MC_PASSES
    from f3dsg.models.sem_gat import pass_batches

    k = DETECTION_K if k is None else k
    passes = MC_PASSES if passes is None else passes
    model = load_sem_gat() if model is None else model
    dtype = _dtype_name(model)
    rows = []
    for size in tqdm(sizes, desc="Sem-GAT", unit="size"):
        scene = scene_with_planes(size)
        graph = build_proximity_graph(scene, k=k)
        edges = graph.edge_index.shape[1]
        forwards = len(pass_batches(passes, edges))
        times: dict[str, list[float]] = {"batched": [], "one_forward": [], "loop": []}
        for r in range(repeat):
            times["batched"].append(_timed(lambda: model.monte_carlo_probabilities(graph, passes=passes, seed=r))[1])
            if forwards > 1:
                times["one_forward"].append(
                    _timed(
                        lambda: model.monte_carlo_probabilities(graph, passes=passes, seed=r, batch_rows=passes * edges)
                    )[1]
                )
            times["loop"].append(
                _timed(lambda: [model.monte_carlo_probabilities(graph, passes=1, seed=r + m) for m in range(passes)])[1]
            )
        median = {name: statistics.median(v) * 1e3 if v else None for name, v in times.items()}
        one = median["one_forward"] or median["batched"]
        rows.append(
            SemGatTiming(
                len(scene.planes),
                int(graph.pair_edges.shape[1]),
                forwards,
                median["batched"],
                one,
                median["loop"],
                median["loop"] / median["batched"],
                median["loop"] / one,
            )
        )
    return SemGatBenchmark(passes, k, dtype, tuple(rows))


DETECT_STAGES = ("graph", "sem-gat", "rooms + walls", "met-gnn", "tracking")


@dataclass(frozen=True)
class DetectTiming:
    """Median ms of each stage of one full detection (``DETECT_STAGES``) and of their sum, on one scene."""

    planes: int
    stages_ms: dict[str, float]
    total_ms: float


@dataclass(frozen=True)
class DetectBenchmark(Result):
    dtype: str
    sampled: str
    rows: tuple[DetectTiming, ...]

    def __str__(self) -> str:
        return "\n".join(
            f"detect (Sem-GAT {self.dtype}, {self.sampled} sampled), {r.planes:4d} planes, 1 thread: "
            f"total {r.total_ms:.1f} ms (" + ", ".join(f"{k} {v:.1f}" for k, v in r.stages_ms.items()) + ")"
            for r in self.rows
        )


@_on_one_thread
def benchmark_detect(
    sizes=(25, 50, 100, 200, 500, 1000),
    repeat: int = 15,
    out_png: str | None = None,
    model=None,
    sampled: str | None = None,
) -> DetectBenchmark:
    """Median ms per stage of one full detection (one thread) against the number of planes: proximity
    graph, Sem-GAT's MC passes (``model``, the shipped one by default, sampling ``sampled`` layers), rooms and
    walls, their Met-GNN centroids (MC passes), tracking (``sampled``: detection's default if None)."""
    from f3dsg.concepts.detector import concepts_from_classes, located
    from f3dsg.concepts.location import Locator
    from f3dsg.concepts.pairs import confident_classes
    from f3dsg.concepts.tracker import CommunityTracker
    from f3dsg.graph import build_proximity_graph
    from f3dsg.models.loading import load_sem_gat

    settings = _sampling(sampled)
    model, locator = load_sem_gat() if model is None else model, Locator(passes=settings.passes)
    rows = []
    for size in tqdm(sizes, desc="detect", unit="size"):
        scene = scene_with_planes(size)
        stages: dict[str, list[float]] = {name: [] for name in DETECT_STAGES}
        for r in range(repeat):
            graph, t_graph = _timed(lambda: build_proximity_graph(scene, k=settings.k))
            probabilities, t_model = _timed(
                lambda: model.monte_carlo_probabilities(graph, passes=settings.passes, seed=r, sampled=settings.sampled)
            )
            found, t_concepts = _timed(
                lambda: concepts_from_classes(
                    scene, confident_classes(probabilities, graph.pair_index, settings.tau_e), settings
                )
            )
            found, t_located = _timed(lambda: located(found, scene, locator, seed=r))
            rooms, walls = CommunityTracker(), CommunityTracker()
            rooms.update(found.rooms)  # a second step matches against live tracks, as online
            walls.update(found.walls)
            _, t_track = _timed(lambda: (rooms.update(found.rooms), walls.update(found.walls)))
            for name, t in zip(stages, (t_graph, t_model, t_concepts, t_located, t_track)):
                stages[name].append(t * 1e3)
        totals = [sum(v[i] for v in stages.values()) for i in range(repeat)]
        rows.append(
            DetectTiming(
                len(scene.planes), {k: statistics.median(v) for k, v in stages.items()}, statistics.median(totals)
            )
        )
    result = DetectBenchmark(_dtype_name(model), settings.sampled, tuple(rows))
    if out_png:
        _plot_stage_times(result.rows, out_png, title=f"detect, Sem-GAT in {result.dtype}")
    return result


def _plot_stage_times(rows: tuple[DetectTiming, ...], path, title: str) -> None:
    from matplotlib.figure import Figure

    from f3dsg.plotting import save_figure

    planes = [r.planes for r in rows]
    fig = Figure(figsize=(7, 4.5))
    ax = fig.subplots()
    for name in DETECT_STAGES:
        ax.plot(planes, [r.stages_ms[name] for r in rows], marker="o", label=name, linewidth=1.2)
    ax.plot(planes, [r.total_ms for r in rows], marker="o", label="total", linewidth=2.5)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("planes (graph order)")
    ax.set_ylabel("median time (ms), one CPU thread")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path)


ONLINE_MAPS = (100, 1000, 5000)
ONLINE_CHANGES = (1, 10, 100)
PRIMING_STEPS = 3
"""Steps on the unchanged map before the timed ones: the tracker has confirmed its nodes by then, as in a run."""


def edited_locally(scene, changed: int, rng) -> Any:
    """``scene`` after one keyframe's worth of change around a random spot: the ``changed`` planes nearest to a
    random plane moved along their normals (σ 2 cm, as the backend re-estimates them) and grown by up to 10 cm
    (as the front end extends them)."""
    import numpy as np

    from f3dsg.scene import Scene

    planes = list(scene.planes)
    centroids = np.array([p.centroid[:2] for p in planes])
    spot = centroids[rng.integers(len(planes))]
    for index in np.argsort(np.hypot(*(centroids - spot).T))[:changed]:
        plane = planes[index]
        shift = rng.normal(0.0, 0.02) * np.asarray(plane.normal[:2])
        planes[index] = dataclasses.replace(
            plane,
            centroid=(plane.centroid[0] + shift[0], plane.centroid[1] + shift[1], plane.centroid[2]),
            length=plane.length + rng.uniform(0.0, 0.1),
        )
    return Scene(tuple(planes))


@dataclass(frozen=True)
class OnlineStep:
    """Median seconds of one online step with ``changed`` planes changed on a map of ``map_planes``, and the mean:
    a step that pays a full garbage collection or a cold cache moves the mean, which a robot feels, not the median."""

    map_planes: int
    changed: int
    incremental_s: float
    full_s: float
    incremental_mean_s: float
    full_mean_s: float
    equal: bool
    """Whether the incremental and the full detector found the same rooms and walls at every step."""
    peak_memory_mb: float
    incremental_stages_s: dict[str, float]
    """Median seconds of each stage of the incremental steps (``concepts.detector.STAGES``)."""
    full_stages_s: dict[str, float]


@dataclass(frozen=True)
class OnlineBenchmark(Result):
    sampled: str
    steps: tuple[OnlineStep, ...]

    def __str__(self) -> str:
        return "\n".join(
            f"online step ({self.sampled} sampled), {s.map_planes:5d} planes, {s.changed:3d} changed, 1 thread: "
            f"incremental {1e3 * s.incremental_s:.1f} ms, full re-detect {1e3 * s.full_s:.1f} ms "
            f"({s.full_s / s.incremental_s:.1f}x; "
            f"means {1e3 * s.incremental_mean_s:.1f} and {1e3 * s.full_mean_s:.1f} ms)"
            f"{'' if s.equal else ', NOT the same concepts'}; "
            f"peak memory {s.peak_memory_mb:.0f} MB\n  stages (ms, incremental / full): "
            + ", ".join(
                f"{stage} {1e3 * t:.1f} / {1e3 * s.full_stages_s[stage]:.1f}"
                for stage, t in s.incremental_stages_s.items()
            )
            for s in self.steps
        )


@_on_one_thread
def benchmark_online(
    sizes=ONLINE_MAPS,
    changes=ONLINE_CHANGES,
    repeat: int = 5,
    seed: int = 0,
    out_png: str | None = None,
    model=None,
    sampled: str | None = None,
) -> OnlineBenchmark:
    """One online step (``ConceptDetector.update``) after ``c`` changed planes (``edited_locally``, each step's
    edit made on the step before's planes, so that a step changes ``c`` planes, as a keyframe does) on maps of
    ``n`` planes: the incremental detector against a full re-detect (``incremental=False``) fed the same plane
    sets in the same run, both on one thread and sampling Sem-GAT's ``sampled`` layers (detection's default if
    None); the median and the mean of ``repeat`` steps, whether every step found the same rooms and walls, and the
    process's peak memory after the incremental steps (before the full re-detects)."""
    import resource

    import numpy as np

    from f3dsg.concepts import ConceptDetector
    from f3dsg.concepts.location import Locator
    from f3dsg.models.loading import load_sem_gat

    settings = _sampling(sampled)
    model, locator, rng = load_sem_gat() if model is None else model, Locator(), np.random.default_rng(seed)
    steps = []
    for size in sizes:
        scene = scene_with_planes(size, seed)
        plan, edited = [], scene
        for c in (c for c in changes if c <= len(scene.planes)):
            for _ in range(repeat):
                edited = edited_locally(edited, c, rng)
                plan.append((c, edited))
        timings: dict[str, list[float]] = {"incremental": [], "full": []}
        stages: dict[str, list[dict]] = {"incremental": [], "full": []}
        graphs: dict[str, list] = {"incremental": [], "full": []}
        for name in timings:
            detector = ConceptDetector(model, settings, locator=locator, incremental=name == "incremental")
            for _ in range(PRIMING_STEPS):
                detector.update(scene)
            for _, edited in tqdm(plan, desc=f"{name}, {len(scene.planes)} planes", unit="step"):
                timings[name].append(_timed(lambda: detector.update(edited))[1])
                stages[name].append(detector.stage_seconds)
                graphs[name].append(_membership(detector.graph))
            if name == "incremental":
                peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        for c in dict.fromkeys(c for c, _ in plan):
            at = [k for k, (changed, _) in enumerate(plan) if changed == c]
            seconds = {name: [times[k] for k in at] for name, times in timings.items()}
            medians = {
                name: {stage: statistics.median(by[k][stage] for k in at) for stage in by[0]}
                for name, by in stages.items()
            }
            steps.append(
                OnlineStep(
                    len(scene.planes),
                    c,
                    statistics.median(seconds["incremental"]),
                    statistics.median(seconds["full"]),
                    statistics.fmean(seconds["incremental"]),
                    statistics.fmean(seconds["full"]),
                    all(graphs["incremental"][k] == graphs["full"][k] for k in at),
                    peak,
                    medians["incremental"],
                    medians["full"],
                )
            )
    if out_png:
        _plot_online_steps(steps, out_png)
    return OnlineBenchmark(settings.sampled, tuple(steps))


def _membership(graph) -> tuple:
    """A concept graph's rooms and walls as ids and planes (the numbers within them agree to float rounding)."""
    return tuple((c.id, c.planes) for c in graph.rooms), tuple((c.id, c.planes) for c in graph.walls)


def _plot_online_steps(steps: list[OnlineStep], path) -> None:
    from matplotlib.figure import Figure

    from f3dsg.plotting import save_figure

    fig = Figure(figsize=(7, 4.5))
    ax = fig.subplots()
    for c in sorted({s.changed for s in steps}):
        rows = [s for s in steps if s.changed == c]
        planes = [s.map_planes for s in rows]
        line = ax.plot(planes, [1e3 * s.incremental_s for s in rows], marker="o", label=f"incremental, {c} changed")
        ax.plot(
            planes,
            [1e3 * s.full_s for s in rows],
            marker="x",
            linestyle="--",
            color=line[0].get_color(),
            label=f"full re-detect, {c} changed",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("map planes")
    ax.set_ylabel("median time of one online step (ms), one CPU thread")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title("ConceptDetector.update: incremental against a full re-detect")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


@dataclass(frozen=True)
class FactorTiming:
    """Median µs of one factor's linearisation through GTSAM, and of its centroid model alone."""

    planes: int
    linearize_us: float
    model_us: float
    """Projection + centroid model + Jacobians, without GTSAM's call overhead."""


@dataclass(frozen=True)
class FactorBenchmark(Result):
    repeat: int
    factors: dict[str, FactorTiming]

    def __str__(self) -> str:
        return "\n".join(
            f"{name} ({r.planes} planes): linearize {r.linearize_us:.0f} µs median "
            f"(projection + centroid model and Jacobians alone {r.model_us:.0f} µs)"
            for name, r in self.factors.items()
        )


def benchmark_factor(planes: int = 8, repeat: int = 2000) -> FactorBenchmark:
    """Median µs of one factor linearisation (error and every Jacobian, through GTSAM's ``linearize``).

    An eight-plane room of the ``eight-plane`` environment: learned (Met-GNN) and classic room factors, and
    a learned wall factor; also the centroid model alone (error and Jacobians without GTSAM's call overhead).
    """
    import gtsam
    import numpy as np

    from f3dsg.factors import (
        CentroidFunction,
        PlaneExtents,
        centroid_factor,
        plane_key,
        plane_variable,
        project_extents,
    )
    from f3dsg.floorplan import derive_scene, generate_floorplan
    from f3dsg.models.loading import load_met_gnn

    scene = derive_scene(generate_floorplan("eight-plane", seed=0))
    room = next((r for r in scene.ground_truth.rooms if len(r.planes) == planes), None) or scene.ground_truth.rooms[0]
    wall = scene.ground_truth.walls[0]
    learned_room, learned_wall = CentroidFunction(load_met_gnn("room")), CentroidFunction(load_met_gnn("wall"))

    def median_us(fn) -> float:
        fn()  # warm up (numba loads its compiled kernel on the first call)
        return 1e6 * statistics.median(_timed(fn)[1] for _ in range(repeat))

    rows = {}
    for name, ids, function in (
        ("learned room", room.planes, learned_room),
        ("classic room", room.planes, CentroidFunction()),
        ("learned wall", wall.planes, learned_wall),
    ):
        members = [scene.plane(p) for p in ids]
        estimates, extents = [plane_variable(p) for p in members], PlaneExtents.of(members)
        values = gtsam.Values()
        values.insert(gtsam.symbol("r", 0), np.zeros(2))
        for p, estimate in zip(members, estimates):
            values.insert(plane_key(p.id), estimate)
        factor = centroid_factor(gtsam.symbol("r", 0), [plane_key(p.id) for p in members], extents, function, np.eye(2))

        def model_only():
            projection = project_extents(estimates, extents)
            return projection.pullback(*function(projection.centroids, projection.normals, extents.lengths)[1:])

        rows[name] = FactorTiming(len(ids), median_us(lambda: factor.linearize(values)), median_us(model_only))
    return FactorBenchmark(repeat, rows)


SLAM_PLANS = {"small": ("rect", 8), "floor": ("dense-office", 200)}
"""The robot-run benchmark's plans: (environment, rooms), about 40 and 1,000 planes."""


@dataclass(frozen=True)
class SlamMethodTiming:
    map_planes: int
    seconds: float
    """The method's whole run."""
    stages_ms: dict[str, float]
    """Median ms per keyframe of each backend stage (per concept step for ``concepts``)."""


@dataclass(frozen=True)
class SlamPlanTiming:
    """One plan's recording and each method's run on it."""

    environment: str
    rooms: int
    faces: int
    keyframes: int
    path_m: float
    record_s: float
    scan_and_extract_ms: float
    """Simulated scan + segment extraction per keyframe."""
    peak_memory_mb: float
    """The process's peak after this plan's runs."""
    methods: dict[str, SlamMethodTiming]


@dataclass(frozen=True)
class SlamBenchmark(Result):
    methods: tuple[str, ...]
    plans: dict[str, SlamPlanTiming]

    def __str__(self) -> str:
        lines = []
        for name, r in self.plans.items():
            lines.append(
                f"{name}: {r.environment}, {r.rooms} rooms, {r.faces} faces, {r.keyframes} keyframes "
                f"({r.path_m:.0f} m); scan + extraction {r.scan_and_extract_ms:.1f} ms per keyframe; "
                f"peak memory {r.peak_memory_mb:.0f} MB"
            )
            for method, m in r.methods.items():
                stages = ", ".join(f"{k} {v:.1f} ms" for k, v in m.stages_ms.items())
                lines.append(f"  {method}: {m.map_planes} map planes, {m.seconds:.1f} s in all; medians: {stages}")
        return "\n".join(lines)


@_on_one_thread
def benchmark_slam(
    methods=("planes", "learned"),
    seed: int = 0,
    out_png: str | None = None,
    plans: dict[str, tuple[str, int]] | None = None,
) -> SlamBenchmark:
    """A robot run with ``methods`` through a small plan (~40 planes) and a 200-room floor (~1,000 planes): the
    median of each stage per keyframe (the backend's iSAM2 update, association; the concept layer per step),
    the whole run's time and the process's peak memory after each plan."""
    import resource

    import numpy as np

    from f3dsg.floorplan.synthetic import ENVIRONMENTS, generate_floorplan
    from f3dsg.slam.run import record, run_methods
    from f3dsg.slam.world import World

    rows = {}
    for name, (environment, rooms) in (plans or SLAM_PLANS).items():
        config = dataclasses.replace(ENVIRONMENTS[environment].config, rooms=rooms)
        world = World.of(generate_floorplan(environment, seed=seed, config=config))
        recording, record_s = _timed(lambda: record(world, seed=seed, progress=True))
        runs = run_methods(recording, methods, progress=True)
        rows[name] = SlamPlanTiming(
            environment,
            len(world.truth.ground_truth.rooms),
            len(world.truth.planes),
            len(recording.scans),
            recording.trajectory.length,
            record_s,
            1e3 * record_s / len(recording.scans),
            resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            {
                m: SlamMethodTiming(
                    int(r.map_planes[-1]) if len(r.map_planes) else 0,
                    r.wall_seconds,
                    {stage: 1e3 * float(np.median(v)) for stage, v in r.seconds.items() if len(v)},
                )
                for m, r in runs.items()
            },
        )
        if out_png and name == list(plans or SLAM_PLANS)[-1]:
            _plot_backend_times(runs, out_png, f"{environment}, {rooms} rooms: iSAM2 update per keyframe")
    return SlamBenchmark(tuple(methods), rows)


def _plot_backend_times(runs, path, title: str) -> None:
    from matplotlib.figure import Figure

    from f3dsg.plotting import save_figure

    fig = Figure(figsize=(7, 4.5))
    ax = fig.subplots()
    for name, run in runs.items():
        if len(run.seconds.get("backend", ())):
            ax.plot(run.map_planes, 1e3 * run.seconds["backend"], ".", markersize=2, label=name, alpha=0.6)
    ax.set_xlabel("map planes")
    ax.set_ylabel("iSAM2 update per keyframe (ms), one thread")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path)

"""The paper's comparison (``f3dsg benchmark paper``): f3dsg's methods and the baselines on the same robot runs.

Every method maps the same recording with the same association (``slam.run``). Measured per run and method:
rooms and walls P / R / IoU of the final map planes (with rooms broken down by their number of planes), ATE, the
median seconds of each stage, and for ``learned`` the community variance of its online room tracker at each concept
step against an unstabilized tracker fed the same detections. Runs go to a local process pool, or to an existing
Dask cluster (``scheduler``).
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from f3dsg.concepts import CommunityTracker, ConceptDetector, DetectionSettings
from f3dsg.datasets import PlanSource, plan_sources
from f3dsg.errors import InvalidInputError, checked_count
from f3dsg.evaluate.detection import Counts, community_variance
from f3dsg.evaluate.replay import UNSTABILIZED, snapshot
from f3dsg.evaluate.result import Result, markdown_table
from f3dsg.evaluate.slam import run_metrics
from f3dsg.files import write_text
from f3dsg.floorplan.synthetic import ENVIRONMENTS
from f3dsg.plotting import plot_bars, save_figure
from f3dsg.scene import json_ready, write_json
from f3dsg.slam.run import Association, RunSettings, record, run_method
from f3dsg.slam.world import World

PAPER_METHODS = ("planes", "learned", "semantic-only", "classic", "sgraphs", "hydra", "sghsgnn")
"""The paper's table: planes only for reference, Ours, Ours-SF, Ours-CF, S-Graphs+, Hydra and SghsGnn."""
STAGES = ("extraction", "association", "backend", "concepts")
"""Stages timed per keyframe (``concepts``: per concept step)."""


@dataclass(frozen=True)
class PaperSuite:
    """Which robot runs: ``per_environment`` test plans of each of ``environments`` (each with its own run seed)
    and ``r2v`` R2V test plans."""

    environments: tuple[str, ...] = tuple(ENVIRONMENTS)
    per_environment: int = 3
    r2v: int = 10

    def __post_init__(self) -> None:
        unknown = [e for e in self.environments if e not in ENVIRONMENTS]
        if unknown:
            raise InvalidInputError(
                f"unknown environment(s) {', '.join(map(repr, unknown))}; valid: {', '.join(ENVIRONMENTS)}"
            )
        checked_count(self.per_environment, "seeds")
        checked_count(self.r2v, "r2v", least=0)
        if not self.environments and not self.r2v:
            raise InvalidInputError("nothing to run: no environment and no R2V plan")

    def sources(self) -> list[tuple[PlanSource, int]]:
        return plan_sources("test", self.per_environment, self.r2v, list(self.environments))


QUICK_SUITE = PaperSuite(environments=("rect",), per_environment=1, r2v=0)
"""``--quick``: one run, every method, for a smoke test."""


class VarianceProbe:
    """The learned method's online detector, with an unstabilized room tracker beside its own fed the same
    detections; each keeps its tracks at every concept step (``community_variance``)."""

    def __init__(self, detector: ConceptDetector) -> None:
        self.detector = detector
        self.raw = CommunityTracker(UNSTABILIZED)
        self.stabilized: list[dict] = []
        self.unstabilized: list[dict] = []

    @property
    def graph(self):
        return self.detector.graph

    def update(self, scene):
        diff = self.detector.update(scene)
        self.raw.update(self.detector.found.rooms)
        self.stabilized.append(snapshot(self.detector.room_tracks.nodes()))
        self.unstabilized.append(snapshot(self.raw.nodes()))
        return diff


@dataclass
class _Job:
    source: PlanSource
    seed: int
    methods: tuple[str, ...]
    settings: RunSettings = field(default_factory=RunSettings)


@dataclass(frozen=True)
class PaperRun(Result):
    """One robot run mapped by each method: its plan, keyframes and final map planes, each method's metrics (as
    ``RunMetrics.as_dict`` records, the rows of results.json), and the learned tracker's community variance,
    stabilized and not (None without ``learned``)."""

    set_name: str
    plan: str
    seed: int
    keyframes: int
    planes: int
    methods: dict[str, dict]
    community_variance: dict[str, float] | None = None


def paper_run(job: _Job) -> PaperRun:
    """One robot run mapped by each of the job's methods on the same recording and association."""
    import torch

    torch.set_num_threads(1)
    recording = record(World.of(job.source.floorplan()), job.settings, job.seed)
    association = Association()
    runs = {"planes": run_method(recording, "planes", job.settings, association=association)}
    probes: list[VarianceProbe] = []

    def probed() -> VarianceProbe:
        settings = job.settings
        probes.append(
            VarianceProbe(
                ConceptDetector(
                    settings=DetectionSettings(alpha=settings.alpha, epsilon=settings.epsilon, seed=job.seed)
                )
            )
        )
        return probes[-1]

    for method in job.methods:
        if method != "planes":
            factory = probed if method == "learned" else None
            runs[method] = run_method(
                recording, method, job.settings, association=association, detector_factory=factory
            )
    return PaperRun(
        job.source.set_name,
        job.source.name,
        job.seed,
        len(recording.trajectory.poses),
        len(runs["planes"].scene.planes),
        {m: run_metrics(recording, runs[m]).as_dict() for m in job.methods if m in runs},
        {
            "stabilized": community_variance(probes[0].stabilized),
            "unstabilized": community_variance(probes[0].unstabilized),
        }
        if probes
        else None,
    )


def run_paper_benchmark(
    suite: PaperSuite = PaperSuite(),
    methods=PAPER_METHODS,
    jobs: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
) -> list[PaperRun]:
    """Every run of ``suite`` with ``methods``: on ``jobs`` local processes, or on the Dask cluster at
    ``scheduler`` (``tcp://host:port``) when given."""
    from tqdm import tqdm

    unknown = [m for m in methods if m not in PAPER_METHODS]
    if unknown:
        raise InvalidInputError(f"unknown method(s) {', '.join(map(repr, unknown))}; valid: {', '.join(PAPER_METHODS)}")
    work = [_Job(source, seed, tuple(m for m in PAPER_METHODS if m in methods)) for source, seed in suite.sources()]
    bar = tqdm(total=len(work), desc="paper benchmark", unit="run", disable=not progress)
    if scheduler:
        rows = _on_cluster(work, scheduler, bar)
    elif jobs <= 1:
        rows = [_counted(paper_run(job), bar) for job in work]
    else:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=jobs) as pool:
            rows = [_counted(row, bar) for row in pool.map(paper_run, work)]
    bar.close()
    return rows


def _counted(run: PaperRun, bar) -> PaperRun:
    bar.update(1)
    return run


def _on_cluster(work: list[_Job], scheduler: str, bar) -> list[PaperRun]:
    """The runs on the Dask cluster at ``scheduler``, in the order of ``work``."""
    from dask.distributed import Client, as_completed

    try:
        client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError, ValueError) as err:
        raise InvalidInputError(f"cannot reach the Dask scheduler at {scheduler!r}: {err}") from None
    with client:
        futures = client.map(paper_run, work, pure=False)
        order = {f.key: k for k, f in enumerate(futures)}
        rows: list[PaperRun | None] = [None] * len(work)
        for future in as_completed(futures):
            rows[order[future.key]] = _counted(future.result(), bar)
    return rows


def pooled(rows: list[PaperRun], method: str, kind: str) -> Counts:
    """The plane counts of ``kind`` (``rooms`` or ``walls``) of one method summed over the runs ``rows``."""
    total = Counts()
    for row in rows:
        found = row.methods.get(method, {}).get(kind)
        if found:
            total.add(found["tp"], found["fp"], found["fn"])
    return total


def pooled_centroids(rows: list[PaperRun], method: str, kind: str) -> dict[str, float]:
    """``matched`` and ``rmse`` (m) of one method's ``kind`` centroids, pooled over the concepts that each run found as
    the plan has them (``evaluate.detection.centroid_errors``)."""
    found = [
        row.methods[method]["centroids"][kind]
        for row in rows
        if (row.methods.get(method) or {}).get("centroids") and row.methods[method]["centroids"][kind]["matched"]
    ]
    matched = sum(f["matched"] for f in found)
    squared = sum(f["matched"] * f["rmse"] ** 2 for f in found)
    return {"matched": matched, "rmse": math.sqrt(squared / matched) if matched else math.nan}


def by_room_size(rows: list[PaperRun], method: str, largest: int = 14) -> dict[int, float]:
    """Room IoU of one method by the ground-truth room's number of planes (up to ``largest``), pooled."""
    sizes: dict[int, Counts] = {}
    for row in rows:
        for size, c in (row.methods.get(method, {}).get("rooms") or {}).get("by_planes", {}).items():
            if int(size) <= largest:
                sizes.setdefault(int(size), Counts()).add(c["tp"], c["fp"], c["fn"])
    return {k: sizes[k].iou for k in sorted(sizes)}


def _groups(rows: list[PaperRun]) -> dict[str, list[PaperRun]]:
    groups: dict[str, list[PaperRun]] = {}
    for row in rows:
        groups.setdefault(row.set_name, []).append(row)
    return {**groups, "pooled": rows}


def _mean(values) -> float:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.fmean(values) if values else math.nan


def summary(rows: list[PaperRun]) -> dict:
    """Per set and pooled: each method's rooms and walls P / R / IoU, their centroids' RMSE and mean ATE; per method
    the median seconds of each stage; per set the learned tracker's mean community variance, stabilized and not."""
    methods = list(dict.fromkeys(m for r in rows for m in r.methods))
    out: dict = {"sets": {}, "stages": {}}
    for group, members in _groups(rows).items():
        out["sets"][group] = {
            "runs": len(members),
            "methods": {
                m: {
                    **(
                        {}
                        if m == "planes"
                        else {
                            **{kind: pooled(members, m, kind).as_dict() for kind in ("rooms", "walls")},
                            "centroids": {kind: pooled_centroids(members, m, kind) for kind in ("rooms", "walls")},
                        }
                    ),
                    "ate_rmse": _mean(r.methods[m]["ate_rmse"] for r in members if m in r.methods),
                }
                for m in methods
            },
            "community_variance": {
                k: _mean((r.community_variance or {}).get(k) for r in members) for k in ("stabilized", "unstabilized")
            },
        }
    for m in methods:
        out["stages"][m] = {
            stage: _mean([r.methods[m]["median_seconds"].get(stage) for r in rows if m in r.methods])
            for stage in STAGES
        }
    return out


def _cell(counts: dict) -> str:
    return " / ".join(
        "—" if not math.isfinite(counts[k]) else f"{100 * counts[k]:.1f}" for k in ("precision", "recall", "iou")
    )


def _centroid_cell(centroids: dict) -> str:
    return "—" if not centroids["matched"] else f"{100 * centroids['rmse']:.1f} ({centroids['matched']})"


def _set_table(title: str, methods: list[str], sets: dict, cell) -> list[str]:
    """A report section: a row per set, a column per method, ``cell(method, the set's methods)`` in each."""
    rows = ([group, *(cell(m, entry["methods"]) for m in methods)] for group, entry in sets.items())
    return [f"## {title}", "", *markdown_table(["set", *methods], rows), ""]


def write_paper_benchmark(rows: list[PaperRun], command: str, out: str | Path) -> Path:
    """``REPORT.md``, ``results.json`` and the plots ``rooms_by_planes.png``, ``ate.png``, ``stage_times.png``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = summary(rows)
    runs = [{"set": r.set_name, **{k: v for k, v in r.as_dict().items() if k != "set_name"}} for r in rows]
    write_json(json_ready({"command": command, "summary": table, "runs": runs}), out / "results.json")
    methods = [m for m in PAPER_METHODS if any(m in r.methods for r in rows)]
    concept_methods = [m for m in methods if m != "planes"]
    sets = table["sets"]
    lines = [
        "# The paper's comparison on f3dsg's robot runs",
        "",
        f"Reproduce: `{command}`",
        "",
        f"{len(rows)} runs, {sum(r.keyframes for r in rows)} keyframes; every method maps the same scans with the "
        "same odometry and plane association. Rooms and walls: plane-level precision / recall / IoU (%) of the final "
        "map's concepts against the ground truth through the faces, pooled over the runs of a set.",
        "",
    ]
    for kind in ("rooms", "walls"):
        lines += _set_table(
            f"{kind.capitalize()} P / R / IoU (%)", concept_methods, sets, lambda m, e, kind=kind: _cell(e[m][kind])
        )
    for kind in ("rooms", "walls"):
        lines += _set_table(
            f"{kind.capitalize()}' centroid RMSE (cm) over the {kind} found as the plan has them (how many)",
            concept_methods,
            sets,
            lambda m, e, kind=kind: _centroid_cell(e[m]["centroids"][kind]),
        )
    lines += _set_table("ATE (cm, mean over runs)", methods, sets, lambda m, e: f"{100 * e[m]['ate_rmse']:.3f}")
    lines += [
        "## Community variance of the online room tracker (`learned`)",
        "",
        "Plane memberships added plus removed per concept step, with f3dsg's stabilization and with the same tracker "
        "unstabilized (no confirmation, memory or smoothing), on the same detections.",
        "",
        *markdown_table(
            ["set", "stabilized", "unstabilized"],
            (
                [group, f"{v['stabilized']:.3f}", f"{v['unstabilized']:.3f}"]
                for group, v in ((g, e["community_variance"]) for g, e in sets.items())
            ),
        ),
    ]
    lines += ["", "## Median time per stage (ms; per keyframe, concepts per concept step)", ""]
    lines += markdown_table(
        ["method", *STAGES],
        (
            [m, *("—" if not math.isfinite(v := table["stages"][m][stage]) else f"{1000 * v:.1f}" for stage in STAGES)]
            for m in methods
        ),
    )
    lines += [
        "",
        "![room IoU by planes](rooms_by_planes.png)",
        "",
        "![ATE per set](ate.png)",
        "",
        "![concept step and iSAM2 update against map size](stage_times.png)",
        "",
    ]
    _plot_by_planes(rows, concept_methods, out / "rooms_by_planes.png")
    plot_bars(
        {g: {m: 100 * e["methods"][m]["ate_rmse"] for m in methods} for g, e in sets.items()},
        out / "ate.png",
        "ATE (cm)",
        "ATE per set and method (mean over runs)",
    )
    _plot_stage_times(rows, methods, out / "stage_times.png")
    write_text(out / "REPORT.md", "\n".join(lines))
    return out / "REPORT.md"


def _plot_by_planes(rows: list[PaperRun], methods: list[str], path: Path) -> None:
    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    for m in methods:
        sizes = by_room_size(rows, m)
        ax.plot(list(sizes), list(sizes.values()), marker="o", label=m)
    ax.set_xlabel("planes of the ground-truth room (final map)")
    ax.set_ylabel("room plane-IoU (pooled)")
    ax.set_ylim(0, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def _plot_stage_times(rows: list[PaperRun], methods: list[str], path: Path) -> None:
    """Median concept step and iSAM2 update of each run against its final map size, per method."""
    fig = Figure(figsize=(12, 4.5))
    for ax, stage, title in zip(fig.subplots(1, 2), ("concepts", "backend"), ("concept step", "iSAM2 update")):
        for k, m in enumerate(methods):
            points = np.array(
                [
                    (r.planes, 1000 * r.methods[m]["median_seconds"][stage])
                    for r in rows
                    if m in r.methods and stage in r.methods[m]["median_seconds"]
                ]
            ).reshape(-1, 2)
            if len(points):
                ax.scatter(points[:, 0], points[:, 1], s=14, color=f"C{k}", label=m)
        ax.set_xlabel("map planes at the end of the run")
        ax.set_ylabel(f"median {title} (ms)")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)

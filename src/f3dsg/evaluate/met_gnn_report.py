"""The Met-GNN training report: centroid RMSE against geometric centroids, and calibration of σ.

Errors are 2-D distances to the docs/method.md §2 centroid; RMSE is over the communities of a group (a source,
i.e. a reference environment or R2V, or a room shape). The geometric baselines: the mean of the plane
centroids (the classic factor's), the length-weighted mean, and the area centroid of the convex hull of
the planes' end points. Calibration per axis: the share of ``|ρ_x − c_x| ≤ kσ_x`` (and y), 68.3 % and
95.4 % for k = 1, 2 if σ is right; and of the ellipses: the share of true centroids inside the 68 %,
95 % and 99 % ellipse of the per-axis variances (χ² with 2 degrees of freedom).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from f3dsg.baselines.sgraphs import room_centres
from f3dsg.convex_hull import hull_centroids
from f3dsg.datasets import CommunitySet
from f3dsg.evaluate.detection import rmse
from f3dsg.evaluate.result import Result, markdown_table
from f3dsg.files import write_text
from f3dsg.geometry import ellipse_radius_squared
from f3dsg.models.mc_dropout import MC_PASSES
from f3dsg.plotting import save_figure
from f3dsg.scene import json_ready, write_json


@dataclass(frozen=True)
class CommunityErrors:
    """Per community, error vectors ``(B, 2)`` (m) of each centroid against the true one, and the learned σ²."""

    learned: np.ndarray
    classic: np.ndarray
    """The mean of the plane centroids."""
    weighted: np.ndarray
    """The length-weighted mean of the plane midpoints."""
    hull: np.ndarray
    """The area centroid of the convex hull of the planes' end points."""
    sgraphs: np.ndarray
    """S-Graphs' midpoint formula, for an X pair and a Y pair (NaN for other communities)."""
    variance: np.ndarray

    def at(self, index: np.ndarray) -> CommunityErrors:
        return CommunityErrors(*(getattr(self, name)[index] for name in self.__dataclass_fields__))


def _community_errors(model, sets: CommunitySet, passes: int = MC_PASSES) -> CommunityErrors:
    mean, variance = model.predict(sets.centroids, sets.normals, sets.lengths, sets.batch, len(sets), passes)

    def weighted_mean(weights: np.ndarray) -> np.ndarray:
        total = np.bincount(sets.batch, weights, len(sets))[:, None]
        return (
            np.stack([np.bincount(sets.batch, weights * sets.centroids[:, k], len(sets)) for k in range(2)], 1) / total
        )

    return CommunityErrors(
        mean.numpy() - sets.targets,
        weighted_mean(np.ones(len(sets.batch))) - sets.targets,
        weighted_mean(sets.lengths) - sets.targets,
        hull_centroids(sets.centroids, sets.normals, sets.lengths, sets.batch, len(sets)) - sets.targets,
        room_centres(sets.centroids, sets.normals, sets.batch, len(sets)) - sets.targets,
        variance.numpy(),
    )


ELLIPSES = {share: ellipse_radius_squared(share) for share in (0.68, 0.95, 0.99)}
"""χ² quantiles with 2 degrees of freedom: a centroid lies in the p ellipse when Σ e_i²/σ_i² ≤ the quantile."""


@dataclass(frozen=True)
class CentroidSummary:
    """One group's centroid RMSE (m) per centroid, the learned one's ratios to the geometric ones, and the
    calibration of its σ (shares of errors within 1σ and 2σ per axis, and inside the 68 / 95 / 99 % ellipses)."""

    count: int
    rmse: float
    classic_rmse: float
    weighted_rmse: float
    hull_rmse: float
    ratio: float
    """Learned over mean of planes."""
    hull_ratio: float
    within_1sigma: float
    within_2sigma: float
    ellipse_68: float
    ellipse_95: float
    ellipse_99: float
    median_sigma: float
    four_plane_count: int
    """Communities of an X pair and a Y pair, where S-Graphs' midpoint formula applies."""
    four_plane_sgraphs_rmse: float
    four_plane_rmse: float
    """The learned RMSE on those."""

    @classmethod
    def of(cls, errors: CommunityErrors) -> CentroidSummary:
        z = np.abs(errors.learned) / np.sqrt(np.maximum(errors.variance, 1e-12))
        learned_rmse, classic_rmse, hull_rmse = rmse(errors.learned), rmse(errors.classic), rmse(errors.hull)
        squared = np.sum(z**2, axis=1)
        four = np.isfinite(errors.sgraphs).all(axis=1)
        return cls(
            int(len(errors.learned)),
            learned_rmse,
            classic_rmse,
            rmse(errors.weighted),
            hull_rmse,
            learned_rmse / classic_rmse if classic_rmse > 0 else math.nan,
            learned_rmse / hull_rmse if hull_rmse > 0 else math.nan,
            float(np.mean(z <= 1.0)),
            float(np.mean(z <= 2.0)),
            *(float(np.mean(squared <= q)) for q in ELLIPSES.values()),
            float(np.median(np.sqrt(errors.variance))),
            int(four.sum()),
            rmse(errors.sgraphs[four]),
            rmse(errors.learned[four]),
        )


@dataclass(frozen=True)
class CentroidMetrics(Result):
    """A Met-GNN's centroid errors on a community set: over all, by source and by room shape."""

    all: CentroidSummary
    source: dict[str, CentroidSummary]
    shape: dict[str, CentroidSummary]
    errors: CommunityErrors = field(repr=False)
    """The raw errors, for the plots (not in ``as_dict``)."""

    def as_dict(self) -> dict:
        return {name: value for name, value in Result.as_dict(replace(self, errors=None)).items() if name != "errors"}

    def __str__(self) -> str:
        return "\n".join(
            f"{name:14s} RMSE {r.rmse:.3f} m (mean of planes {r.classic_rmse:.3f} m)  within 1σ {r.within_1sigma:.2f}"
            for name, r in self.source.items()
        )


def centroid_metrics(model, sets: CommunitySet, passes: int = MC_PASSES) -> CentroidMetrics:
    """``model``'s centroids on ``sets`` against the geometric ones, over all, by source and by shape."""
    errors = _community_errors(model, sets, passes)
    groups: dict[str, dict[str, list[int]]] = {"source": {}, "shape": {}}
    for i, (source, shape) in enumerate(zip(sets.sources, sets.shapes)):
        groups["source"].setdefault(source, []).append(i)
        groups["shape"].setdefault(shape, []).append(i)
    by = {
        name: {group: CentroidSummary.of(errors.at(np.array(idx))) for group, idx in sorted(found.items())}
        for name, found in groups.items()
    }
    return CentroidMetrics(CentroidSummary.of(errors), by["source"], by["shape"], errors)


def _table(rows: dict[str, CentroidSummary]) -> list[str]:
    header = [
        "group",
        "count",
        "learned RMSE (m)",
        "mean-of-planes RMSE (m)",
        "ratio",
        "length-weighted RMSE (m)",
        "convex-hull RMSE (m)",
        "ratio to hull",
        "X + Y pairs: count, S-Graphs / learned RMSE (m)",
        "within 1σ / 2σ",
        "in 68 / 95 / 99 % ellipse",
        "median σ (m)",
    ]
    return markdown_table(header, (_summary_row(name, r) for name, r in rows.items()))


def _summary_row(name: str, r: CentroidSummary) -> list[str]:
    four = (
        f"{r.four_plane_count}: {r.four_plane_sgraphs_rmse:.3f} / {r.four_plane_rmse:.3f}"
        if r.four_plane_count
        else "–"
    )
    return [
        name,
        f"{r.count}",
        f"{r.rmse:.3f}",
        f"{r.classic_rmse:.3f}",
        f"{r.ratio:.2f}",
        f"{r.weighted_rmse:.3f}",
        f"{r.hull_rmse:.3f}",
        f"{r.hull_ratio:.2f}",
        four,
        f"{r.within_1sigma:.2f} / {r.within_2sigma:.2f}",
        f"{r.ellipse_68:.2f} / {r.ellipse_95:.2f} / {r.ellipse_99:.2f}",
        f"{r.median_sigma:.3f}",
    ]


def _plot_curves(histories: dict[str, dict[str, Any]], path: Path) -> None:
    fig = Figure(figsize=(11, 4))
    for ax, (kind, history) in zip(fig.subplots(1, len(histories)), histories.items()):
        epochs = np.arange(1, len(history["train_rmse"]) + 1)
        ax.plot(epochs, history["train_rmse"], label="train (with faults, turned)")
        ax.plot(epochs, history["val_rmse"], label="validation")
        ax.axvline(history["best_epoch"] + 1, color="0.5", linestyle=":", label="selected")
        ax.set_xlabel("epoch")
        ax.set_ylabel("centroid RMSE (m)")
        ax.set_title(f"Met-GNN {kind}")
        ax.legend()
    fig.tight_layout()
    save_figure(fig, path)


def _plot_by_shape(results: dict[str, CentroidMetrics], path: Path) -> None:
    fig = Figure(figsize=(11, 4.5))
    ax_rmse, ax_cal = fig.subplots(1, 2)
    shapes = results["room"].shape
    x = np.arange(len(shapes))
    ax_rmse.bar(x - 0.2, [r.classic_rmse for r in shapes.values()], 0.4, label="mean of planes")
    ax_rmse.bar(x + 0.2, [r.rmse for r in shapes.values()], 0.4, label="Met-GNN")
    ax_rmse.set_xticks(x, list(shapes), rotation=20, ha="right")
    ax_rmse.set_ylabel("room centroid RMSE (m)")
    ax_rmse.legend()
    k = np.linspace(0, 3, 61)
    gaussian = [math.erf(v / math.sqrt(2)) for v in k]
    ax_cal.plot(k, gaussian, color="0.4", linestyle="--", label="calibrated (normal)")
    for kind, result in results.items():
        e = result.errors
        z = (np.abs(e.learned) / np.sqrt(np.maximum(e.variance, 1e-12))).ravel()
        ax_cal.plot(k, [np.mean(z <= v) for v in k], label=f"{kind}s")
    ax_cal.set_xlabel("k (errors within kσ, per axis)")
    ax_cal.set_ylabel("share of test errors")
    ax_cal.legend()
    fig.tight_layout()
    save_figure(fig, path)


def write_met_gnn_report(
    results: dict[str, CentroidMetrics],
    faulted: CentroidMetrics,
    histories: dict[str, dict[str, Any]],
    settings: dict[str, Any],
    command: str,
    folder: str | Path,
) -> Path:
    """REPORT.md, metrics.json, curves.png and by_shape.png in ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _plot_curves(histories, folder / "curves.png")
    _plot_by_shape(results, folder / "by_shape.png")
    metrics = {kind: r.as_dict() for kind, r in results.items()} | {"room_with_faults": faulted.as_dict()}
    write_json(json_ready({"metrics": metrics, "histories": histories, "settings": settings}), folder / "metrics.json")
    lines = [
        "# Met-GNN training report",
        "",
        f"Reproduce: `{command}`. Test communities: the ground-truth rooms and walls of the test split (fresh",
        "synthetic seeds under each environment's corruption profile, and the R2V test split), as the front end",
        "sees them. Learned: MC mean of the Met-GNN; mean of planes: the classic factor's centroid (ratio =",
        "learned / mean of planes); length-weighted: plane midpoints weighted by length; convex hull: area",
        "centroid of the hull of the planes' end points (ratio to hull = learned / hull), the Met-GNN's",
        "reference point; S-Graphs: its midpoint formula on the communities of an X pair and a Y pair of facing",
        "planes. σ is the calibrated MC standard deviation (scale fitted on the validation split so that the",
        "95 % ellipse holds 95 %); coverage per axis, and of the 68, 95 and 99 % ellipses of the variances.",
        "",
    ]
    for kind, history in histories.items():
        lines.append(
            f"- {kind}: {history['train_sets']} training / {history['val_sets']} validation {kind}s, best epoch "
            f"{history['best_epoch'] + 1}, validation RMSE {history['best_val_rmse']:.3f} m, variance scale "
            f"{history['variance_scale']:.2f}, {history['total_seconds']:.0f} s"
        )
    for kind, result in results.items():
        lines += ["", f"## {kind.capitalize()}s by source", ""] + _table({"all": result.all, **result.source})
        if kind == "room":
            lines += ["", "## Rooms by shape", ""] + _table(result.shape)
    lines += ["", "## Rooms with one detection fault each (a plane missing or a stray plane added)", ""]
    lines += _table({"all": faulted.all, **faulted.source})
    lines += ["", "![curves](curves.png)", "", "![by shape](by_shape.png)", ""]
    path = folder / "REPORT.md"
    write_text(path, "\n".join(lines))
    return path

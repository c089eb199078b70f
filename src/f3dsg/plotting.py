"""Top-down pictures of scenes and concept graphs."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse, PathPatch
from matplotlib.path import Path as MplPath
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.polygon import orient

from f3dsg.files import write_atomically
from f3dsg.floorplan.model import Floorplan
from f3dsg.scene import ConceptGraph, Scene

NORMAL_TICK = 0.25
"""Length (m) of the tick drawn along each plane's normal."""
ELLIPSE_SIGMAS = 2.0
"""Covariance ellipses are drawn at this many standard deviations."""
STOREY_COLUMNS = 4
"""Storey panels to a row: a tall building's picture stays a page, not a strip (41 storeys made one 35,000 px
wide); with more storeys than this the panels shrink from 10 to 6 inches."""


def save_figure(fig: Figure, path, **options) -> Path:
    """Write ``fig`` at ``path`` (its folder made first), 110 dpi, whole or not at all."""
    return write_atomically(path, lambda p: fig.savefig(p, dpi=110, **options))


def _fill(ax, geometry, **style) -> None:
    polygons = geometry.geoms if isinstance(geometry, MultiPolygon) else [geometry]
    for poly in polygons:
        if not isinstance(poly, Polygon) or poly.is_empty:
            continue
        poly = orient(poly, sign=1.0)  # holes wind the other way, so the non-zero fill leaves them empty
        rings = [np.asarray(poly.exterior.coords)] + [np.asarray(r.coords) for r in poly.interiors]
        codes, verts = [], []
        for ring in rings:
            codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(ring) - 2) + [MplPath.CLOSEPOLY]
            verts += ring.tolist()
        ax.add_patch(PathPatch(MplPath(verts, codes), **style))


def covariance_ellipse(center, covariance, sigmas: float = ELLIPSE_SIGMAS, **style) -> Ellipse:
    """An ellipse patch for a 2×2 covariance at ``sigmas`` standard deviations."""
    values, vectors = np.linalg.eigh(np.asarray(covariance, dtype=float))
    values = np.clip(values, 0.0, None)
    angle = np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1]))
    width, height = 2 * sigmas * np.sqrt(values[1]), 2 * sigmas * np.sqrt(values[0])
    return Ellipse(center, width, height, angle=angle, **style)


def plot_scene(
    scene: Scene,
    path: str | Path,
    graph: ConceptGraph | None = None,
    floorplan: Floorplan | None = None,
    title: str | None = None,
    trajectories: dict[str, np.ndarray] | None = None,
) -> Path:
    """Draw planes coloured by room, normals as ticks, walls as links, centroids and covariance ellipses; a building
    one panel per storey (``Scene.storeys``), from the lowest, ``STOREY_COLUMNS`` to a row.

    Rooms and walls come from ``graph`` when given (detections, with the true room centroids as crosses where the
    scene has ground truth), else from the scene's ground truth; ``trajectories`` are keyframe positions ``(K, 2+)``
    by name, drawn as lines (the first one dashed).
    """
    if graph is not None:
        rooms = [(r.id, r.planes, r.centroid, r.covariance) for r in graph.rooms]
        walls = [(w.planes, w.centroid, w.covariance) for w in graph.walls]
    elif scene.ground_truth is not None:
        rooms = [(r.id, r.planes, r.centroid, None) for r in scene.ground_truth.rooms]
        walls = [(w.planes, w.centroid, None) for w in scene.ground_truth.walls]
    else:
        rooms, walls = [], []
    truth = []
    if graph is not None and scene.ground_truth is not None:
        truth = [(r.planes, r.centroid) for r in scene.ground_truth.rooms]
    source = "detected" if graph is not None else "ground truth"
    storeys = scene.storeys()
    storey_of = {p.id: k for k, storey in enumerate(storeys) for p in storey.planes}

    def on_storey(k: int, concepts: list, planes_at: int) -> list:  # drawn with the storey of their first plane
        return [c for c in concepts if storey_of.get(next(iter(c[planes_at]), None), 0) == k]

    columns = min(len(storeys), STOREY_COLUMNS)
    rows = math.ceil(len(storeys) / columns)
    side = 10.0 if len(storeys) <= STOREY_COLUMNS else 6.0
    fig = Figure(figsize=(side * columns, side * rows))
    panels = fig.subplots(rows, columns, squeeze=False).ravel()
    for ax in panels[len(storeys) :]:
        ax.set_axis_off()
    for k, (ax, storey) in enumerate(zip(panels, storeys)):
        rooms_here, walls_here = on_storey(k, rooms, 1), on_storey(k, walls, 0)
        truth_here = [centroid for _, centroid in on_storey(k, truth, 0)]
        _draw_scene(ax, storey, rooms_here, walls_here, truth_here, floorplan, trajectories)
        default = f"{len(storey.planes)} planes, {len(rooms_here)} rooms, {len(walls_here)} walls ({source})"
        ax.set_title((title or default) + (f", storey {k + 1} of {len(storeys)}" if len(storeys) > 1 else ""))
    return save_figure(fig, path, bbox_inches="tight")


def _draw_scene(ax, scene: Scene, rooms: list, walls: list, truth: list, floorplan, trajectories) -> None:
    """``plot_scene``'s drawing on one axes: the planes of ``scene``, its ``rooms`` ``(id, planes, centroid,
    covariance)`` and ``walls`` ``(planes, centroid, covariance)``, the true room centroids ``truth``."""
    if floorplan is not None:
        _fill(ax, floorplan.walls_union(), facecolor="0.82", edgecolor="0.6", linewidth=0.4, zorder=0)
        for opening in floorplan.openings:
            _fill(ax, opening.region, facecolor="#f6c28b", edgecolor="none", alpha=0.8, zorder=1)

    colours = matplotlib.colormaps["tab20"]
    room_colour = {}
    for k, (rid, members, _, _) in enumerate(rooms):
        for pid in members:
            room_colour.setdefault(pid, colours(k % 20))
    planes = {p.id: p for p in scene.planes}
    for p in scene.planes:
        seg = p.segment
        colour = room_colour.get(p.id, "black")
        ax.plot(seg[:, 0], seg[:, 1], color=colour, linewidth=2.2, solid_capstyle="butt", zorder=3)
        mid, n = np.asarray(p.centroid[:2]), p.normal_2d
        tick = np.stack([mid, mid + NORMAL_TICK * n])
        ax.plot(tick[:, 0], tick[:, 1], color=colour, linewidth=1.0, zorder=3)

    for members, centroid, covariance in walls:
        ends = [np.asarray(planes[pid].centroid[:2]) for pid in members if pid in planes]
        for end in ends:
            ax.plot([end[0], centroid[0]], [end[1], centroid[1]], color="0.35", linewidth=0.7, linestyle=":", zorder=2)
        ax.plot(*centroid, marker="s", markersize=3, color="0.25", zorder=4)
        if covariance is not None:
            ax.add_patch(
                covariance_ellipse(centroid, covariance, fill=False, edgecolor="0.25", linewidth=0.6, zorder=4)
            )

    for k, (rid, members, centroid, covariance) in enumerate(rooms):
        colour = colours(k % 20)
        ax.plot(
            *centroid, marker="*", markersize=11, color=colour, markeredgecolor="black", markeredgewidth=0.5, zorder=5
        )
        if covariance is not None:
            ax.add_patch(
                covariance_ellipse(centroid, covariance, fill=False, edgecolor=colour, linewidth=1.2, zorder=5)
            )

    if truth:
        xy = np.array(truth).reshape(-1, 2)
        ax.plot(*xy.T, linestyle="none", marker="+", markersize=9, color="black", label="true room centroid", zorder=6)

    for k, (name, positions) in enumerate((trajectories or {}).items()):
        positions = np.asarray(positions)
        ax.plot(
            positions[:, 0],
            positions[:, 1],
            linestyle="--" if k == 0 else "-",
            linewidth=0.9 if k == 0 else 0.7,
            color="0.2" if k == 0 else matplotlib.colormaps["Set1"](k - 1),
            label=name,
            zorder=6,
        )
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=8)

    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.autoscale_view()


def plot_bars(values: dict[str, dict[str, float]], path, ylabel: str, title: str, log: bool = False) -> Path:
    """Grouped bars: one group per outer key, one bar per inner key (e.g. ATE per method and environment);
    ``log`` for values that span decades (dead reckoning beside SLAM)."""
    groups = list(values)
    names = list(dict.fromkeys(name for group in values.values() for name in group))
    fig = Figure(figsize=(min(16.0, max(6.0, 0.4 * len(groups) * max(1, len(names)))), 4.5))
    ax = fig.subplots()
    width = 0.8 / max(1, len(names))
    for k, name in enumerate(names):
        heights = [values[g].get(name, np.nan) for g in groups]
        ax.bar(
            np.arange(len(groups)) + (k - (len(names) - 1) / 2) * width,
            heights,
            width,
            label=name,
            color=matplotlib.colormaps["tab10"](k % 10),
        )
    ax.set_xticks(
        np.arange(len(groups)),
        groups,
        rotation=20 if len(groups) > 3 else 0,
        ha="right" if len(groups) > 3 else "center",
    )
    ax.set_ylabel(ylabel)
    if log:
        ax.set_yscale("log")
    ax.set_title(title)
    ax.grid(True, axis="y", which="both", linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8)
    return save_figure(fig, path, bbox_inches="tight")

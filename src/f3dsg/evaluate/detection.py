"""Detection metrics of docs/method.md §12: plane-level precision / recall / IoU, and community variance.

Each predicted entity (a set of plane ids) is paired one-to-one with the ground-truth entity sharing
the most planes (Hungarian assignment on the shared counts; a pair sharing nothing is no match).
TP = shared planes, FP = predicted-only planes, FN = ground-truth-only planes, summed over the scene;
an unmatched ground-truth entity counts all its planes as FN, an unmatched prediction all as FP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from f3dsg.evaluate.result import Result
from f3dsg.geometry import ellipse_radius_squared


@dataclass
class Counts:
    tp: int = 0
    fp: int = 0
    fn: int = 0

    def add(self, tp: int, fp: int, fn: int) -> None:
        self.tp += tp
        self.fp += fp
        self.fn += fn

    # with nothing to count a ratio is undefined (nan), not perfect: an empty ground truth recalls nothing
    @property
    def precision(self) -> float:
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else math.nan

    @property
    def recall(self) -> float:
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else math.nan

    @property
    def iou(self) -> float:
        total = self.tp + self.fp + self.fn
        return self.tp / total if total else math.nan

    def as_dict(self) -> dict[str, float]:
        return {
            "tp": self.tp,
            "fp": self.fp,
            "fn": self.fn,
            "precision": self.precision,
            "recall": self.recall,
            "iou": self.iou,
        }


@dataclass
class EntityMetrics:
    """Totals, and the same counts broken down by the ground-truth entity's number of planes. An unmatched
    prediction's planes count as false positives in the totals only (no ground-truth entity gives them a
    size), so the buckets' precision can exceed the total's and their counts need not add up to it."""

    total: Counts = field(default_factory=Counts)
    by_size: dict[int, Counts] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {**self.total.as_dict(), "by_planes": {str(k): v.as_dict() for k, v in sorted(self.by_size.items())}}

    def add(self, other: "EntityMetrics") -> None:
        """Count ``other``'s entities too (several draws of one test set pooled)."""
        self.total.add(other.total.tp, other.total.fp, other.total.fn)
        for size, counts in other.by_size.items():
            self.by_size.setdefault(size, Counts()).add(counts.tp, counts.fp, counts.fn)


def match_entities(predicted: Sequence[frozenset], truth: Sequence[frozenset]) -> list[tuple[int, int]]:
    """One-to-one ``(predicted index, truth index)`` pairs maximising the shared planes (none sharing zero)."""
    if not predicted or not truth:
        return []
    shared = np.array([[len(p & t) for t in truth] for p in predicted])
    rows, cols = linear_sum_assignment(shared, maximize=True)
    return [(int(r), int(c)) for r, c in zip(rows, cols) if shared[r, c] > 0]


def entity_metrics(
    predicted: Iterable[Iterable[int]], truth: Iterable[Iterable[int]], into: EntityMetrics | None = None
) -> EntityMetrics:
    """Plane-level counts of predicted against ground-truth entities (added to ``into`` when given)."""
    predicted = [frozenset(p) for p in predicted]
    truth = [frozenset(t) for t in truth]
    out = into if into is not None else EntityMetrics()
    matched_p, matched_t = set(), set()
    for i, j in match_entities(predicted, truth):
        tp = len(predicted[i] & truth[j])
        fp, fn = len(predicted[i]) - tp, len(truth[j]) - tp
        out.total.add(tp, fp, fn)
        out.by_size.setdefault(len(truth[j]), Counts()).add(tp, fp, fn)
        matched_p.add(i)
        matched_t.add(j)
    for j, t in enumerate(truth):
        if j not in matched_t:
            out.total.add(0, 0, len(t))
            out.by_size.setdefault(len(t), Counts()).add(0, 0, len(t))
    for i, p in enumerate(predicted):
        if i not in matched_p:
            out.total.add(0, len(p), 0)
    return out


def community_variance(snapshots: Sequence[Mapping[int, Iterable[int]]]) -> float:
    """Mean plane memberships added plus removed per time step, over all tracks (``{track id: planes}``)."""
    if len(snapshots) < 2:
        return 0.0
    changes = []
    for before, after in zip(snapshots[:-1], snapshots[1:]):
        ids = set(before) | set(after)
        changes.append(sum(len(set(before.get(k, ())) ^ set(after.get(k, ()))) for k in ids))
    return float(np.mean(changes))


def _check_against_ground_truth(scene, graph) -> None:
    from f3dsg.errors import InvalidInputError

    if scene.ground_truth is None:
        raise InvalidInputError("the scene has no ground truth to evaluate against")
    graph.check_planes(scene)


def evaluate_graph(scene, graph, rooms: EntityMetrics | None = None, walls: EntityMetrics | None = None) -> dict:
    """Room and wall metrics of a concept graph against the scene's ground truth (accumulating when given)."""
    _check_against_ground_truth(scene, graph)
    rooms = entity_metrics([r.planes for r in graph.rooms], [r.planes for r in scene.ground_truth.rooms], rooms)
    walls = entity_metrics([w.planes for w in graph.walls], [w.planes for w in scene.ground_truth.walls], walls)
    return {"rooms": rooms, "walls": walls}


def format_metrics(metrics: dict) -> str:
    """A small text table of room and wall metrics, with rooms broken down by their number of planes."""
    lines = [f"{'':8s} {'precision':>9s} {'recall':>7s} {'IoU':>7s}"]
    for name in ("rooms", "walls"):
        c = metrics[name].total
        lines.append(f"{name:8s} {_ratio(c.precision):>9s} {_ratio(c.recall):>7s} {_ratio(c.iou):>7s}")
    for size, c in sorted(metrics["rooms"].by_size.items()):
        lines.append(
            f"  rooms of {size:2d} planes: precision {_ratio(c.precision)} recall {_ratio(c.recall)} "
            f"IoU {_ratio(c.iou)}"
        )
    if any("n/a" in line for line in lines):
        lines.append("n/a: nothing to count (no ground truth to recall, or nothing detected to be precise about)")
    return "\n".join(lines)


def _ratio(value: float) -> str:
    return "n/a" if math.isnan(value) else f"{value:.3f}"


def rmse(errors: np.ndarray) -> float:
    """Root mean square of the lengths of 2-D errors ``(K, 2)``; nan for none."""
    errors = np.asarray(errors).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(errors**2, axis=1)))) if len(errors) else float("nan")


SINGULAR_FLOOR = 1e-12
"""Variance (m²) added to a concept's covariance before its ellipse is tested, so that a singular one (a file may
hold zeros) still has an inverse: its ellipse is then a micrometre across."""


@dataclass(frozen=True)
class CentroidError:
    """RMSE (m) over ``matched`` concepts of their centroids and of two geometric ones from the same planes: the
    mean of the plane centroids (the classic factor's) and the area centroid of the convex hull of the planes' end
    points; and the share of the true centroids inside the 95 % ellipse of each concept's covariance (what its
    factor claims: 0.95 if the covariance is right)."""

    matched: int
    rmse: float
    mean_of_planes_rmse: float
    hull_rmse: float
    in_95_ellipse: float


@dataclass(frozen=True)
class CentroidErrors(Result):
    rooms: CentroidError
    walls: CentroidError

    def __str__(self) -> str:
        return "\n".join(
            f"{name}: {e.matched} matched, centroid RMSE {e.rmse:.3f} m (mean of planes {e.mean_of_planes_rmse:.3f} m, "
            f"convex hull {e.hull_rmse:.3f} m), {_ratio(e.in_95_ellipse)} inside their 95 % ellipse"
            for name, e in (("rooms", self.rooms), ("walls", self.walls))
        )


def centroid_errors(scene, graph, min_iou: float = 0.8, to_plan=None) -> CentroidErrors:
    """RMSE (m) of the centroids of detected rooms and walls against their matched ground-truth centroids,
    beside the RMSE of the geometric centroids of each detected concept's planes (``CentroidError``).

    Only matches whose plane sets agree (IoU ≥ ``min_iou``) count: half a corridor has its own centroid,
    far from the whole corridor's, and would measure the detector rather than the centroid model. ``to_plan``:
    ``(rotation (2, 2), translation (2,))`` that carries the scene's frame onto the ground truth's (a robot's map
    onto its plan, by the ATE alignment); none: the same frame."""
    from f3dsg.concepts.tracker import iou
    from f3dsg.convex_hull import hull_centroids

    _check_against_ground_truth(scene, graph)
    rotation, translation = (np.eye(2), np.zeros(2)) if to_plan is None else (np.asarray(a, float) for a in to_plan)
    planes = {p.id: p for p in scene.planes}
    out = {}
    for name, found, truth in (
        ("rooms", graph.rooms, scene.ground_truth.rooms),
        ("walls", graph.walls, scene.ground_truth.walls),
    ):
        pairs = [
            (i, j)
            for i, j in match_entities([frozenset(c.planes) for c in found], [frozenset(t.planes) for t in truth])
            if iou(frozenset(found[i].planes), frozenset(truth[j].planes)) >= min_iou
        ]
        members = [[planes[p] for p in found[i].planes] for i, _ in pairs]
        batch = np.repeat(np.arange(len(members)), [len(m) for m in members])
        centroids = np.array([p.centroid[:2] for m in members for p in m]).reshape(-1, 2) @ rotation.T + translation
        normals = np.array([p.normal[:2] for m in members for p in m]).reshape(-1, 2) @ rotation.T
        lengths = np.array([p.length for m in members for p in m], dtype=float)
        classic = np.zeros((len(pairs), 2))
        np.add.at(classic, batch, centroids)
        classic /= np.maximum(np.bincount(batch, minlength=len(pairs)), 1)[:, None]
        detected = np.array([found[i].centroid for i, _ in pairs]).reshape(-1, 2) @ rotation.T + translation
        target = np.array([truth[j].centroid for _, j in pairs]).reshape(-1, 2)
        hull = hull_centroids(centroids, normals, lengths, batch, len(pairs))
        covariances = rotation @ np.array([found[i].covariance for i, _ in pairs]).reshape(-1, 2, 2) @ rotation.T
        covariances += SINGULAR_FLOOR * np.eye(2)  # a zero covariance holds its own centroid only
        error = detected - target
        squared = np.einsum("ki,ki->k", error, np.linalg.solve(covariances, error[:, :, None])[:, :, 0])
        inside = float(np.mean(squared <= ellipse_radius_squared(0.95))) if len(pairs) else float("nan")
        out[name] = CentroidError(len(pairs), rmse(error), rmse(classic - target), rmse(hull - target), inside)
    return CentroidErrors(**out)

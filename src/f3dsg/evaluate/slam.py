"""Metrics of a robot run (docs/method.md §12): trajectory error, map accuracy, rooms and walls, time per stage.

* ATE: RMSE of the keyframe positions after Umeyama SE(3) alignment without scale (``evo``), of the final
  estimate and of the online one (each keyframe as estimated when it was added: causal, as S-Graphs reports).
* RPE: RMSE of the translation error over pairs of keyframes 1 m of path apart (``evo``, per metre).
* Map: the scan points placed by the final estimate, the ATE alignment applied, against the wall surfaces of
  the plan: RMSE of their distances, the share within 5 and 10 cm, and completeness (the share of points
  sampled every ``FACE_SAMPLING`` m on the ground-truth faces that have a scan point within 10 cm).
* Rooms and walls: plane-level P / R / IoU of the final concept graph against the ground truth of the final
  map planes (``slam.truth``), and the RMSE of their centroids, carried onto the plan by the ATE alignment,
  against the plan's, and the share of them inside the 95 % ellipse of their factor's covariance
  (``evaluate.detection.centroid_errors``: the concepts found as the plan has them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy.spatial import cKDTree

from f3dsg.evaluate.detection import CentroidErrors, centroid_errors, evaluate_graph
from f3dsg.slam.run import MethodRun, Recording

FACE_SAMPLING = 0.05
MAP_TOLERANCES = (0.05, 0.10)
POINT_STRIDE = 4
"""Every how many beams a scan point enters the map metrics (720 beams: 180 points per scan)."""


def _evo_trajectory(poses: np.ndarray, times: np.ndarray):
    from evo.core.trajectory import PoseTrajectory3D

    half = 0.5 * poses[:, 2]
    quaternions = np.stack([np.cos(half), np.zeros_like(half), np.zeros_like(half), np.sin(half)], axis=1)
    positions = np.stack([poses[:, 0], poses[:, 1], np.zeros(len(poses))], axis=1)
    return PoseTrajectory3D(
        positions_xyz=positions, orientations_quat_wxyz=quaternions, timestamps=np.asarray(times, dtype=float)
    )


def aligned(truth: np.ndarray, estimate: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Umeyama SE(3) alignment (no scale) of ``estimate (K, 3)`` onto ``truth (K, 3)``: rotation ``(3, 3)``,
    translation ``(3,)`` and the ATE RMSE (m) after it (0 alignment for fewer than 3 keyframes)."""
    from evo.core import metrics

    reference, moved = _evo_trajectory(truth, times), _evo_trajectory(estimate, times)
    rotation, translation = np.eye(3), np.zeros(3)
    if len(truth) >= 3 and np.ptp(truth[:, :2], axis=0).min() > 1e-6:
        rotation, translation, _ = moved.align(reference, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((reference, moved))
    return rotation, translation, float(ape.get_statistic(metrics.StatisticsType.rmse))


def rpe_per_metre(truth: np.ndarray, estimate: np.ndarray, times: np.ndarray) -> float:
    """RMSE (m) of the relative translation error over 1 m of path; nan on a path shorter than that."""
    from evo.core import metrics
    from evo.core.metrics import Unit

    reference, moved = _evo_trajectory(truth, times), _evo_trajectory(estimate, times)
    rpe = metrics.RPE(metrics.PoseRelation.translation_part, delta=1.0, delta_unit=Unit.meters, all_pairs=False)
    try:
        rpe.process_data((reference, moved))
    except metrics.MetricsException:
        return float("nan")
    return float(rpe.get_statistic(metrics.StatisticsType.rmse))


@dataclass(frozen=True)
class MapAccuracy:
    rmse: float
    within: dict[float, float]
    completeness: float


def map_accuracy(recording: Recording, poses: np.ndarray, rotation: np.ndarray, translation: np.ndarray) -> MapAccuracy:
    """Scan points placed by ``poses (K, 3)`` and moved by the ATE alignment, against the plan's surfaces."""
    points = []
    for pose, scan in zip(poses, recording.scans):
        local = scan.points()[::POINT_STRIDE]
        c, s = np.cos(pose[2]), np.sin(pose[2])
        points.append(local @ np.array([[c, s], [-s, c]]) + pose[:2])
    points = np.concatenate(points) if points else np.zeros((0, 2))
    points = points @ rotation[:2, :2].T + translation[:2]
    if not len(points):
        return MapAccuracy(float("nan"), {t: float("nan") for t in MAP_TOLERANCES}, 0.0)
    surfaces = shapely.linestrings(recording.world.surfaces)
    _, distance = shapely.STRtree(surfaces).query_nearest(
        shapely.points(points), return_distance=True, all_matches=False
    )
    samples = []
    for plane in recording.world.truth.planes:
        a, b = plane.segment
        count = max(2, int(np.ceil(np.linalg.norm(b - a) / FACE_SAMPLING)) + 1)
        samples.append(a + np.linspace(0.0, 1.0, count)[:, None] * (b - a))
    samples = np.concatenate(samples)
    gaps, _ = cKDTree(points).query(samples, distance_upper_bound=MAP_TOLERANCES[-1])
    return MapAccuracy(
        float(np.sqrt(np.mean(distance**2))),
        {t: float(np.mean(distance <= t)) for t in MAP_TOLERANCES},
        float(np.mean(np.isfinite(gaps))),
    )


@dataclass(frozen=True)
class RunMetrics:
    """One method's numbers on one run; rooms and walls are None for a method without a concept layer."""

    ate_rmse: float
    ate_online_rmse: float
    rpe_per_metre: float
    map: MapAccuracy
    rooms: dict | None
    walls: dict | None
    centroids: CentroidErrors | None
    seconds: dict[str, float]
    """Median seconds per keyframe of each stage (segment extraction, association, the iSAM2 update; per concept
    step for ``concepts``), and ``total``, the method's whole run."""

    def as_dict(self) -> dict:
        return {
            "ate_rmse": self.ate_rmse,
            "ate_online_rmse": self.ate_online_rmse,
            "rpe_per_metre": self.rpe_per_metre,
            "map_rmse": self.map.rmse,
            "map_within_5cm": self.map.within[0.05],
            "map_within_10cm": self.map.within[0.10],
            "map_completeness_10cm": self.map.completeness,
            "rooms_iou": None if self.rooms is None else self.rooms["iou"],
            "walls_iou": None if self.walls is None else self.walls["iou"],
            "rooms_centroid_rmse": None if self.centroids is None else self.centroids.rooms.rmse,
            "walls_centroid_rmse": None if self.centroids is None else self.centroids.walls.rmse,
            "rooms_in_95_ellipse": None if self.centroids is None else self.centroids.rooms.in_95_ellipse,
            "walls_in_95_ellipse": None if self.centroids is None else self.centroids.walls.in_95_ellipse,
            "rooms": self.rooms,
            "walls": self.walls,
            "centroids": None if self.centroids is None else self.centroids.as_dict(),
            "seconds": self.seconds["total"],
            "median_seconds": {k: v for k, v in self.seconds.items() if k != "total"},
        }


def run_metrics(recording: Recording, run: MethodRun) -> RunMetrics:
    """The metrics of one method's run."""
    truth, times = recording.trajectory.poses, recording.trajectory.times
    rotation, translation, ate = aligned(truth, run.poses, times)
    _, _, online = aligned(truth, run.online, times)
    concepts = run.concept_steps > 0
    metrics = evaluate_graph(run.scene, run.graph) if concepts else None
    stages = {
        name: float(np.median(values))
        for name, values in {"extraction": recording.extraction_seconds, **run.seconds}.items()
        if len(values)
    }
    return RunMetrics(
        ate,
        online,
        rpe_per_metre(truth, run.poses, times),
        map_accuracy(recording, run.poses, rotation, translation),
        metrics["rooms"].as_dict() if concepts else None,
        metrics["walls"].as_dict() if concepts else None,
        centroid_errors(run.scene, run.graph, to_plan=(rotation[:2, :2], translation[:2])) if concepts else None,
        {**stages, "total": run.wall_seconds},
    )

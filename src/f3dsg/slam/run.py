"""One robot run through a floor plan, and the methods that map it from the same data.

``record`` drives the robot once: route, keyframes, a scan and its segments at each keyframe, odometry
between them. ``run_method`` then maps that recording with one method; ``run_methods`` runs several on it,
all with the same scans, odometry and association (the ``planes`` run decides which map plane each
segment is and when planes merge; the others replay those decisions, so they differ only in their factors):

* ``odometry``: the measured motions chained, no map;
* ``planes``: keyframes and planes in iSAM2;
* ``learned`` (the paper's Ours), ``semantic-only`` (Ours-SF), ``classic`` (Ours-CF): planes plus the rooms and
  walls of the online ``ConceptDetector``, run every ``detect_every`` keyframes and at the end on the current
  map planes, as factors of that mode; its ``ConceptDiff`` adds, replaces and removes them, so the live
  concept factors always equal the concept graph;
* ``sgraphs``, ``hydra``, ``sghsgnn``: planes plus the baselines' rooms and walls, re-detected at each concept
  step, with their own factors (``slam.baseline_layer``);
* ``oracle``: planes plus the ground-truth rooms and walls of the map (``truth.TrueConcepts``) with the classic
  factor, the ceiling of what rooms and walls can give, not a method.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import gtsam
import numpy as np

from f3dsg.baselines.free_space import OccupancyGrid
from f3dsg.concepts import ConceptDetector, DetectionSettings
from f3dsg.concepts.covariance import ALPHA, CLASSIC_VARIANCE, EPSILON
from f3dsg.errors import InvalidInputError, checked_count, checked_numbers, checked_seed
from f3dsg.factors import ConceptFactors, plane_key, room_key, wall_key
from f3dsg.geometry import segment_endpoints
from f3dsg.scene import ConceptGraph, Plane, Scene
from f3dsg.slam import BASELINE_METHODS, FREE_SPACE_METHODS, METHODS
from f3dsg.slam.backend import Backend, BackendSettings, odometry_factor, plane_factor, pose_key, start_prior
from f3dsg.slam.baseline_layer import BaselineConcepts, BaselineFactors
from f3dsg.slam.extraction import ExtractionSettings, Segment, extract_segments
from f3dsg.slam.frontend import FrontEndSettings, MapPlanes, PlaneMap, associate, converged_pairs
from f3dsg.slam.lidar import LidarSettings, Scan, scan
from f3dsg.slam.odometry import OdometrySettings, measure_odometry, pose3
from f3dsg.slam.trajectory import Trajectory, TrajectorySettings, plan_trajectory
from f3dsg.slam.truth import TrueConcepts, map_truth
from f3dsg.slam.world import World

CONCEPT_MODES = {"learned": "learned", "semantic-only": "semantic-only", "classic": "classic", "oracle": "classic"}
"""The factor mode of each method with a concept layer."""


@dataclass(frozen=True)
class RunSettings:
    """Every setting of a robot run: the route, the sensors, the front end, the backend and the concept layer."""

    trajectory: TrajectorySettings = field(default_factory=TrajectorySettings)
    lidar: LidarSettings = field(default_factory=LidarSettings)
    odometry: OdometrySettings = field(default_factory=OdometrySettings)
    extraction: ExtractionSettings = field(default_factory=ExtractionSettings)
    frontend: FrontEndSettings = field(default_factory=FrontEndSettings)
    backend: BackendSettings = field(default_factory=BackendSettings)
    detect_every: int = 5
    """Keyframes between two runs of the concept layer (it also runs at the last keyframe)."""
    alpha: float = ALPHA
    """α of the learned covariance ``α·σ²/max(q, ε)``."""
    epsilon: float = EPSILON
    classic_variance: float = CLASSIC_VARIANCE
    """Variance (m²) per axis of the classic factor."""
    report_tolerance: float = 0.01
    """A map plane is handed to the concept layer anew only once either end of its segment has moved more than
    this (m) since it was last handed on; below, the concept layer is given the version it saw before. Every
    backend update moves every plane estimate by a hair, and the incremental detector redoes what a moved plane
    reaches; a centimetre is well within the front-end noise that the detector was trained on. 0: every change."""
    refresh_ratio: float = 1.5
    """An updated concept whose planes are the same keeps its factor unless a variance of its covariance has
    changed by more than this factor: each step's Monte-Carlo passes move every learned covariance a little,
    and replacing hundreds of N-ary factors per step for that would dominate the run on a large map."""

    def __post_init__(self) -> None:
        checked_count(self.detect_every, "detect_every")
        checked_numbers(self, ("alpha", "epsilon", "classic_variance"))
        checked_numbers(self, ("refresh_ratio",), least=1.0, strict=False)
        checked_numbers(self, ("report_tolerance",), strict=False)


@dataclass(frozen=True)
class Recording:
    """What the robot sensed on one run: the same for every method. ``motions`` and ``motion_sigmas (K−1, 6)``
    are the measured odometry and its σ, ``segments`` the extracted segments of each scan."""

    world: World
    trajectory: Trajectory
    motions: list[gtsam.Pose3]
    motion_sigmas: np.ndarray
    scans: list[Scan]
    segments: list[list[Segment]]
    seed: int
    extraction_seconds: np.ndarray


def record(world: World, settings: RunSettings = RunSettings(), seed: int = 0, progress=None) -> Recording:
    """Drive the robot through ``world``: the same world, settings and seed give the same recording."""
    seed = checked_seed(seed)
    trajectory = plan_trajectory(world, settings.trajectory)
    rng = np.random.default_rng(seed)
    motions = measure_odometry(trajectory.poses, settings.odometry, rng)
    sigmas = np.array(
        [settings.odometry.sigmas(np.array([m.x(), m.y(), m.rotation().yaw()])) for m in motions]
    ).reshape(-1, 6)
    scans, segments, seconds = [], [], []
    for pose in _progress(trajectory.poses, progress, "scanning"):
        scans.append(scan(world, pose, settings.lidar, rng))
        start = time.perf_counter()
        segments.append(
            extract_segments(scans[-1].ranges, scans[-1].bearings, settings.lidar.range_noise, settings.extraction)
        )
        seconds.append(time.perf_counter() - start)
    return Recording(world, trajectory, motions, sigmas, scans, segments, seed, np.array(seconds))


def _progress(items, progress, description: str):
    if not progress:
        return items
    from tqdm import tqdm

    return tqdm(items, desc=description, unit="keyframe", leave=False)


@dataclass
class Association:
    """The reference front end's decisions: the map plane id of each segment at each keyframe, the plane
    merges ``(into, other)`` made at each concept step, and the planes whose segments stop measuring then: they
    merge by lying on a longer plane (``frontend.converged_pairs``)."""

    planes: list[list[int]] = field(default_factory=list)
    merges: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    lying: dict[int, list[int]] = field(default_factory=dict)


@dataclass(frozen=True)
class MethodRun:
    """One method's map of a recording: final and online (causal) keyframe estimates ``(K, 3)`` (x, y, yaw),
    the final map planes with the ground truth through their faces, the final concept graph, and the
    seconds each stage took (per keyframe, or per concept step for ``concepts``)."""

    method: str
    poses: np.ndarray
    online: np.ndarray
    scene: Scene
    graph: ConceptGraph
    seconds: dict[str, np.ndarray]
    concept_steps: int = 0
    wall_seconds: float = 0.0
    map_planes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """Planes in the map after each keyframe."""


@dataclass(frozen=True)
class Factored:
    """What a live concept factor was made from: the concept's planes and variances then (``Mapper._stale`` compares
    the concept's current ones with them), and the factor's own covariance."""

    planes: tuple[int, ...]
    variances: np.ndarray
    covariance: np.ndarray


def run_methods(
    recording: Recording, methods, settings: RunSettings = RunSettings(), detector_factory=None, progress=None
) -> dict[str, MethodRun]:
    """Each of ``methods`` on one recording, with one association (the ``planes`` run's, made first)."""
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise InvalidInputError(f"unknown method(s) {', '.join(map(repr, unknown))}; valid: {', '.join(METHODS)}")
    association = Association()
    planes = run_method(recording, "planes", settings, association=association, progress=progress)
    out = {}
    for method in methods:
        out[method] = (
            planes
            if method == "planes"
            else run_method(
                recording,
                method,
                settings,
                association=association,
                detector_factory=detector_factory,
                progress=progress,
            )
        )
    return out


def run_method(
    recording: Recording,
    method: str,
    settings: RunSettings = RunSettings(),
    association: Association | None = None,
    detector_factory=None,
    progress=None,
) -> MethodRun:
    """Map ``recording`` with ``method``. An empty ``association`` is filled by this run's front end; a filled
    one is replayed. ``detector_factory()`` makes the online detector (default: ``ConceptDetector`` with the
    shipped models, seeded by the recording's seed)."""
    if method not in METHODS:
        raise InvalidInputError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    start = time.perf_counter()
    if method == "odometry":
        run = _dead_reckoning(recording)
    else:
        mapper = Mapper(recording, method, settings, association, detector_factory)
        for k in _progress(range(len(recording.trajectory.poses)), progress, method):
            mapper.step(k)
        run = mapper.result()
    return replace(run, wall_seconds=time.perf_counter() - start)


def _dead_reckoning(recording: Recording) -> MethodRun:
    pose = pose3(recording.trajectory.poses[0])
    chained = [pose]
    for motion in recording.motions:
        pose = pose.compose(motion)
        chained.append(pose)
    poses = np.array([(p.x(), p.y(), p.rotation().yaw()) for p in chained])
    return MethodRun("odometry", poses, poses, Scene(()), ConceptGraph(), {})


class Mapper:
    """The front end, backend and concept layer of one method, stepped keyframe by keyframe (``step``) and read
    at the end (``result``); ``live_concepts`` are the concept factors in the backend at any time."""

    def __init__(
        self,
        recording: Recording,
        method: str,
        settings: RunSettings,
        association: Association | None,
        detector_factory,
    ) -> None:
        self.recording, self.method, self.settings = recording, method, settings
        self.association = association if association is not None else Association()
        self.replay = bool(self.association.planes)
        self.backend = Backend(settings.backend)
        self.map = PlaneMap()
        self.seconds: dict[str, list[float]] = {"association": [], "backend": [], "concepts": []}
        self.concepts = None
        self.factors = None
        if method in CONCEPT_MODES:
            self.factors = ConceptFactors(CONCEPT_MODES[method], classic_variance=settings.classic_variance)
            if method == "oracle":
                self.concepts = TrueConcepts(recording.world, self.map)
            elif detector_factory is not None:
                self.concepts = detector_factory()
            else:
                self.concepts = ConceptDetector(
                    settings=DetectionSettings(alpha=settings.alpha, epsilon=settings.epsilon, seed=recording.seed)
                )
        self.occupancy = OccupancyGrid() if method in FREE_SPACE_METHODS else None
        """The scans so far, each at its keyframe's estimate just after that keyframe's update (S-Graphs+ and
        Hydra read its free space)."""
        if method in BASELINE_METHODS:
            self.factors = BaselineFactors(method, settings.classic_variance)
            self.concepts = BaselineConcepts(method, self.occupancy.free_space if self.occupancy else None)
        self.steps = 0
        self.factored: dict[tuple[str, int], Factored] = {}
        """What each live concept factor was made from, and its covariance."""
        self.online: list[tuple[float, float, float]] = []
        self.map_planes: list[int] = []
        self.reported: dict[int, Plane] = {}
        """The map planes as the concept layer was last given them."""
        self.shaping: set[int] = set()
        """Positions of the map's segments that shape their plane's extent only (``_shape_only``)."""

    def step(self, k: int) -> None:
        """Keyframe ``k`` (in order from 0): its odometry and plane measurements, then merges and the concept
        layer when a concept step is due (every ``detect_every`` keyframes, and at the last)."""
        count = len(self.recording.trajectory.poses)
        self._keyframe(k)
        if k == count - 1 or (k > 0 and k % self.settings.detect_every == 0):
            self._concept_step(k)
        p = self.backend.pose(k)
        self.online.append((p.x(), p.y(), p.rotation().yaw()))
        self.map_planes.append(len(self.map.members))

    def snapshot(self) -> Scene:
        """The map planes now, with their ground truth through the faces (training data of the models)."""
        planes = self._planes(len(self.online))
        return Scene(
            tuple(planes),
            map_truth(self.recording.world, self.map, planes),
            {"method": self.method, "keyframes": len(self.online)},
        )

    def result(self) -> MethodRun:
        """The final estimate (after a few more relinearising iterations), map planes and concept graph."""
        count = len(self.online)
        self.backend.update(iterations=3)
        scene = self.snapshot()
        return MethodRun(
            self.method,
            self.backend.poses(count),
            np.array(self.online).reshape(-1, 3),
            scene,
            self._optimised_graph(),
            {name: np.array(values) for name, values in self.seconds.items()},
            self.steps,
            map_planes=np.array(self.map_planes, dtype=np.int64),
        )

    def _optimised_graph(self) -> ConceptGraph:
        """The concept graph as its factors hold it: each centroid where the estimate puts its variable (the factor's
        own centroid of the final planes: the Met-GNN's for ``learned``, the mean of the planes for ``classic``), and
        the covariance of its factor."""
        if self.concepts is None:
            return ConceptGraph()
        graph = self.concepts.graph

        def optimised(concept, key: int, kind: str):
            covariance = self.factored[(kind, concept.id)].covariance
            return replace(
                concept,
                centroid=tuple(float(v) for v in self.backend.point(key)),
                covariance=tuple(tuple(float(v) for v in row) for row in covariance),
            )

        return ConceptGraph(
            tuple(optimised(c, room_key(c.id), "room") for c in graph.rooms),
            tuple(optimised(c, wall_key(c.id), "wall") for c in graph.walls),
        )

    def _keyframe(self, k: int) -> None:
        recording, backend = self.recording, self.backend
        if k == 0:
            predicted = pose3(recording.trajectory.poses[0])
            backend.add(("start",), start_prior(predicted, self.settings.backend.start_sigma))
            covariance = np.zeros((3, 3))
        else:
            previous = backend.pose(k - 1)
            predicted = previous.compose(recording.motions[k - 1])
            backend.add(("odometry", k), odometry_factor(k, recording.motions[k - 1], recording.motion_sigmas[k - 1]))
            covariance = self._predicted_covariance(k, recording.motions[k - 1]) if not self.replay else None
        backend.insert(pose_key(k), predicted)
        segments = recording.segments[k]
        planar = np.array([predicted.x(), predicted.y(), predicted.rotation().yaw()])
        start = time.perf_counter()
        if self.replay:
            ids = self.association.planes[k]
        else:
            found = associate(segments, planar, covariance, self._map_planes(), self.settings.frontend)
            ids = []
            for plane in found:
                ids.append(self.map.next_id if plane is None else plane)
                if plane is None:
                    self.map.next_id += 1
            self.association.planes.append(ids)
        self.seconds["association"].append(time.perf_counter() - start)
        scan_ = recording.scans[k]
        for m, (segment, plane) in enumerate(zip(segments, ids)):
            if not backend.exists(plane_key(plane)):
                backend.insert(
                    plane_key(plane), gtsam.OrientedPlane3(segment.measurement).transform(predicted.inverse())
                )
            backend.add(("plane", k, m), plane_factor(k, plane, segment.measurement, segment.sigmas))
            self.map.add(k, m, plane, segment, planar, scan_.faces, scan_.hits)
        start = time.perf_counter()
        backend.update()
        self.seconds["backend"].append(time.perf_counter() - start)
        if self.occupancy is not None:
            p = backend.pose(k)
            self.occupancy.insert((p.x(), p.y(), p.rotation().yaw()), scan_)

    def _predicted_covariance(self, k: int, motion: gtsam.Pose3) -> np.ndarray:
        """(yaw, x, y) block of keyframe k's covariance: k − 1's marginal carried by the motion, plus its noise."""
        adjoint = motion.inverse().AdjointMap()
        sigmas = self.recording.motion_sigmas[k - 1]
        full = adjoint @ self.backend.pose_covariance(k - 1) @ adjoint.T + np.diag(sigmas**2)
        return full[np.ix_([2, 3, 4], [2, 3, 4])]

    def _map_planes(self) -> MapPlanes:
        """The current map planes: lines from the estimates, extents from the segments as last placed."""
        ids = self.map.ids()
        if not len(ids):
            return MapPlanes(ids, np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0))
        coefficients = np.array([self.backend.plane(int(i)).planeCoefficients() for i in ids])
        horizontal = np.linalg.norm(coefficients[:, :2], axis=1)
        normals = coefficients[:, :2] / horizontal[:, None]
        return MapPlanes(ids, normals, coefficients[:, 3] / horizontal, *self.map.extents(ids, normals))

    def _planes(self, count: int) -> list[Plane]:
        """The map planes as ``Plane``s: normal and line from the estimate, extent from the segments."""
        self.map.place(self.backend.poses(count))
        planes = self._map_planes()
        z = self.settings.lidar.height
        return [
            Plane(int(i), (float(c[0]), float(c[1]), z), (float(n[0]), float(n[1]), 0.0), float(max(length, 1e-3)))
            for i, c, n, length in zip(planes.ids, planes.centroids, planes.normals, planes.lengths)
        ]

    def _reported_planes(self, planes: list[Plane]) -> list[Plane]:
        """``planes`` as the concept layer is given them: each as it was last given unless it moved more than
        ``report_tolerance`` since (``RunSettings``); the factors take the current estimates."""
        planes = list(planes)
        before = [self.reported.get(p.id) for p in planes]
        seen = [k for k, old in enumerate(before) if old is not None]
        if seen:
            ends = [
                segment_endpoints(
                    np.array([p.centroid[:2] for p in group]),
                    np.array([p.normal[:2] for p in group]),
                    np.array([p.length for p in group]),
                )
                for group in ([planes[k] for k in seen], [before[k] for k in seen])
            ]
            moved = np.linalg.norm(ends[0] - ends[1], axis=2).max(axis=1)
            for k, shift in zip(seen, moved):
                if shift <= self.settings.report_tolerance:
                    planes[k] = before[k]
        self.reported = {p.id: p for p in planes}
        return planes

    def _concept_step(self, k: int) -> None:
        """Merges, then the concept layer on the merged map, in one update: a concept factor on a merged plane
        goes out with the merge (updating in between left such a plane held only by a weak prior against a
        concept factor, which iSAM2 found indeterminate)."""
        self.map.place(self.backend.poses(k + 1))
        if self.replay:
            merges, lying = self.association.merges.get(k, []), self.association.lying.get(k, [])
        else:
            pairs, lying = converged_pairs(self._map_planes(), self.settings.frontend)
            merges = _merge_order(pairs)
            if merges:
                self.association.merges[k], self.association.lying[k] = merges, lying
        for plane in lying:
            self._shape_only(plane)
        for into, other in merges:
            self._merge(into, other)
        if self.concepts is None:
            if merges:
                self.backend.update()
            return
        start = time.perf_counter()
        planes = self._planes(k + 1)
        diff = self.concepts.update(Scene(tuple(self._reported_planes(planes))))
        by_id = {p.id: p for p in planes}
        for kind, removed, updated, added in (
            ("room", diff.removed.rooms, diff.updated.rooms, diff.added.rooms),
            ("wall", diff.removed.walls, diff.updated.walls, diff.added.walls),
        ):
            updated = [c for c in updated if self._stale(kind, c)]
            for concept in (*removed, *updated):
                self.backend.remove(("concept", kind, concept.id))
                del self.factored[(kind, concept.id)]
            for concept in (*updated, *added):
                key = room_key(concept.id) if kind == "room" else wall_key(concept.id)
                if not self.backend.exists(key):
                    self.backend.insert(key, np.array(concept.centroid))
                factor = self.factors.factor(kind, concept, [by_id[p] for p in concept.planes])
                self.backend.add(("concept", kind, concept.id), factor)
                self.factored[(kind, concept.id)] = Factored(
                    concept.planes, np.diag(concept.covariance), factor.noiseModel().covariance()
                )
        self.backend.update()
        self.steps += 1
        self.seconds["concepts"].append(time.perf_counter() - start)

    def _stale(self, kind: str, concept) -> bool:
        """Whether an updated concept's factor must be replaced: its planes changed, or a variance moved by more
        than ``refresh_ratio`` (its centroid alone never matters: the factor's centroid variable is free)."""
        factored = self.factored[(kind, concept.id)]
        ratio = np.diag(concept.covariance) / factored.variances
        return concept.planes != factored.planes or bool(
            np.any((ratio > self.settings.refresh_ratio) | (ratio < 1.0 / self.settings.refresh_ratio))
        )

    def _shape_only(self, plane: int) -> None:
        """The segments of ``plane`` so far shape its extent but measure no more: a short plane's normal is degrees
        off the longer one it lies on and merges into, and its segments would bend that surface (and the poses that
        see it)."""
        for m in self.map.members[plane]:
            if m not in self.shaping:
                self.backend.remove(("plane", self.map.keyframe[m], self.map.index[m]))
                self.shaping.add(m)

    def _merge(self, into: int, other: int) -> None:
        """Plane ``other`` becomes ``into``: its measurement factors move to ``into``'s variable, and its own
        variable keeps a weak prior."""
        self.backend.hold(plane_key(other))
        for m in self.map.merge(into, other):
            if m in self.shaping:
                continue
            k, index = self.map.keyframe[m], self.map.index[m]
            segment = self.recording.segments[k][index]
            self.backend.remove(("plane", k, index))
            self.backend.add(("plane", k, index), plane_factor(k, into, segment.measurement, segment.sigmas))

    def live_concepts(self) -> set[tuple[str, int]]:
        """(kind, id) of every concept factor in the backend (each on the planes its concept has now)."""
        return {(tag[1], tag[2]) for tag in self.backend.tags("concept")}


def _merge_order(pairs: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Merges ``(into, other)`` from converged pairs, chained so that each plane goes into its group's oldest."""
    root: dict[int, int] = {}

    def find(i: int) -> int:
        while root.get(i, i) != i:
            i = root[i]
        return i

    for a, b in pairs:
        ra, rb = find(a), find(b)
        if ra != rb:
            root[max(ra, rb)] = min(ra, rb)
    return sorted((find(i), i) for i in root)

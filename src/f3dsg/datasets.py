"""Labelled scene sets for training and evaluation, with fixed, disjoint splits, and the labelled
communities (ground-truth rooms and walls with their centroids) drawn from them.

Synthetic scenes: every reference environment, with seeds from disjoint ranges per split
(``SPLIT_SEEDS``), so training never sees a validation or test plan. Real scenes: the R2V plans of
the split named by ``r2v_split`` (a hash of the plan id). Two views of each plan:

* *corrupted*: the plan's planes under a corruption profile. Training scenes get a random profile
  (augmentation: rotation, noise, dropout, splits, occlusion) drawn from a stream of their own (the plan's
  seed and the environment's name); validation and test scenes the environment's documented profile
  (``frontend``; ``heavy`` for ``mixed``).
* *robot runs* (``robot_run_scenes``): the map planes of a simulated robot run through the plan
  (``f3dsg.slam``), snapshots along it, with the ground truth through the faces: what a front end delivers
  (partial faces, splits, pieces across doors, drift). Runs are cached on disk (``RobotRunData.cache``).
"""

from __future__ import annotations

import json
import math
import zlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from f3dsg.corruption import CorruptionProfile, corrupt
from f3dsg.errors import InvalidInputError
from f3dsg.files import write_text
from f3dsg.floorplan import derive_scene
from f3dsg.floorplan.ground_truth import GROUND_TRUTH_VERSION, room_shape
from f3dsg.scene import Scene, checked_kind
from f3dsg.slam.frontend import FRONT_END_VERSION

SPLIT_SEEDS = {"train": 1_000_000, "val": 2_000_000, "test": 3_000_000}
"""First generator seed of each split; split ``s`` uses seeds ``SPLIT_SEEDS[s] + i``."""
DRAW_SEED_STRIDE = 10_000
"""Seeds between two front-end draws of one plan (``draw`` of the scene functions): more than a split holds plans,
so no draw of one plan takes the seed of another's, and draw 0 is the plan's own seed."""
R2V_PROFILE = "frontend"
STRAY_CANDIDATES = 4
"""A stray plane is drawn from this many planes nearest to the room that are not in it."""


@dataclass(frozen=True)
class LabelledScene:
    """A scene with ground truth and where it came from (environment name or ``r2v``)."""

    source: str
    scene: Scene


def random_profile(rng: np.random.Generator) -> CorruptionProfile:
    """Augmentation: a front-end model drawn around and beyond the ``heavy`` profile."""
    return CorruptionProfile(
        position_noise=rng.uniform(0.0, 0.06),
        normal_noise=math.radians(rng.uniform(0.0, 4.0)),
        dropout=rng.uniform(0.0, 0.2),
        occlusion=rng.uniform(0.0, 0.45),
        split=rng.uniform(0.0, 0.3),
        shuffle_ids=True,
    )


def _checked_split(split: str) -> str:
    if split not in SPLIT_SEEDS:
        raise InvalidInputError(f"unknown split {split!r} (expected one of {', '.join(SPLIT_SEEDS)})")
    return split


def synthetic_scenes(
    split: str, per_environment: int, environments=None, progress: bool = True, first: int = 0, draw: int = 0
) -> list[LabelledScene]:
    """``per_environment`` plans of each environment for ``split`` (the ``first``-th on), derived and corrupted
    (``draw``: the same plans under another draw of the front end)."""
    from f3dsg.floorplan.synthetic import ENVIRONMENTS, generate_floorplan

    _checked_split(split)
    names = list(ENVIRONMENTS if environments is None else environments)
    out = []
    jobs = [(name, i) for name in names for i in range(first, first + per_environment)]
    for name, i in tqdm(jobs, desc=f"synthetic {split}", unit="plan", disable=not progress):
        seed = SPLIT_SEEDS[split] + i
        config = training_variant(ENVIRONMENTS[name].config, split, i, seed)
        scene = derive_scene(generate_floorplan(name, seed=seed, config=config))
        view = _front_end_view(scene, split, ENVIRONMENTS[name].corruption, seed, name, draw)
        out.append(LabelledScene(name, view))
    return out


TRAINING_WALLS = (0.05, 0.55)
"""Range (m) of each room's wall offset in the training plans with thick walls (the others keep their
environment's), and of its exterior wall (walls between rooms are the mean of two): real walls run from thin
partitions to 0.6 m, the reference environments only from 0.08 to 0.35."""
TRAINING_FIXTURES = {
    "closet_probability": 0.25,
    "shaft_probability": 0.2,
    "column_probability": 0.15,
    "partition_probability": 0.2,
    "wide_opening_probability": 0.2,
}
"""Least fixture and wide-opening probabilities of the training plans with fixtures: closets, shafts, columns,
partitions and open-plan areas in every kind of layout, not in the apartments alone."""


def training_config(config, seed: int, walls: bool = True, fixtures: bool = False):
    """An environment's generator knobs for a training plan: with ``walls``, each room's offset drawn from
    ``TRAINING_WALLS`` (as far as its rooms leave space for a door) and the exterior thickness from the same;
    with ``fixtures``, at least ``TRAINING_FIXTURES``."""
    from dataclasses import replace

    from f3dsg.floorplan.synthetic import DOOR_CLEARANCE

    if walls:
        rng = np.random.default_rng([seed, zlib.crc32(b"walls")])
        room = 0.5 * (config.room_size[0] - config.door_width[1]) - DOOR_CLEARANCE - 0.01
        config = replace(
            config,
            wall_thickness=(TRAINING_WALLS[0], min(TRAINING_WALLS[1], room)),
            exterior_thickness=float(rng.uniform(TRAINING_WALLS[0], TRAINING_WALLS[1])),
        )
    if fixtures:
        config = replace(config, **{k: max(v, getattr(config, k)) for k, v in TRAINING_FIXTURES.items()})
    return config


def training_variant(config, split: str, index: int, seed: int):
    """The knobs of the ``index``-th plan of a split: in training, a quarter keep the environment's, a quarter
    get thick walls, a quarter fixtures, a quarter both; validation and test plans keep the environment's."""
    if split != "train" or index % 4 == 0:
        return config
    return training_config(config, seed, walls=index % 2 == 1, fixtures=index % 4 >= 2)


R2V_WALL_RANGE = (0.05, 0.6)
"""Range (m) of the wall thickness drawn for each R2V plan of a thick-walled view (``r2v_scenes``): R2V draws
centrelines only, of Japanese partitions (``floorplan.r2v.WALL_THICKNESS``, 0.12 m); real floors elsewhere run from
thin partitions to 0.6 m walls, which a detector that saw R2V at 0.12 m alone does not take for walls."""
R2V_SCALE_RANGE = (0.8, 1.6)
"""Range of the factor on each R2V plan's estimated metres per pixel in a scaled view (``r2v_scenes``), its doors
kept as wide: R2V's Japanese apartments have small rooms, and larger flats have larger rooms, not wider doors (the
test plans 1.25× / 1.5× as large score rooms 0.923 / 0.928 against 0.880; with the doors scaled too, 0.849 / 0.813)."""


def r2v_scenes(
    split: str,
    limit: int | None = None,
    progress: bool = True,
    wall_range: tuple[float, float] | None = None,
    scale_range: tuple[float, float] | None = None,
    draw: int = 0,
) -> list[LabelledScene]:
    """The imported R2V plans of ``split`` (rejected plans are counted in the import report, not here), at R2V's
    assumed wall thickness, or with ``wall_range`` each at a thickness drawn from it by a stream of the plan's
    own: the set ``r2v-thick``, where a plan that a thickness rejects is left out; with ``scale_range`` too, each
    also at its estimated scale times a factor drawn from it (after the thickness), its doors as wide as at the
    estimated scale: the set ``r2v-scaled``. ``draw``: the same plans under another draw of the front end."""
    from f3dsg.floorplan.r2v import import_r2v_dataset

    _checked_split(split)
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 0):
        raise InvalidInputError(f"the number of R2V plans must be a non-negative integer or None, got {limit!r}")
    if limit == 0:
        return []
    if wall_range is not None:
        return _thick_r2v_scenes(split, limit, progress, wall_range, scale_range, draw)
    if scale_range is not None:
        raise InvalidInputError("a scaled R2V view needs a wall range too")
    report = import_r2v_dataset(split=split, progress=progress)
    ids = sorted(report.scenes)[:limit]
    return [
        LabelledScene("r2v", _front_end_view(report.scenes[i], split, R2V_PROFILE, SPLIT_SEEDS[split] + k, "r2v", draw))
        for k, i in enumerate(ids)
    ]


def _thick_r2v_scenes(
    split: str,
    limit: int | None,
    progress: bool,
    wall_range: tuple[float, float],
    scale_range: tuple[float, float] | None,
    draw: int,
) -> list[LabelledScene]:
    """``r2v_scenes`` with each plan's walls as thick as its own draw from ``wall_range``, and the plan drawn as
    many times as large as its own draw from ``scale_range`` (None: as estimated) with its doors as wide: larger
    rooms, not wider doors (scaling the doors too merges rooms through them, which a larger flat's doors do not)."""
    from f3dsg.floorplan.r2v import find_r2v_root, import_r2v_plan, r2v_plan_ids, r2v_plan_path, r2v_split

    root, out = find_r2v_root(), []
    ids = [i for i in r2v_plan_ids(root) if r2v_split(i) == split]
    name, view = ("r2v-thick", "thick walls") if scale_range is None else ("r2v-scaled", "thick walls, scaled")
    for plan_id in tqdm(ids, desc=f"R2V {split}, {view}", unit="plan", disable=not progress):
        if limit is not None and len(out) == limit:
            break
        rng = np.random.default_rng([SPLIT_SEEDS[split], zlib.crc32(plan_id.encode("utf-8"))])
        thickness = float(rng.uniform(*wall_range))
        larger = 1.0 if scale_range is None else float(rng.uniform(*scale_range))
        try:
            _, scene = import_r2v_plan(r2v_plan_path(root, plan_id), plan_id, thickness=thickness, enlarge=larger)
        except InvalidInputError:  # R2VPlanError is one: a plan that these walls close or leave open
            continue
        seed = SPLIT_SEEDS[split] + len(out)
        out.append(LabelledScene(name, _front_end_view(scene, split, R2V_PROFILE, seed, name, draw)))
    return out


def train_and_val_scenes(
    train_per_environment: int,
    val_per_environment: int,
    r2v_train: int | None,
    r2v_val: int | None,
    train_extra: dict[str, int] | None = None,
    progress: bool = True,
    robot_runs: "RobotRunData | None" = None,
    thick_r2v: tuple[int | None, int | None] = (0, 0),
    r2v_scale_range: tuple[float, float] | None = None,
) -> tuple[list[LabelledScene], list[LabelledScene]]:
    """Training scenes (``train_per_environment`` plans of every environment, ``train_extra[name]`` more
    of some, then R2V's training plans, then the ``robot_runs``' snapshots) and validation scenes (the same
    kinds); with R2V plans asked for, a missing data set fails at once, not after the synthetic plans are
    made. ``None``: every R2V plan; ``thick_r2v``: how many training and validation R2V plans come again with
    walls of ``R2V_WALL_RANGE`` (``r2v_scenes``), each also at a scale drawn from ``r2v_scale_range`` if given."""
    from f3dsg.floorplan.r2v import find_r2v_root

    asked = (r2v_train, r2v_val, *thick_r2v, *((robot_runs.r2v_train, robot_runs.r2v_val) if robot_runs else ()))
    if any(n != 0 for n in asked):
        find_r2v_root()
    train = synthetic_scenes("train", train_per_environment, progress=progress)
    for name, extra in (train_extra or {}).items():
        train += synthetic_scenes("train", extra, [name], progress, first=train_per_environment)
    train += r2v_scenes("train", limit=r2v_train, progress=progress)
    train += r2v_scenes("train", thick_r2v[0], progress, R2V_WALL_RANGE, r2v_scale_range)
    val = synthetic_scenes("val", val_per_environment, progress=progress)
    val += r2v_scenes("val", limit=r2v_val, progress=progress)
    val += r2v_scenes("val", thick_r2v[1], progress, R2V_WALL_RANGE, r2v_scale_range)
    if robot_runs is not None:
        train += robot_run_scenes("train", robot_runs.train_per_environment, robot_runs.r2v_train, robot_runs, progress)
        val += robot_run_scenes("val", robot_runs.val_per_environment, robot_runs.r2v_val, robot_runs, progress)
    return train, val


@dataclass(frozen=True)
class PlanSource:
    """A plan of a split: a reference environment and its generator seed, or a file (an R2V ``.txt`` or a
    GeoJSON plan), read where it is used (a worker process reads its own)."""

    set_name: str
    environment: str | None = None
    plan_seed: int | None = None
    path: str | None = None

    @property
    def name(self) -> str:
        return self.path or f"{self.environment} seed {self.plan_seed}"

    def floorplan(self):
        if self.path is not None:
            from f3dsg.floorplan import read_floorplan
            from f3dsg.floorplan.r2v import import_r2v_plan

            path = Path(self.path)
            return import_r2v_plan(path)[0] if path.suffix.lower() == ".txt" else read_floorplan(path)
        from f3dsg.floorplan.synthetic import generate_floorplan

        return generate_floorplan(self.environment, seed=self.plan_seed)


def plan_sources(split: str, per_environment: int, r2v: int | None, environments=None) -> list[tuple[PlanSource, int]]:
    """``(plan, run seed)`` of a split: ``per_environment`` plans of each environment (generator seeds
    ``SPLIT_SEEDS[split] + i``, run seed i) and the first ``r2v`` R2V plans of ``split`` that import
    (None: all of them), run seeds 0, 1, …"""
    from f3dsg.floorplan.synthetic import ENVIRONMENTS

    _checked_split(split)
    sources = [
        (PlanSource(name, name, SPLIT_SEEDS[split] + i), i)
        for name in (ENVIRONMENTS if environments is None else environments)
        for i in range(per_environment)
    ]
    if r2v != 0:
        from f3dsg.floorplan.r2v import find_r2v_root, import_r2v_plan, r2v_plan_ids, r2v_plan_path, r2v_split

        root, taken = find_r2v_root(), 0
        for plan_id in (i for i in r2v_plan_ids(root) if r2v_split(i) == split):
            if taken == r2v:
                break
            path = r2v_plan_path(root, plan_id)
            try:
                import_r2v_plan(path, plan_id)
            except InvalidInputError:
                continue
            sources.append((PlanSource("r2v", path=str(path)), taken))
            taken += 1
    return sources


@dataclass(frozen=True)
class RobotRunData:
    """Robot runs whose map planes, at ``snapshots`` (shares of the run), become labelled scenes."""

    train_per_environment: int = 8
    r2v_train: int | None = 200
    val_per_environment: int = 3
    r2v_val: int | None = 60
    snapshots: tuple[float, ...] = (0.5, 1.0)
    jobs: int = 2
    """Worker processes for the runs."""
    cache: str | None = "f3dsg-data/robot-runs"
    """Folder where each run's scenes are kept (JSON), so that the next training reads them; None: none."""


def robot_run_scenes(
    split: str, per_environment: int, r2v: int | None, data: RobotRunData = RobotRunData(), progress: bool = True
) -> list[LabelledScene]:
    """Snapshots of the map planes of a robot run through each plan of ``split`` (``plan_sources``), with
    their ground truth through the faces; training snapshots are turned by a random angle about the start."""
    from tqdm import tqdm

    jobs = [
        (source, seed, split, data.snapshots, data.cache) for source, seed in plan_sources(split, per_environment, r2v)
    ]
    if data.jobs <= 1:
        runs = [_robot_run(job) for job in tqdm(jobs, desc=f"robot runs {split}", unit="run", disable=not progress)]
    else:
        with ProcessPoolExecutor(max_workers=data.jobs) as pool:
            runs = list(
                tqdm(
                    pool.map(_robot_run, jobs),
                    total=len(jobs),
                    desc=f"robot runs {split}",
                    unit="run",
                    disable=not progress,
                )
            )
    return [
        LabelledScene(source.set_name, Scene.from_dict(scene))
        for (source, *_), scenes in zip(jobs, runs)
        for scene in scenes
    ]


def _robot_run(job) -> list[dict]:
    """The snapshot scenes of one run, as scene dicts (read from the cache when it has them)."""
    source, seed, split, snapshots, cache = job
    name_crc = zlib.crc32(source.name.encode("utf-8"))
    versions = f"gt{GROUND_TRUTH_VERSION}-fe{FRONT_END_VERSION}"
    key = f"{source.set_name}-{name_crc:08x}-{seed}-{'-'.join(map(str, snapshots))}-{versions}"
    path = Path(cache) / split / f"{key}.json" if cache else None
    if path is not None and path.is_file():
        return json.loads(path.read_text(encoding="utf-8"))
    import torch

    from f3dsg.slam.run import Mapper, RunSettings, record
    from f3dsg.slam.world import World

    torch.set_num_threads(1)
    recording = record(World.of(source.floorplan()), seed=seed)
    mapper = Mapper(recording, "planes", RunSettings(), None, None)
    count = len(recording.trajectory.poses)
    at = {min(count - 1, max(0, int(round(share * count)) - 1)) for share in snapshots}
    rng = np.random.default_rng([SPLIT_SEEDS[split] + seed, name_crc])
    scenes = []
    for k in range(count):
        mapper.step(k)
        if k in at:
            scene = mapper.snapshot()
            if split == "train":  # as corrupted training scenes: the centroid models must not learn the plan's axes
                scene = scene.transformed(rng.uniform(-math.pi, math.pi), (0.0, 0.0))
            if scene.planes:
                scenes.append(scene.to_dict())
    if path is not None:  # written whole: a reader in another process never sees half a file
        write_text(path, json.dumps(scenes))
    return scenes


def _front_end_view(scene: Scene, split: str, profile: str, seed: int, source: str = "", draw: int = 0) -> Scene:
    """Validation and test scenes under the documented profile; training scenes under a random one drawn
    from a stream of the plan's own (its seed and the name of its ``source``); ``draw`` shifts the seed by
    ``DRAW_SEED_STRIDE`` a draw."""
    if isinstance(draw, bool) or not isinstance(draw, int) or draw < 0:
        raise InvalidInputError(f"a front-end draw must be a non-negative integer, got {draw!r}")
    seed += draw * DRAW_SEED_STRIDE
    if split != "train":
        return corrupt(scene, profile, seed=seed)
    rng = np.random.default_rng([seed, zlib.crc32(source.encode("utf-8"))])
    # Sem-GAT's features do not see the turn (they are invariant); the centroid models do
    return corrupt(scene, random_profile(rng), seed=rng).transformed(rng.uniform(-math.pi, math.pi), (0.0, 0.0))


def scene_sets(
    split: str,
    per_environment: int,
    r2v_limit: int | None = None,
    progress: bool = True,
    environments=None,
    thick_r2v: bool = False,
    draw: int = 0,
) -> dict[str, list[Scene]]:
    """The scenes of ``split`` grouped by source: one list per reference environment (``environments``:
    all by default), ``r2v``, and with ``thick_r2v`` the same R2V plans with walls of ``R2V_WALL_RANGE``
    (``r2v-thick``) and those at scales of ``R2V_SCALE_RANGE`` too (``r2v-scaled``); ``draw``: the same plans
    under another draw of the front end."""
    sets: dict[str, list[Scene]] = {}
    items = synthetic_scenes(split, per_environment, environments, progress, draw=draw)
    items += r2v_scenes(split, r2v_limit, progress, draw=draw)
    if thick_r2v:
        items += r2v_scenes(split, r2v_limit, progress, R2V_WALL_RANGE, draw=draw)
        items += r2v_scenes(split, r2v_limit, progress, R2V_WALL_RANGE, R2V_SCALE_RANGE, draw)
    for item in items:
        sets.setdefault(item.source, []).append(item.scene)
    return sets


@dataclass(frozen=True)
class CommunitySet:
    """Planes of B communities ``(N, …)`` grouped by ``batch (N,)``, each one's target centroid ``(B, 2)``,
    where it came from and its kind (the room's shape, or ``wall``)."""

    centroids: np.ndarray
    normals: np.ndarray
    lengths: np.ndarray
    batch: np.ndarray
    targets: np.ndarray
    sources: tuple[str, ...]
    shapes: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.targets)


def community_set(scenes: list[LabelledScene], kind: str, fault_rate: float = 0.0, seed: int = 0) -> CommunitySet:
    """The ground-truth rooms (≥ 2 planes) or walls of ``scenes`` as Met-GNN examples."""
    checked_kind(kind)
    rng = np.random.default_rng(seed)
    planes, targets, sources, shapes = [], [], [], []
    for item in scenes:
        arrays = item.scene.arrays()
        row_of = {int(i): r for r, i in enumerate(arrays["ids"])}
        gt = item.scene.ground_truth
        for concept in gt.rooms if kind == "room" else gt.walls:
            members = [row_of[p] for p in concept.planes]
            if len(members) < 2:
                continue
            if kind == "room" and rng.random() < fault_rate:
                members = _with_fault(members, arrays["centroids"][:, :2], rng)
            planes.append((arrays["centroids"][members, :2], arrays["normals"][members], arrays["lengths"][members]))
            targets.append(concept.centroid)
            sources.append(item.source)
            shapes.append(room_shape(concept.polygon) if kind == "room" else "wall")
    batch = np.repeat(np.arange(len(planes)), [len(p[0]) for p in planes])
    if not planes:
        return CommunitySet(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), batch, np.zeros((0, 2)), (), ())
    return CommunitySet(
        *(np.concatenate([p[k] for p in planes]) for k in range(3)),
        batch,
        np.asarray(targets, dtype=float),
        tuple(sources),
        tuple(shapes),
    )


def _with_fault(members: list[int], centroids: np.ndarray, rng: np.random.Generator) -> list[int]:
    """The room with one plane missing (if it keeps at least 2) or with one stray neighbouring plane."""
    if rng.random() < 0.5 and len(members) >= 3:
        drop = int(rng.integers(len(members)))
        return members[:drop] + members[drop + 1 :]
    others = np.setdiff1d(np.arange(len(centroids)), members)
    if not len(others):
        return members
    distance = np.linalg.norm(centroids[others] - centroids[members].mean(0), axis=1)
    return members + [int(rng.choice(others[np.argsort(distance)[:STRAY_CANDIDATES]]))]

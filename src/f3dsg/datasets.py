"""Labelled scene sets for training and evaluation, with fixed, disjoint splits, and the labelled
communities (ground-truth rooms and walls with their centroids) drawn from them.

Synthetic scenes: every reference environment, with seeds from disjoint ranges per split
(``SPLIT_SEEDS``), so training never sees a validation or test plan. Real scenes: the R2V plans of
the split named by ``r2v_split`` (a hash of the plan id). Training scenes are corrupted with a random
profile (augmentation: rotation, noise, dropout, splits, occlusion) drawn from the plan's seed,
``SPLIT_SEEDS["train"] + i``, whatever the environment: plan i of every environment and R2V plan i
share one profile, so N plans per environment see N profiles (the shipped weights were trained so;
separate streams per environment would change them). Validation and test scenes are corrupted with
the environment's documented profile (``frontend``; ``heavy`` for ``mixed``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from f3dsg.corruption import CorruptionProfile, corrupt
from f3dsg.errors import InvalidInputError
from f3dsg.floorplan import derive_scene
from f3dsg.floorplan.ground_truth import room_shape
from f3dsg.scene import Scene, checked_kind

SPLIT_SEEDS = {"train": 1_000_000, "val": 2_000_000, "test": 3_000_000}
"""First generator seed of each split; split ``s`` uses seeds ``SPLIT_SEEDS[s] + i``."""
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


def synthetic_scenes(split: str, per_environment: int, environments=None, progress: bool = True, first: int = 0) -> list[LabelledScene]:
    """``per_environment`` plans of each environment for ``split`` (the ``first``-th on), derived and corrupted."""
    from f3dsg.floorplan.synthetic import ENVIRONMENTS, generate_floorplan

    _checked_split(split)
    names = list(ENVIRONMENTS if environments is None else environments)
    out = []
    jobs = [(name, i) for name in names for i in range(first, first + per_environment)]
    for name, i in tqdm(jobs, desc=f"synthetic {split}", unit="plan", disable=not progress):
        seed = SPLIT_SEEDS[split] + i
        scene = derive_scene(generate_floorplan(name, seed=seed))
        out.append(LabelledScene(name, _front_end_view(scene, split, ENVIRONMENTS[name].corruption, seed)))
    return out


def r2v_scenes(split: str, limit: int | None = None, progress: bool = True) -> list[LabelledScene]:
    """The imported R2V plans of ``split`` (rejected plans are counted in the import report, not here)."""
    from f3dsg.floorplan.r2v import import_r2v_dataset

    _checked_split(split)
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 0):
        raise InvalidInputError(f"the number of R2V plans must be a non-negative integer or None, got {limit!r}")
    if limit == 0:
        return []
    report = import_r2v_dataset(split=split, progress=progress)
    ids = sorted(report.scenes)[:limit]
    return [
        LabelledScene("r2v", _front_end_view(report.scenes[i], split, R2V_PROFILE, SPLIT_SEEDS[split] + k))
        for k, i in enumerate(ids)
    ]


def train_and_val_scenes(train_per_environment: int, val_per_environment: int, r2v_train: int | None,
                         r2v_val: int | None, train_extra: dict[str, int] | None = None,
                         progress: bool = True) -> tuple[list[LabelledScene], list[LabelledScene]]:
    """Training scenes (``train_per_environment`` plans of every environment, ``train_extra[name]`` more
    of some, then R2V's training plans) and validation scenes (synthetic, then R2V); with R2V plans asked
    for, a missing data set fails at once, not after the synthetic plans are made. ``None``: every R2V plan."""
    from f3dsg.floorplan.r2v import find_r2v_root

    if r2v_train != 0 or r2v_val != 0:
        find_r2v_root()
    train = synthetic_scenes("train", train_per_environment, progress=progress)
    for name, extra in (train_extra or {}).items():
        train += synthetic_scenes("train", extra, [name], progress, first=train_per_environment)
    train += r2v_scenes("train", limit=r2v_train, progress=progress)
    val = synthetic_scenes("val", val_per_environment, progress=progress)
    val += r2v_scenes("val", limit=r2v_val, progress=progress)
    return train, val


def _front_end_view(scene: Scene, split: str, profile: str, seed: int) -> Scene:
    """Validation and test scenes under the documented profile; training scenes under a random one."""
    if split != "train":
        return corrupt(scene, profile, seed=seed)
    rng = np.random.default_rng(seed)
    # Sem-GAT's features do not see the turn (they are invariant); the centroid models do
    return corrupt(scene, random_profile(rng), seed=rng).transformed(rng.uniform(-math.pi, math.pi), (0.0, 0.0))


def scene_sets(split: str, per_environment: int, r2v_limit: int | None = None, progress: bool = True,
               environments=None) -> dict[str, list[Scene]]:
    """The scenes of ``split`` grouped by source: one list per reference environment (``environments``:
    all by default), and ``r2v``."""
    sets: dict[str, list[Scene]] = {}
    items = (synthetic_scenes(split, per_environment, environments, progress=progress)
             + r2v_scenes(split, limit=r2v_limit, progress=progress))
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
    return CommunitySet(*(np.concatenate([p[k] for p in planes]) for k in range(3)), batch,
                        np.asarray(targets, dtype=float), tuple(sources), tuple(shapes))


def _with_fault(members: list[int], centroids: np.ndarray, rng: np.random.Generator) -> list[int]:
    """The room with one plane missing (if it keeps at least 2) or with one stray neighbouring plane."""
    if rng.random() < 0.5 and len(members) >= 3:
        drop = int(rng.integers(len(members)))
        return members[:drop] + members[drop + 1:]
    others = np.setdiff1d(np.arange(len(centroids)), members)
    if not len(others):
        return members
    distance = np.linalg.norm(centroids[others] - centroids[members].mean(0), axis=1)
    return members + [int(rng.choice(others[np.argsort(distance)[:STRAY_CANDIDATES]]))]

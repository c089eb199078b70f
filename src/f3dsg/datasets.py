"""Labelled scene sets for training and evaluation, with fixed, disjoint splits.

Synthetic scenes: every reference environment, with seeds from disjoint ranges per split
(``SPLIT_SEEDS``), so training never sees a validation or test plan. Real scenes: the R2V plans of
the split named by ``r2v_split`` (a hash of the plan id). Training scenes are corrupted with a random
profile per scene (augmentation: rotation, noise, dropout, splits, occlusion); validation and test
scenes with the environment's documented profile (``frontend``; ``heavy`` for ``mixed``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from f3dsg.corruption import PROFILES, CorruptionProfile, corrupt
from f3dsg.floorplan import derive_scene
from f3dsg.scene import Scene

SPLIT_SEEDS = {"train": 1_000_000, "val": 2_000_000, "test": 3_000_000}
"""First generator seed of each split; split ``s`` uses seeds ``SPLIT_SEEDS[s] + i``."""
R2V_PROFILE = "frontend"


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


def synthetic_scenes(split: str, per_environment: int, environments=None, progress: bool = True, first: int = 0) -> list[LabelledScene]:
    """``per_environment`` plans of each environment for ``split`` (the ``first``-th on), derived and corrupted."""
    from f3dsg.floorplan.synthetic import ENVIRONMENTS, generate_floorplan

    names = list(environments or ENVIRONMENTS)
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

    if limit == 0:
        return []
    report = import_r2v_dataset(split=split, progress=progress)
    ids = sorted(report.scenes)[:limit]
    return [
        LabelledScene("r2v", _front_end_view(report.scenes[i], split, R2V_PROFILE, SPLIT_SEEDS[split] + k))
        for k, i in enumerate(ids)
    ]


def _front_end_view(scene: Scene, split: str, profile: str, seed: int) -> Scene:
    """Validation and test scenes under the documented profile; training scenes under a random one."""
    if split != "train":
        return corrupt(scene, PROFILES[profile], seed=seed)
    rng = np.random.default_rng(seed)
    # Sem-GAT's features do not see the turn (they are invariant); the centroid models do
    return corrupt(scene, random_profile(rng), seed=rng).transformed(rng.uniform(-math.pi, math.pi), (0.0, 0.0))


def scene_sets(split: str, per_environment: int, r2v_limit: int | None = None, progress: bool = True) -> dict[str, list[Scene]]:
    """The scenes of ``split`` grouped by source: one list per reference environment, and ``r2v``."""
    sets: dict[str, list[Scene]] = {}
    items = synthetic_scenes(split, per_environment, progress=progress) + r2v_scenes(split, limit=r2v_limit, progress=progress)
    for item in items:
        sets.setdefault(item.source, []).append(item.scene)
    return sets

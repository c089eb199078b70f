"""Met-GNN training: one model per concept type (room, wall) on ground-truth communities.

Communities come from synthetic plans of every reference environment and from the R2V training split,
as the front end sees them (noise, occlusion, splits, dropout). Training rooms also get the faults that
detection makes: with probability ``fault_rate`` a room loses one plane or gains a stray neighbour.
Targets are the docs/method.md §2 centroids: the area centroid of a room's cell, the middle of a wall's
overlap. Each batch turns every community by a random angle about its mean plane centroid (which a model in the
``longest`` frame does not see, and a model in the map's frame learns from). The loss is the
squared error, for rooms up to ``huber_delta`` and linear beyond, so that rooms no plane set can place do not rule
it.
``variance_scale`` is then fitted on the validation split so that the 95 % ellipse of σ² holds 95 % of
the true centroids (what a factor's covariance claims, and what the report checks). ``f3dsg train met-gnn``
reproduces the shipped weights from a seed.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch_geometric.nn import global_mean_pool
from tqdm import tqdm

from f3dsg.convex_hull import hull_centroids
from f3dsg.datasets import CommunitySet, RobotRunData
from f3dsg.errors import InvalidInputError
from f3dsg.geometry import ellipse_radius_squared
from f3dsg.models.mc_dropout import MC_PASSES
from f3dsg.models.met_gnn import POSITION_SCALE, MetGNN, plane_features, turned
from f3dsg.scene import checked_kind
from f3dsg.training import check_schedule

CALIBRATED_ELLIPSE = 0.95
"""The ellipse whose coverage ``variance_scale`` makes right on the validation split. Centroid errors have
heavier tails than a normal's: a scale that puts 68 % of the per-axis errors within 1σ left only 78–88 % in
the 95 % ellipse."""


@dataclass(frozen=True)
class MetGNNTraining:
    """Everything that determines the shipped Met-GNN weights (both concept types)."""

    seed: int = 0
    synthetic_train_per_environment: int = 60
    synthetic_val_per_environment: int = 12
    r2v_train: int | None = None
    """R2V training plans to use (None: the whole training split)."""
    r2v_val: int | None = None
    robot_runs: RobotRunData | None = field(default_factory=RobotRunData)
    """Robot runs whose map planes are training and validation scenes too (what a front end delivers)."""
    fault_rate: float = 0.3
    huber_delta: dict[str, float] = field(default_factory=lambda: {"room": 0.25, "wall": math.inf})
    """δ (m) of the Huber loss on the centroid error per concept type (``math.inf`` or missing: the squared error).
    With the squared error the few rooms whose planes cannot say where they end (a face never seen) rule the
    gradient, and the room model left some 4 cm of noise on the rooms the hull already gets right; δ = 0.25 m,
    chosen on validation, took R2V's RMSE 0.228 → 0.220 m and its median 0.073 → 0.062 m (all rooms: RMSE 0.265 →
    0.267 m, median 0.067 → 0.058 m). Walls keep the squared error: validation RMSE 0.726 against 0.740 m
    (docs/experiments.md)."""
    epochs: int = 600
    patience: int = 120
    batch_size: int = 256
    learning_rate: float = 3e-3
    weight_decay: float = 1e-5
    threads: int = 1
    """The models are small: one thread is as fast, and does not fight a second process for the cores."""
    models: dict[str, dict[str, Any]] = field(
        default_factory=lambda: {"room": {}, "wall": {"plane_hidden": (128, 128), "head_hidden": (128,)}}
    )
    """Keyword arguments of ``MetGNN`` per concept type (its defaults where empty): a wall has two planes,
    so a wider per-plane MLP costs its factor little."""

    def __post_init__(self) -> None:
        check_schedule(self)
        for kind in [*self.models, *self.huber_delta]:
            checked_kind(kind)
        for kind, delta in self.huber_delta.items():
            if isinstance(delta, bool) or not isinstance(delta, (int, float)) or not delta > 0:
                raise InvalidInputError(
                    f"huber_delta of the {kind} model must be positive (math.inf: the squared error), got {delta}"
                )


def _tensors(sets: CommunitySet) -> dict[str, torch.Tensor]:
    """Planes relative to each community's mean centroid, and target offsets and hull centroids relative to it, as
    tensors."""
    batch = torch.as_tensor(sets.batch)
    centroids = torch.as_tensor(sets.centroids, dtype=torch.float64)
    mean = global_mean_pool(centroids, batch, len(sets))
    hulls = torch.from_numpy(hull_centroids(sets.centroids, sets.normals, sets.lengths, sets.batch, len(sets)))
    return {
        "relative": (centroids - mean[batch]).float(),
        "normals": torch.as_tensor(sets.normals, dtype=torch.float32),
        "lengths": torch.as_tensor(sets.lengths, dtype=torch.float32),
        "offsets": (torch.as_tensor(sets.targets, dtype=torch.float64) - mean).float(),
        "hulls": (hulls - mean).float(),
        "starts": torch.as_tensor(np.concatenate([[0], np.cumsum(np.bincount(sets.batch, minlength=len(sets)))])),
    }


def _batch(data: dict[str, torch.Tensor], chosen: torch.Tensor, generator: torch.Generator | None, model: MetGNN):
    """Features, batch vector and target offsets (units of S, in each set's frame) from ``model``'s reference point
    for the ``chosen`` communities, each turned by a random angle about its mean centroid (no turn when
    ``generator`` is None)."""
    starts = data["starts"]
    counts = starts[chosen + 1] - starts[chosen]
    batch = torch.repeat_interleave(torch.arange(len(chosen)), counts)
    first_row = torch.repeat_interleave(torch.cumsum(counts, 0) - counts, counts)  # of each plane's set, in the batch
    rows = starts[chosen][batch] + torch.arange(len(batch)) - first_row
    relative, normals, offsets = data["relative"][rows], data["normals"][rows], data["offsets"][chosen]
    hulls, lengths = data["hulls"][chosen], data["lengths"][rows]
    if generator is not None:
        angle = (torch.rand(len(chosen), generator=generator) * 2 - 1) * math.pi
        relative, normals = turned(relative, angle[batch]), turned(normals, angle[batch])
        offsets, hulls = turned(offsets, angle), turned(hulls, angle)
    turns = model.turns(normals, lengths, batch, len(chosen))
    x, origin = plane_features(
        relative, normals, lengths, batch, len(chosen), hulls if model.reference == "hull" else None, turns
    )
    target = (offsets - origin) / POSITION_SCALE
    return x, batch, target if turns is None else turned(target, -turns)


def centroid_loss(residual: torch.Tensor, delta: float) -> torch.Tensor:
    """Mean over sets of twice the Huber loss of each axis of the offset errors ``(B, 2)`` (units of S) at
    ``delta`` (m): the squared error below δ, linear in the error above it."""
    return (
        2.0
        * torch.nn.functional.huber_loss(
            residual, torch.zeros_like(residual), reduction="none", delta=delta / POSITION_SCALE
        )
        .sum(1)
        .mean()
    )


def _rmse(model: MetGNN, data: dict[str, torch.Tensor], sets: int) -> float:
    model.eval()
    with torch.no_grad():
        x, batch, target = _batch(data, torch.arange(sets), None, model)
        error = (model(x, batch, sets) - target) * POSITION_SCALE
    return float(error.pow(2).sum(1).mean().sqrt())


def train_met_gnn(
    kind: str,
    train: CommunitySet,
    val: CommunitySet,
    settings: MetGNNTraining = MetGNNTraining(),
    progress: bool = True,
) -> tuple[MetGNN, dict[str, Any]]:
    """Train the Met-GNN of one concept type, early-stopped on the validation RMSE, then calibrate σ."""
    if not len(train) or not len(val):
        raise InvalidInputError(
            f"nothing to train the {kind} Met-GNN on: {len(train)} training and {len(val)} validation {kind}s"
        )
    torch.manual_seed(settings.seed)
    torch.set_num_threads(settings.threads)
    start = time.perf_counter()
    model = MetGNN(**settings.models.get(kind, {}))
    delta = settings.huber_delta.get(kind, math.inf)
    train_data, val_data = _tensors(train), _tensors(val)
    optimiser = torch.optim.AdamW(model.parameters(), lr=settings.learning_rate, weight_decay=settings.weight_decay)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, T_max=settings.epochs)
    generator = torch.Generator().manual_seed(settings.seed)
    history: dict[str, Any] = {"train_rmse": [], "val_rmse": []}
    best_state, best_rmse, best_epoch, stale = None, math.inf, -1, 0
    epochs = tqdm(range(settings.epochs), desc=f"Met-GNN {kind}", unit="epoch", disable=not progress)
    for epoch in epochs:
        model.train()
        total = 0.0
        for chosen in torch.randperm(len(train), generator=generator).split(settings.batch_size):
            x, batch, target = _batch(train_data, chosen, generator, model)
            residual = model(x, batch, len(chosen)) - target
            loss = centroid_loss(residual, delta)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += residual.detach().pow(2).sum().item()
        scheduler.step()
        val_rmse = _rmse(model, val_data, len(val))
        history["train_rmse"].append(math.sqrt(total / len(train)) * POSITION_SCALE)
        history["val_rmse"].append(val_rmse)
        epochs.set_postfix(train=f"{history['train_rmse'][-1]:.3f} m", val=f"{val_rmse:.3f} m")
        if val_rmse < best_rmse:
            best_state, best_rmse, best_epoch, stale = copy.deepcopy(model.state_dict()), val_rmse, epoch, 0
        else:
            stale += 1
            if stale >= settings.patience:
                break
    model.load_state_dict(best_state)
    model.variance_scale.fill_(calibrated_variance_scale(model, val))
    history.update(
        best_epoch=best_epoch,
        best_val_rmse=best_rmse,
        variance_scale=float(model.variance_scale),
        total_seconds=time.perf_counter() - start,
        train_sets=len(train),
        val_sets=len(val),
    )
    return model.eval(), history


def calibrated_variance_scale(
    model: MetGNN, sets: CommunitySet, passes: int = MC_PASSES, coverage: float = CALIBRATED_ELLIPSE
) -> float:
    """The factor on the MC variance that puts the true centroids of a ``coverage`` share of ``sets`` inside
    their ``coverage`` ellipse (the model's own scale and training flag are left as they were)."""
    scale, was_training = model.variance_scale.clone(), model.training
    model.variance_scale.fill_(1.0)
    try:
        mean, variance = model.eval().predict(sets.centroids, sets.normals, sets.lengths, sets.batch, len(sets), passes)
    finally:
        model.variance_scale.copy_(scale)
        model.train(was_training)
    squared = ((mean.numpy() - sets.targets) ** 2 / np.maximum(variance.numpy(), 1e-12)).sum(1)
    return float(np.quantile(squared, coverage)) / ellipse_radius_squared(coverage)

"""Sem-GAT training: `f3dsg train sem-gat` reproduces the shipped Sem-GAT weights from a seed."""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from typing import Any

import torch
from torch_geometric.loader import DataLoader
from tqdm import tqdm

from f3dsg.datasets import LabelledScene, RobotRunData, scene_sets
from f3dsg.errors import InvalidInputError
from f3dsg.evaluate.classification import classification_metrics
from f3dsg.graph import SAME_ROOM, SAME_WALL, TRAINING_K, build_proximity_graph, pair_labels
from f3dsg.models.loading import load_checkpoint, load_sem_gat
from f3dsg.models.sem_gat import SemGAT
from f3dsg.training import check_schedule, training_scenes


@dataclass(frozen=True)
class SemGATTraining:
    """Everything that determines the shipped Sem-GAT weights."""

    seed: int = 0
    synthetic_train_per_environment: int = 120
    synthetic_train_extra: dict[str, int] = field(
        default_factory=lambda: {"large-nonrect": 120, "mixed": 120, "l-shaped": 40, "eight-plane": 40}
    )
    """More training plans of the environments whose non-convex rooms are hardest."""
    synthetic_val_per_environment: int = 12
    r2v_train: int | None = None
    """R2V training plans to use (None: the whole training split)."""
    r2v_val: int | None = None
    thick_r2v_train: int | None = 0
    thick_r2v_val: int | None = 0
    """R2V training and validation plans that come again with walls 0.05–0.6 m thick (``datasets.R2V_WALL_RANGE``;
    None: all): R2V draws 0.12 m walls only."""
    r2v_scale_range: tuple[float, float] | None = None
    """The factor on the estimated scale of each of those thick-walled plans, drawn per plan
    (``datasets.R2V_SCALE_RANGE``; None: as estimated): R2V's rooms are small."""
    robot_runs: RobotRunData | None = field(default_factory=RobotRunData)
    """Robot runs whose map planes are training and validation scenes too (what a front end delivers)."""
    start: str | None = None
    """A Sem-GAT weights file to go on training from (its network, ``model`` ignored), kept if no epoch scores
    better on validation; None: from a random start."""
    k: int = TRAINING_K
    epochs: int = 36
    """Length of the cosine schedule: what fits the 64 / 96-wide model in about an hour on 2 cores."""
    patience: int = 40
    """Epochs without a better validation score before stopping: at least the schedule, since the validation
    score is noisy and the gains come late, as the cosine learning rate falls."""
    class_weight_power: float = 0.5
    """Class weights are the inverse class frequencies to this power: rare classes count more without
    drowning ``none`` (0.25 and 0.75 cost validation room IoU: ``docs/experiments.md``, Sem-GAT)."""
    batch_size: int = 2
    """Graphs per step: two take 1.3× less time per graph than one on 2 cores, which pays for the width."""
    learning_rate: float = 3e-3
    weight_decay: float = 1e-5
    threads: int = 2
    model: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of ``SemGAT`` (defaults when empty)."""

    def __post_init__(self) -> None:
        check_schedule(self)
        if self.r2v_scale_range is not None:
            low, high = self.r2v_scale_range
            if not (math.isfinite(low) and math.isfinite(high) and 0 < low <= high):
                raise InvalidInputError(f"r2v_scale_range must be a range 0 < low <= high, got {self.r2v_scale_range}")


def labelled_graphs(scenes: list[LabelledScene], k: int = TRAINING_K) -> list:
    """Proximity graphs built by the function inference uses (at ``k`` neighbours: Sem-GAT's 15 here;
    detection builds them at 25), each with pair labels ``y`` from the ground truth."""
    graphs = []
    for item in scenes:
        graph = build_proximity_graph(item.scene, k=k)
        graph.y = pair_labels(graph, item.scene)
        graphs.append(graph)
    return graphs


def class_weights(graphs, power: float) -> torch.Tensor:
    """Inverse-frequency weights raised to ``power`` (0: none, 1: balanced), normalised to mean 1."""
    counts = torch.bincount(torch.cat([g.y for g in graphs]), minlength=3).double().clamp(min=1)
    weights = (counts.sum() / (3 * counts)) ** power
    return (weights / weights.mean()).float()


def _forward(model: SemGAT, batch) -> torch.Tensor:
    return model(batch.x, batch.edge_index, batch.edge_attr, batch.pair_edges)


def _evaluate(model: SemGAT, graphs, weights: torch.Tensor) -> dict[str, Any]:
    model.eval()
    with torch.no_grad():
        logits = [_forward(model, g) for g in graphs]
    logits_all = torch.cat(logits)
    labels = torch.cat([g.y for g in graphs])
    loss = torch.nn.functional.cross_entropy(logits_all, labels, weight=weights).item()
    metrics = classification_metrics(logits_all.softmax(1).numpy(), labels.numpy())
    score = 0.5 * (metrics["same-room"]["f1"] + metrics["same-wall"]["f1"])
    return {"loss": loss, "score": score, "metrics": metrics}


def train_sem_gat(settings: SemGATTraining = SemGATTraining(), progress: bool = True) -> tuple[SemGAT, dict[str, Any]]:
    """Train Sem-GAT on synthetic and R2V training scenes, early-stopped on the validation score.

    The validation score is the mean of the same-room and same-wall F1; the best epoch's weights are
    returned with the history (losses, scores, timings); with ``settings.start``, training goes on from those
    weights, which come back unchanged (``best_epoch`` −1) if no epoch beats them.
    """
    torch.manual_seed(settings.seed)
    torch.set_num_threads(settings.threads)
    start = time.perf_counter()
    train_scenes, val_scenes = training_scenes(settings, progress)
    train_graphs = [g for g in labelled_graphs(train_scenes, settings.k) if g.y.numel()]
    val_graphs = [g for g in labelled_graphs(val_scenes, settings.k) if g.y.numel()]
    if not train_graphs or not val_graphs:
        raise InvalidInputError(
            f"nothing to train on: {len(train_graphs)} training and {len(val_graphs)} validation graphs"
        )
    data_seconds = time.perf_counter() - start

    weights = class_weights(train_graphs, settings.class_weight_power)
    if settings.start is None:
        model, best_score = SemGAT(edge_in=train_graphs[0].edge_attr.shape[1], **settings.model), -1.0
    else:
        model = load_sem_gat(settings.start)
        best_score = _evaluate(model, val_graphs, weights)["score"]
        start_training = load_checkpoint(settings.start).get("training")
    optimiser = torch.optim.AdamW(model.parameters(), lr=settings.learning_rate, weight_decay=settings.weight_decay)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, T_max=settings.epochs)
    loader = DataLoader(
        train_graphs,
        batch_size=settings.batch_size,
        shuffle=True,
        generator=torch.Generator().manual_seed(settings.seed),
    )
    history: dict[str, Any] = {"train_loss": [], "val_loss": [], "val_score": [], "epoch_seconds": []}
    best_state, best_epoch, stale, start_score = copy.deepcopy(model.state_dict()), -1, 0, best_score
    epochs = tqdm(range(settings.epochs), desc="Sem-GAT", unit="epoch", disable=not progress)
    for epoch in epochs:
        t0 = time.perf_counter()
        model.train()
        total, count = 0.0, 0
        for batch in loader:
            optimiser.zero_grad()
            loss = torch.nn.functional.cross_entropy(_forward(model, batch), batch.y, weight=weights)
            loss.backward()
            optimiser.step()
            total += loss.item() * batch.y.numel()
            count += batch.y.numel()
        scheduler.step()
        val = _evaluate(model, val_graphs, weights)
        history["train_loss"].append(total / count)
        history["val_loss"].append(val["loss"])
        history["val_score"].append(val["score"])
        history["epoch_seconds"].append(time.perf_counter() - t0)
        epochs.set_postfix(train=f"{total / count:.3f}", val=f"{val['loss']:.3f}", f1=f"{val['score']:.3f}")
        if val["score"] > best_score:
            best_state, best_score, best_epoch, stale = copy.deepcopy(model.state_dict()), val["score"], epoch, 0
        else:
            stale += 1
            if stale >= settings.patience:
                break
    model.load_state_dict(best_state)
    history.update(
        best_epoch=best_epoch,
        best_val_score=best_score,
        **({} if settings.start is None else {"start_val_score": start_score, "start_training": start_training}),
        data_seconds=data_seconds,
        total_seconds=time.perf_counter() - start,
        class_weights=weights.tolist(),
        train_graphs=len(train_graphs),
        val_graphs=len(val_graphs),
        train_pairs=int(sum(g.y.numel() for g in train_graphs)),
        train_pairs_by_class={
            name: int(sum((g.y == c).sum() for g in train_graphs))
            for c, name in ((0, "none"), (SAME_ROOM, "same-room"), (SAME_WALL, "same-wall"))
        },
    )
    return model, history


def sem_gat_test_sets(
    per_environment: int, k: int = TRAINING_K, r2v_limit: int | None = None, progress: bool = True
) -> dict[str, list]:
    """Labelled ``(graph, scene)`` test sets: one per reference environment, and the R2V test split at R2V's wall
    thickness, with thick walls (``r2v-thick``) and with thick walls at larger scales (``r2v-scaled``)."""
    sets = scene_sets("test", per_environment, r2v_limit, progress, thick_r2v=True)
    return {
        name: list(zip(labelled_graphs([LabelledScene(name, s) for s in scenes], k), scenes))
        for name, scenes in sets.items()
    }

"""SghsGnn training: `f3dsg train sghsgnn` reproduces the baseline's shipped same-room and same-wall classifiers.

Both learn from Sem-GAT's training data (synthetic plans with front-end faults, R2V plans, robot runs), each pair
of SghsGnn's graph labelled from the ground truth; each is early-stopped on its validation F1 at its threshold.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Any

import torch
from torch_geometric.loader import DataLoader
from tqdm import tqdm

from f3dsg.baselines.sghsgnn import ROOM_LOGIT, WALL_LOGIT, sghsgnn_graph
from f3dsg.datasets import LabelledScene, RobotRunData
from f3dsg.errors import InvalidInputError
from f3dsg.graph import SAME_ROOM, SAME_WALL, pair_labels
from f3dsg.models.sghsgnn import SghsGnn
from f3dsg.scene import CONCEPT_KINDS
from f3dsg.training import check_schedule, training_scenes

LABEL = {"room": SAME_ROOM, "wall": SAME_WALL}
THRESHOLD = {"room": ROOM_LOGIT, "wall": WALL_LOGIT}


@dataclass(frozen=True)
class SghsGnnTraining:
    """Everything that determines the shipped SghsGnn weights."""

    seed: int = 0
    synthetic_train_per_environment: int = 60
    synthetic_val_per_environment: int = 8
    r2v_train: int | None = None
    """R2V training plans (None: the whole training split)."""
    r2v_val: int | None = 100
    robot_runs: RobotRunData | None = field(
        default_factory=lambda: RobotRunData(train_per_environment=2, r2v_train=30, val_per_environment=1, r2v_val=10)
    )
    epochs: int = 30
    patience: int = 30
    """At least the cosine schedule: the validation F1 still rises as the learning rate falls."""
    batch_size: int = 4
    learning_rate: float = 3e-3
    weight_decay: float = 1e-5
    positive_weight_power: float = 0.5
    """Positive pairs weigh (negatives / positives) to this power in the loss: rare pairs count more."""
    threads: int = 2
    model: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of ``SghsGnn`` (defaults when empty)."""

    def __post_init__(self) -> None:
        check_schedule(self)


def sghsgnn_graphs(scenes: list[LabelledScene]) -> list:
    """SghsGnn graphs of ``scenes`` with the pair classes ``y`` from the ground truth (those with a pair)."""
    graphs = []
    for item in scenes:
        graph = sghsgnn_graph(item.scene)
        graph.y = pair_labels(graph, item.scene)
        if graph.y.numel():
            graphs.append(graph)
    return graphs


def _logits(model: SghsGnn, batch) -> torch.Tensor:
    return model(batch.x, batch.edge_index, batch.edge_attr, batch.pair_edges)


def pair_f1(model: SghsGnn, graphs, kind: str) -> dict[str, float]:
    """Precision, recall and F1 of ``kind`` pairs at the baseline's threshold over ``graphs``."""
    model.eval()
    with torch.no_grad():
        predicted = torch.cat([_logits(model, g) > THRESHOLD[kind] for g in graphs])
    truth = torch.cat([g.y == LABEL[kind] for g in graphs])
    hits = int((predicted & truth).sum())
    precision = hits / max(int(predicted.sum()), 1)
    recall = hits / max(int(truth.sum()), 1)
    return {"precision": precision, "recall": recall, "f1": 2 * precision * recall / max(precision + recall, 1e-12)}


def train_classifier(kind: str, train, val, settings: SghsGnnTraining, progress: bool = True):
    """One concept's classifier on labelled graphs; the best validation epoch's weights and the history."""
    torch.manual_seed(settings.seed)
    truth = torch.cat([g.y == LABEL[kind] for g in train]).float()
    positive_weight = ((len(truth) - truth.sum()) / truth.sum().clamp(min=1)) ** settings.positive_weight_power
    model = SghsGnn(**settings.model)
    optimiser = torch.optim.AdamW(model.parameters(), lr=settings.learning_rate, weight_decay=settings.weight_decay)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, T_max=settings.epochs)
    loader = DataLoader(
        train, batch_size=settings.batch_size, shuffle=True, generator=torch.Generator().manual_seed(settings.seed)
    )
    history: dict[str, Any] = {"train_loss": [], "val_f1": [], "epoch_seconds": []}
    best_state, best_f1, best_epoch, stale = None, -1.0, -1, 0
    epochs = tqdm(range(settings.epochs), desc=f"SghsGnn {kind}", unit="epoch", disable=not progress)
    for epoch in epochs:
        start = time.perf_counter()
        model.train()
        total, count = 0.0, 0
        for batch in loader:
            optimiser.zero_grad()
            loss = torch.nn.functional.binary_cross_entropy_with_logits(
                _logits(model, batch), (batch.y == LABEL[kind]).float(), pos_weight=positive_weight
            )
            loss.backward()
            optimiser.step()
            total += loss.item() * batch.y.numel()
            count += batch.y.numel()
        scheduler.step()
        f1 = pair_f1(model, val, kind)["f1"]
        history["train_loss"].append(total / count)
        history["val_f1"].append(f1)
        history["epoch_seconds"].append(time.perf_counter() - start)
        epochs.set_postfix(loss=f"{total / count:.3f}", f1=f"{f1:.3f}")
        if f1 > best_f1:
            best_state, best_f1, best_epoch, stale = copy.deepcopy(model.state_dict()), f1, epoch, 0
        else:
            stale += 1
            if stale >= settings.patience:
                break
    model.load_state_dict(best_state)
    history.update(best_epoch=best_epoch, best_val_f1=best_f1, positive_weight=float(positive_weight))
    return model.eval(), history


def train_sghsgnn(settings: SghsGnnTraining = SghsGnnTraining(), progress: bool = True) -> dict[str, tuple]:
    """Both classifiers: ``{kind: (model, history)}``."""
    torch.set_num_threads(settings.threads)
    start = time.perf_counter()
    train_scenes, val_scenes = training_scenes(settings, progress)
    train, val = sghsgnn_graphs(train_scenes), sghsgnn_graphs(val_scenes)
    if not train or not val:
        raise InvalidInputError(f"nothing to train on: {len(train)} training and {len(val)} validation graphs")
    data_seconds = time.perf_counter() - start
    out = {}
    for kind in CONCEPT_KINDS:
        model, history = train_classifier(kind, train, val, settings, progress)
        history.update(data_seconds=data_seconds, train_graphs=len(train), val_graphs=len(val))
        out[kind] = (model, history)
    return out

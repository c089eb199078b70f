"""Pair-classification metrics: per-class precision / recall / F1, confusion matrix, calibration."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from f3dsg.graph import CLASS_NAMES
from f3dsg.models.mc_dropout import MC_PASSES

CALIBRATION_BINS = 15


def confusion_matrix(predicted: np.ndarray, labels: np.ndarray, classes: int = 3) -> np.ndarray:
    """``(classes, classes)`` counts, rows = true class, columns = predicted class."""
    matrix = np.zeros((classes, classes), dtype=np.int64)
    np.add.at(matrix, (labels, predicted), 1)
    return matrix


def expected_calibration_error(probabilities: np.ndarray, labels: np.ndarray, bins: int = CALIBRATION_BINS) -> float:
    """ECE of the top-class confidence over equal-width bins (L1, weighted by bin size)."""
    if len(labels) == 0:
        return 0.0
    confidence = probabilities.max(axis=1)
    correct = probabilities.argmax(axis=1) == labels
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip(np.digitize(confidence, edges[1:-1]), 0, bins - 1)
    error = 0.0
    for b in range(bins):
        inside = which == b
        if inside.any():
            error += inside.mean() * abs(correct[inside].mean() - confidence[inside].mean())
    return float(error)


def classification_metrics(probabilities: np.ndarray, labels: np.ndarray) -> dict[str, Any]:
    """Per-class P/R/F1 and support, accuracy, ECE and the confusion matrix of ``(P, 3)`` probabilities."""
    predicted = probabilities.argmax(axis=1) if len(labels) else np.zeros(0, dtype=np.int64)
    matrix = confusion_matrix(predicted, labels)
    out: dict[str, Any] = {}
    for c, name in enumerate(CLASS_NAMES):
        tp = matrix[c, c]
        precision = tp / matrix[:, c].sum() if matrix[:, c].sum() else 0.0
        recall = tp / matrix[c, :].sum() if matrix[c, :].sum() else 0.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
        out[name] = {
            "precision": float(precision),
            "recall": float(recall),
            "f1": float(f1),
            "support": int(matrix[c, :].sum()),
        }
    out["accuracy"] = float(np.trace(matrix) / matrix.sum()) if matrix.sum() else 0.0
    out["ece"] = expected_calibration_error(probabilities, labels)
    out["confusion"] = matrix.tolist()
    return out


def monte_carlo_predictions(model, graphs, passes: int = MC_PASSES, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """MC-averaged probabilities ``(P, 3)`` and labels ``(P,)`` over labelled graphs (``graph.y``)."""
    probabilities, labels = [], []
    for k, graph in enumerate(graphs):
        probabilities.append(model.monte_carlo_probabilities(graph, passes=passes, seed=seed + k * passes).mean(0))
        labels.append(graph.y)
    if not probabilities:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    return torch.cat(probabilities).numpy(), torch.cat(labels).numpy()

"""The Sem-GAT training report: test-set metrics per environment and for R2V, curves, confusion matrices."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from f3dsg.evaluate.classification import CALIBRATION_BINS, classification_metrics, monte_carlo_predictions
from f3dsg.evaluate.result import markdown_table
from f3dsg.files import write_text
from f3dsg.graph import CLASS_NAMES, graph_recall
from f3dsg.models.mc_dropout import MC_PASSES
from f3dsg.plotting import save_figure
from f3dsg.scene import json_ready, write_json


def evaluate_test_sets(model, test_sets: dict[str, list], passes: int = MC_PASSES) -> dict[str, Any]:
    """Metrics of MC-averaged probabilities and the graph-recall ceiling for each named set of labelled graphs."""
    out = {}
    for name, items in test_sets.items():
        graphs = [g for g, _ in items]
        probabilities, labels = monte_carlo_predictions(model, graphs, passes=passes)
        metrics = classification_metrics(probabilities, labels)
        recalls = [graph_recall(g, scene) for g, scene in items]
        room_pairs = sum(r["same-room pairs"] for r in recalls)
        wall_pairs = sum(r["same-wall pairs"] for r in recalls)
        metrics["graph_recall"] = {
            "same-room": sum(r["same-room"] * r["same-room pairs"] for r in recalls) / max(room_pairs, 1),
            "same-wall": sum(r["same-wall"] * r["same-wall pairs"] for r in recalls) / max(wall_pairs, 1),
        }
        metrics["scenes"] = len(items)
        metrics["passes"] = passes
        out[name] = metrics
    return out


def selected_weights(history: dict[str, Any]) -> str:
    """Which weights the training kept: its best epoch, or the start that no epoch beat (``best_epoch`` −1)."""
    epochs = len(history["train_loss"])
    if history["best_epoch"] < 0:
        return f"the start kept (no epoch of {epochs} beat its validation score)"
    return f"best epoch {history['best_epoch'] + 1} of {epochs}"


def _plot_curves(history: dict[str, Any], path: Path) -> None:
    fig = Figure(figsize=(11, 4))
    ax_loss, ax_score = fig.subplots(1, 2)
    epochs = np.arange(1, len(history["train_loss"]) + 1)
    ax_loss.plot(epochs, history["train_loss"], label="train")
    ax_loss.plot(epochs, history["val_loss"], label="validation")
    ax_loss.set_xlabel("epoch")
    ax_loss.set_ylabel("weighted cross-entropy")
    ax_loss.legend()
    ax_score.plot(epochs, history["val_score"], color="tab:green")
    ax_score.axvline(history["best_epoch"] + 1, color="0.5", linestyle=":", label="selected (0: the start)")
    ax_score.set_xlabel("epoch")
    ax_score.set_ylabel("validation mean F1 (same-room, same-wall)")
    ax_score.legend()
    fig.tight_layout()
    save_figure(fig, path)


def _plot_confusions(results: dict[str, Any], path: Path) -> None:
    names = list(results)
    cols = 3
    rows = int(np.ceil(len(names) / cols))
    fig = Figure(figsize=(4 * cols, 3.6 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, name in zip(axes.flat, names):
        matrix = np.array(results[name]["confusion"], dtype=float)
        share = matrix / np.maximum(matrix.sum(axis=1, keepdims=True), 1)
        ax.imshow(share, vmin=0, vmax=1, cmap="Blues")
        for (r, c), value in np.ndenumerate(matrix):
            ax.text(
                c,
                r,
                f"{int(value)}\n{share[r, c]:.1%}",
                ha="center",
                va="center",
                fontsize=7,
                color="white" if share[r, c] > 0.6 else "black",
            )
        ax.set_xticks(range(3), CLASS_NAMES, fontsize=7)
        ax.set_yticks(range(3), CLASS_NAMES, fontsize=7)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("predicted", fontsize=7)
        ax.set_ylabel("true", fontsize=7)
    for ax in list(axes.flat)[len(names) :]:
        ax.axis("off")
    fig.tight_layout()
    save_figure(fig, path)


def _test_row(name: str, m: dict[str, Any]) -> list[str]:
    """A test set's cells: pair P / R / F1 per class, accuracy, ECE and the graph's recall."""
    room, wall = m["same-room"], m["same-wall"]
    return [
        name,
        f"{m['scenes']}",
        f"{room['precision']:.3f} / {room['recall']:.3f} / **{room['f1']:.3f}**",
        f"{wall['precision']:.3f} / {wall['recall']:.3f} / **{wall['f1']:.3f}**",
        f"{m['none']['f1']:.3f}",
        f"{m['accuracy']:.3f}",
        f"{m['ece']:.3f}",
        f"{m['graph_recall']['same-room']:.3f} / {m['graph_recall']['same-wall']:.3f}",
    ]


def write_report(
    results: dict[str, Any], history: dict[str, Any], settings: dict[str, Any], command: str, folder: str | Path
) -> Path:
    """``REPORT.md``, ``metrics.json``, ``curves.png`` and ``confusion.png`` in ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _plot_curves(history, folder / "curves.png")
    _plot_confusions(results, folder / "confusion.png")
    write_json(json_ready({"test": results, "history": history, "settings": settings}), folder / "metrics.json")
    lines = [
        "# Sem-GAT training report",
        "",
        f"Reproduce: `{command}` ({history['total_seconds'] / 60:.1f} min on this machine, "
        f"{settings['threads']} CPU threads; data {history['data_seconds']:.0f} s). "
        f"Training graphs: {history['train_graphs']} ({history['train_pairs']} pairs: "
        + ", ".join(f"{k} {v}" for k, v in history["train_pairs_by_class"].items())
        + f"), validation graphs: {history['val_graphs']}; {selected_weights(history)}, validation mean F1 "
        f"{history['best_val_score']:.3f}.",
        "",
        f"Test sets (never seen in training or model selection), MC-averaged over "
        f"{next(iter(results.values()))['passes']} dropout passes:",
        "",
        *markdown_table(
            [
                "test set",
                "scenes",
                "same-room P / R / F1",
                "same-wall P / R / F1",
                "none F1",
                "accuracy",
                "ECE",
                "graph recall room / wall",
            ],
            (_test_row(name, m) for name, m in results.items()),
        ),
    ]
    lines += [
        "",
        "F1 is measured over the pairs of the proximity graph; the graph recall is the share of ground-truth "
        "pairs that",
        "the graph contains at all (the ceiling of any pair classifier on it). "
        f"ECE: {CALIBRATION_BINS} equal-width bins of the",
        "top-class probability.",
        "",
        "![curves](curves.png)",
        "",
        "![confusion matrices](confusion.png)",
        "",
    ]
    path = folder / "REPORT.md"
    write_text(path, "\n".join(lines))
    return path

"""The SghsGnn training report: pair precision, recall and F1 of both classifiers on the test sets, and curves."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from f3dsg.evaluate.result import markdown_table
from f3dsg.files import write_text
from f3dsg.plotting import save_figure
from f3dsg.scene import CONCEPT_KINDS, json_ready, write_json


def _plot_curves(histories: dict[str, dict[str, Any]], path: Path) -> None:
    fig = Figure(figsize=(11, 4))
    ax_loss, ax_f1 = fig.subplots(1, 2)
    for kind, history in histories.items():
        epochs = np.arange(1, len(history["train_loss"]) + 1)
        ax_loss.plot(epochs, history["train_loss"], label=f"same-{kind}")
        ax_f1.plot(epochs, history["val_f1"], label=f"same-{kind}")
    ax_loss.set_xlabel("epoch")
    ax_loss.set_ylabel("weighted binary cross-entropy (train)")
    ax_f1.set_xlabel("epoch")
    ax_f1.set_ylabel("validation F1 at the threshold")
    for ax in (ax_loss, ax_f1):
        ax.legend()
    fig.tight_layout()
    save_figure(fig, path)


def write_sghsgnn_report(
    results: dict[str, dict[str, dict[str, float]]],
    histories: dict[str, dict[str, Any]],
    settings: dict[str, Any],
    command: str,
    folder: str | Path,
) -> Path:
    """``REPORT.md``, ``metrics.json`` and ``curves.png`` in ``folder``; ``results[set][kind]`` holds precision,
    recall and F1 of one classifier on one test set."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _plot_curves(histories, folder / "curves.png")
    write_json(json_ready({"test": results, "history": histories, "settings": settings}), folder / "metrics.json")
    first = next(iter(histories.values()))
    lines = [
        "# SghsGnn baseline training report",
        "",
        f"Reproduce: `{command}` (data {first['data_seconds']:.0f} s, then "
        + ", ".join(
            f"same-{k} {sum(h['epoch_seconds']) / 60:.1f} min, best epoch {h['best_epoch'] + 1}, "
            f"validation F1 {h['best_val_f1']:.3f}"
            for k, h in histories.items()
        )
        + f"; {first['train_graphs']} training and {first['val_graphs']} validation graphs, "
        f"{settings['threads']} CPU threads).",
        "",
        "Pairs of SghsGnn's 15-NN graph on the test sets (never seen in training or model selection), each "
        "classifier at its threshold:",
        "",
        *markdown_table(
            ["test set", *(f"same-{k} P / R / F1" for k in CONCEPT_KINDS)],
            (
                [
                    name,
                    *(f"{m[k]['precision']:.3f} / {m[k]['recall']:.3f} / **{m[k]['f1']:.3f}**" for k in CONCEPT_KINDS),
                ]
                for name, m in results.items()
            ),
        ),
    ]
    lines += ["", "![training curves](curves.png)", ""]
    write_text(folder / "REPORT.md", "\n".join(lines))
    return folder / "REPORT.md"

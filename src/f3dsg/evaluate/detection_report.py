"""The detection report: room and wall plane-IoU per reference environment and on R2V, against the
geometric baseline, broken down by room complexity, plus the online replay."""

from __future__ import annotations

import statistics
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from tqdm import tqdm

from f3dsg.baselines import geometric_concepts
from f3dsg.concepts import DetectionSettings, detect
from f3dsg.concepts.location import Locator
from f3dsg.datasets import DRAW_SEED_STRIDE
from f3dsg.evaluate.detection import EntityMetrics, evaluate_graph
from f3dsg.evaluate.replay import replay
from f3dsg.evaluate.result import markdown_table
from f3dsg.files import write_text
from f3dsg.plotting import save_figure
from f3dsg.scene import json_ready, write_json


def detection_metrics(
    model, sets: dict[str, list], settings: DetectionSettings = DetectionSettings(), progress: bool = True
) -> dict:
    """Learned and baseline metrics summed over each named list of scenes."""
    out, locator = {}, Locator(passes=settings.passes)
    for name, scenes in sets.items():
        learned = (EntityMetrics(), EntityMetrics())
        baseline = (EntityMetrics(), EntityMetrics())
        for scene in tqdm(scenes, desc=f"detect {name}", unit="scene", disable=not progress):
            evaluate_graph(scene, detect(scene, model, settings, locator), *learned)
            evaluate_graph(scene, geometric_concepts(scene), *baseline)
        out[name] = {
            "scenes": len(scenes),
            "rooms": learned[0],
            "walls": learned[1],
            "baseline_rooms": baseline[0],
            "baseline_walls": baseline[1],
        }
    return out


ENTITIES = ("rooms", "walls", "baseline_rooms", "baseline_walls")


def pooled_draws(draws: list[dict]) -> dict:
    """``detection_metrics`` of several front-end draws of the same test sets as one: each set's counts summed over
    the draws, with their number (``draws``) and each draw's room and wall IoU (``draw_iou``). One draw of a plan
    is one sample of what a front end misses: the R2V test rooms IoU varies by 0.005–0.007 (sd) from draw to draw."""
    out = {}
    for name, first in draws[0].items():
        pooled = {entity: EntityMetrics() for entity in ENTITIES}
        for draw in draws:
            for entity in ENTITIES:
                pooled[entity].add(draw[name][entity])
        out[name] = {
            "scenes": first["scenes"],
            **pooled,
            "draws": len(draws),
            "draw_iou": {entity: [draw[name][entity].total.iou for draw in draws] for entity in ("rooms", "walls")},
        }
    return out


def replay_metrics(
    model, sets: dict[str, list], per_set: int = 2, settings: DetectionSettings = DetectionSettings()
) -> dict:
    """Community variance with and without stabilization, and steps for a room to appear, per set."""
    out = {}
    for name, scenes in tqdm(sets.items(), desc="replay", unit="set"):
        runs = [replay(model, scene, seed=k, settings=settings) for k, scene in enumerate(scenes[:per_set])]
        delays = [d for r in runs for d in r.steps_to_appear]
        out[name] = {
            "steps": statistics.mean(r.steps for r in runs),
            "variance_stabilized": statistics.mean(r.variance_stabilized for r in runs),
            "variance_unstabilized": statistics.mean(r.variance_unstabilized for r in runs),
            "median_steps_to_appear": statistics.median(delays) if delays else None,
            "rooms_never_appeared": sum(r.rooms_never_appeared for r in runs),
        }
    return out


def _plot_by_planes(results: dict, path: Path) -> None:
    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    for name, m in results.items():
        sizes = sorted(k for k in m["rooms"].by_size if k <= 14)
        ax.plot(sizes, [m["rooms"].by_size[k].iou for k in sizes], marker="o", label=name)
    ax.set_xlabel("planes of the ground-truth room")
    ax.set_ylabel("room plane-IoU")
    ax.set_ylim(0, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, path)


def _mean_and_sd(values: list[float]) -> str:
    return f"{np.mean(values):.3f} ± {np.std(values, ddof=1):.3f}"


def write_detection_report(
    results: dict, replays: dict, settings: DetectionSettings, command: str, folder: str | Path
) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _plot_by_planes(results, folder / "iou_by_room_planes.png")
    plain = {
        name: {k: (v.as_dict() if isinstance(v, EntityMetrics) else v) for k, v in m.items()}
        for name, m in results.items()
    }
    write_json(
        json_ready({"detection": plain, "replay": replays, "settings": settings.__dict__}), folder / "metrics.json"
    )
    draws = max(m.get("draws", 1) for m in results.values())
    by_draw = ["rooms IoU by draw, mean ± sd", "walls IoU by draw, mean ± sd"] if draws > 1 else []
    lines = [
        "# Detection report",
        "",
        f"Reproduce: `{command}`. Settings: {settings.__dict__}. "
        "Test scenes only (synthetic test seeds, R2V test split),",
        "corrupted as a front end would see them. Plane-level metrics, one-to-one (Hungarian) matching.",
        *(
            [
                f"Each test plan under {draws} draws of the front end (draw d: corruption seeds shifted by "
                f"d × {DRAW_SEED_STRIDE:,}), counted together."
            ]
            if draws > 1
            else []
        ),
        "",
        *markdown_table(
            [
                "test set",
                "scenes",
                "rooms P / R / **IoU**",
                "walls P / R / **IoU**",
                "baseline rooms IoU",
                "baseline walls IoU",
                *by_draw,
            ],
            (
                [
                    name,
                    f"{m['scenes']}",
                    *(
                        f"{c.precision:.3f} / {c.recall:.3f} / **{c.iou:.3f}**"
                        for c in (m["rooms"].total, m["walls"].total)
                    ),
                    f"{m['baseline_rooms'].total.iou:.3f}",
                    f"{m['baseline_walls'].total.iou:.3f}",
                    *(_mean_and_sd(m["draw_iou"][entity]) for entity in ("rooms", "walls") if by_draw),
                ]
                for name, m in results.items()
            ),
        ),
    ]
    lines += [
        "",
        "Room IoU by the ground-truth room's number of planes: ![by planes](iou_by_room_planes.png)",
        "",
        "## Online replay (exploration order, a few planes per step)",
        "",
        *markdown_table(
            [
                "set",
                "steps",
                "community variance, stabilized",
                "unstabilized",
                "median steps for a room to appear",
                "rooms never appeared",
            ],
            (
                [
                    name,
                    f"{r['steps']:.0f}",
                    f"{r['variance_stabilized']:.2f}",
                    f"{r['variance_unstabilized']:.2f}",
                    f"{r['median_steps_to_appear']}",
                    f"{r['rooms_never_appeared']}",
                ]
                for name, r in replays.items()
            ),
        ),
    ]
    path = folder / "REPORT.md"
    write_text(path, "\n".join(lines) + "\n")
    return path

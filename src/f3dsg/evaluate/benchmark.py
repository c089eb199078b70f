"""Benchmarks reported in the README (measured, never asserted by a test)."""

from __future__ import annotations

import dataclasses
import statistics
import time
from typing import Any, Callable

from tqdm import tqdm


def _timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def benchmark_floorplan(rooms: int = 200, repeat: int = 5, environment: str = "dense-office") -> dict[str, Any]:
    """Median seconds to generate a plan of ``rooms`` rooms and to derive its planes and ground truth."""
    from f3dsg.corruption import corrupt
    from f3dsg.floorplan import derive_scene
    from f3dsg.floorplan.synthetic import ENVIRONMENTS, generate_floorplan

    config = dataclasses.replace(ENVIRONMENTS[environment].config, rooms=rooms)
    times: dict[str, list[float]] = {"generate": [], "derive": [], "corrupt": []}
    sizes = []
    for seed in tqdm(range(repeat), desc=f"{environment}, {rooms} rooms", unit="plan"):
        plan, t_gen = _timed(lambda: generate_floorplan(environment, seed=seed, config=config))
        scene, t_der = _timed(lambda: derive_scene(plan))
        _, t_cor = _timed(lambda: corrupt(scene, ENVIRONMENTS[environment].corruption, seed=seed))
        times["generate"].append(t_gen)
        times["derive"].append(t_der)
        times["corrupt"].append(t_cor)
        sizes.append(scene.summary())
    median = {k: statistics.median(v) for k, v in times.items()}
    total = statistics.median(g + d for g, d in zip(times["generate"], times["derive"]))
    rooms_found = statistics.median(s["rooms"] for s in sizes)
    planes = statistics.median(s["planes"] for s in sizes)
    text = (
        f"{environment}, {rooms_found:.0f} rooms, {planes:.0f} planes (median of {repeat}): "
        f"generate {median['generate']:.3f} s, derive planes + ground truth {median['derive']:.3f} s, "
        f"generate + convert {total:.3f} s, corrupt {median['corrupt']:.3f} s"
    )
    return {"environment": environment, "rooms": rooms_found, "planes": planes, "median_s": median,
            "generate_and_convert_s": total, "text": text}

"""Keeping freed memory in the process and the cyclic collector off what lives as long as it, for long runs on a CPU.

glibc serves large allocations by a fresh ``mmap`` and unmaps them when freed, so each batched MC forward
(temporaries of several to a hundred MB) page-faults all of them back in. With mmap off (``M_MMAP_MAX`` 0)
and high trim thresholds, freed blocks stay in the heap for the next forward, as PyTorch's CPU tuning guide
gets by preloading jemalloc or tcmalloc. The CLI does this at start; a library user who runs many
detections in one process can call ``keep_freed_memory()`` once. Measured gains: ``docs/experiments.md``
(Sem-GAT speed).

After torch, PyG, scipy, GTSAM and f3dsg are imported a process holds some 400,000 objects that live as long as
it does, and each of Python's full (generation 2) collections walks them all: 0.21 s on this machine, once every 9–18
online steps on a 1,000-plane map and every 3 on 5,000 planes, whose steps make tens of thousands of objects that
outlive their step (the concepts of every track). ``spare_loaded_objects()`` moves the objects alive when it is
called out of the collector's reach (``gc.freeze``), so a full collection walks only what came after (14 ms). A
step on a 5,000-plane map also makes and drops some 40,000 small containers (pairs, rooms, walls, keys), and
Python's young collection every 700 net allocations ran 60 times a step with 6 older ones (20 ms of a 270 ms
step); every 5,000, 5 a step (5 ms) for 50 MB more at the peak. With the tracks and the carried rooms and walls
in arrays, a step's containers alive at once stay under 20,000 (a step keeps some 400 more than it frees), so at
``YOUNG_COLLECTION_THRESHOLD`` one young collection comes every few dozen steps (over 60 steps of 10 changed planes
on 5,186: 1 of 55 ms against 89 young and older ones, 8.5 ms a step, at 5,000), at the same peak memory. The CLI
calls it before the commands that run detectors over many steps; a library user can call it once after loading.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc

M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_MAX = -1, -2, -4
"""``mallopt`` parameters (glibc ``malloc.h``)."""
TRIM_THRESHOLD = 1 << 30
TOP_PAD = 512 << 20
YOUNG_COLLECTION_THRESHOLD = 20_000
"""Net container allocations between two young collections once loaded objects are spared (Python's is 700)."""


def keep_freed_memory() -> bool:
    """Tell glibc to keep and reuse freed blocks; False where libc is not glibc (nothing changed) or one of the
    settings was refused (those before it stay set)."""
    name = ctypes.util.find_library("c")
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    return all(
        mallopt(option, value) == 1
        for option, value in ((M_MMAP_MAX, 0), (M_TRIM_THRESHOLD, TRIM_THRESHOLD), (M_TOP_PAD, TOP_PAD))
    )


def spare_loaded_objects() -> int:
    """Leave every object alive now out of the cyclic collector's full collections, and collect the young ones
    every ``YOUNG_COLLECTION_THRESHOLD`` allocations; returns how many objects that spares. They are still freed
    by reference counting when they die; only reference cycles among them are no longer collected, so call it
    once, after loading, not in a loop."""
    gc.set_threshold(YOUNG_COLLECTION_THRESHOLD, *gc.get_threshold()[1:])
    gc.freeze()
    return gc.get_freeze_count()

"""Keeping freed memory in the process, for fast repeated Monte-Carlo forwards on a CPU.

glibc serves large allocations (above a threshold that starts at 128 kB and can rise to no more than
32 MB) by a fresh ``mmap`` and unmaps them when freed, so each batched MC forward (M copies of every
edge: temporaries of several MB, 40–130 MB on 1,000 planes at k = 25 with the former 32 / 48 Sem-GAT)
page-faults all of them back in; at 1,000 planes that costs a third of the forward. With mmap off
(``M_MMAP_MAX`` 0) and high trim thresholds, freed blocks stay in the heap for the next forward, as
PyTorch's CPU tuning guide gets by preloading jemalloc or tcmalloc: at k = 25, a 1,000-plane forward
page-faults 55 k times with a 32 MB mmap threshold and 0–5 k times (while the heap still grows) with
mmap off, 734 → 644 ms. The CLI does this at start; a library user who runs many detections in one
process can call ``keep_freed_memory()`` once.
"""

from __future__ import annotations

import ctypes
import ctypes.util

M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_MAX = -1, -2, -4
"""``mallopt`` parameters (glibc ``malloc.h``)."""
TRIM_THRESHOLD = 1 << 30
TOP_PAD = 512 << 20


def keep_freed_memory() -> bool:
    """Tell glibc to keep and reuse freed blocks; False where libc is not glibc (nothing changed) or one of the
    settings was refused (those before it stay set)."""
    name = ctypes.util.find_library("c")
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    return all(mallopt(option, value) == 1 for option, value in
               ((M_MMAP_MAX, 0), (M_TRIM_THRESHOLD, TRIM_THRESHOLD), (M_TOP_PAD, TOP_PAD)))

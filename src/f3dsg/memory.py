"""Keeping freed memory in the process, for fast repeated Monte-Carlo forwards on a CPU.

glibc serves large allocations by a fresh ``mmap`` and unmaps them when freed, so each batched MC forward
(temporaries of several to a hundred MB) page-faults all of them back in. With mmap off (``M_MMAP_MAX`` 0)
and high trim thresholds, freed blocks stay in the heap for the next forward, as PyTorch's CPU tuning guide
gets by preloading jemalloc or tcmalloc. The CLI does this at start; a library user who runs many
detections in one process can call ``keep_freed_memory()`` once. Measured gains: ``docs/experiments.md``
(Sem-GAT speed).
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
    return all(
        mallopt(option, value) == 1
        for option, value in ((M_MMAP_MAX, 0), (M_TRIM_THRESHOLD, TRIM_THRESHOLD), (M_TOP_PAD, TOP_PAD))
    )

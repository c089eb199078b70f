"""Keeping freed memory in the process, for fast repeated Monte-Carlo forwards on a CPU.

glibc serves large allocations (above a threshold that starts at 128 kB) by a fresh ``mmap`` and unmaps
them when freed, so each batched MC forward (M copies of every edge: tensors of several MB) page-faults
all its temporaries back in, and at 1,000 planes that costs a third of the forward. Raising the mmap
and trim thresholds keeps freed blocks in the heap for the next forward, as PyTorch's CPU tuning guide
gets by preloading jemalloc or tcmalloc. The threshold cannot exceed 32 MB, and on the detection graph
(k = 25) a 1,000-plane forward holds temporaries of 40–130 MB, so mmap is switched off altogether
(``M_MMAP_MAX`` 0): 55 k page faults per forward → 0, 734 → 652 ms. The CLI does this at start; a library user who runs many detections in one
process can call ``keep_freed_memory()`` once.
"""

from __future__ import annotations

import ctypes
import ctypes.util

M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD, M_MMAP_MAX = -1, -2, -3, -4
"""``mallopt`` parameters (glibc ``malloc.h``)."""
MMAP_THRESHOLD = 32 << 20
"""glibc's largest mmap threshold (64-bit): blocks up to 32 MB come from the heap and are reused."""
TRIM_THRESHOLD = 1 << 30
TOP_PAD = 512 << 20


def keep_freed_memory() -> bool:
    """Tell glibc to keep and reuse freed blocks; False (and nothing changed) where libc is not glibc."""
    name = ctypes.util.find_library("c")
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    return all(mallopt(option, value) == 1 for option, value in
               ((M_MMAP_THRESHOLD, MMAP_THRESHOLD), (M_MMAP_MAX, 0), (M_TRIM_THRESHOLD, TRIM_THRESHOLD), (M_TOP_PAD, TOP_PAD)))

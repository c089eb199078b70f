"""Process memory for long runs: freed blocks kept in the heap, loaded objects out of the collector's reach."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

from f3dsg.memory import YOUNG_COLLECTION_THRESHOLD


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt is glibc's")
def test_freed_memory_is_kept_under_glibc():
    """Freed 96 MB blocks (above glibc's largest mmap threshold) are reused: once the heap has room,
    touching one again costs no page faults, where plain glibc unmaps and faults it back every time."""
    probe = """
import resource, sys, torch
from f3dsg.memory import keep_freed_memory
assert sys.argv[1] == "plain" or keep_freed_memory() is True
faults = []
for _ in range(12):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    torch.ones(24 << 20)
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(*faults)
"""
    faults = {
        mode: [
            int(f)
            for f in subprocess.run(
                [sys.executable, "-c", probe, mode], capture_output=True, text=True, check=True
            ).stdout.split()
        ]
        for mode in ("plain", "kept")
    }
    assert min(faults["plain"]) > 10_000, faults
    assert min(faults["kept"]) < 100 and sum(faults["kept"]) < 0.6 * sum(faults["plain"]), faults


def test_spared_objects_leave_the_full_collections_and_new_cycles_are_still_collected():
    """After ``spare_loaded_objects`` the collector tracks only what came after (a full collection no longer
    walks torch's objects); a reference cycle made later is still collected, and a spared object is still freed
    when its last reference goes."""
    probe = """
import gc, weakref, torch
from f3dsg.memory import spare_loaded_objects
class Node: pass
kept = Node()
before = len(gc.get_objects())
spared = spare_loaded_objects()
after = len(gc.get_objects())
cycle = Node(); cycle.me = cycle; made_later = weakref.ref(cycle); del cycle
gc.collect()
gone = weakref.ref(kept); del kept
print(before, spared, after, made_later() is None, gone() is None, gc.get_threshold()[0])
"""
    before, spared, after, later_collected, spared_freed, young = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    ).stdout.split()
    assert int(spared) >= int(before) > 100_000 and int(after) < 1_000, (before, spared, after)
    assert later_collected == "True" and spared_freed == "True" and int(young) == YOUNG_COLLECTION_THRESHOLD

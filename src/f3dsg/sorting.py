"""Distinct values and groups of large integer arrays."""

from __future__ import annotations

import numpy as np


def sorted_unique(values: np.ndarray) -> np.ndarray:
    """``np.unique`` of a 1-D array, by one sort and a comparison of neighbours: numpy 2.4's ``np.unique`` hashes
    first and took 70 ms on the 260,000 pair codes of a 5,000-plane graph, where this takes 3 ms."""
    ordered = np.sort(np.asarray(values).ravel())
    if len(ordered) < 2:
        return ordered
    return ordered[np.concatenate([[True], ordered[1:] != ordered[:-1]])]


def rows_of_sets(batch: np.ndarray, sets: int) -> list[np.ndarray]:
    """The rows of each of ``sets`` sets that ``batch (N,)`` names, in row order within a set (an empty array for a
    set with none)."""
    batch = np.asarray(batch)
    order = np.argsort(batch, kind="stable")
    bounds = np.searchsorted(batch[order], np.arange(sets + 1))
    return [order[bounds[b] : bounds[b + 1]] for b in range(sets)]

"""Distinct values of large integer arrays."""

from __future__ import annotations

import numpy as np


def sorted_unique(values: np.ndarray) -> np.ndarray:
    """``np.unique`` of a 1-D array, by one sort and a comparison of neighbours: numpy 2.4's ``np.unique`` hashes
    first and took 70 ms on the 260,000 pair codes of a 5,000-plane graph, where this takes 3 ms."""
    ordered = np.sort(np.asarray(values).ravel())
    if len(ordered) < 2:
        return ordered
    return ordered[np.concatenate([[True], ordered[1:] != ordered[:-1]])]

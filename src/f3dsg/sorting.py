"""Distinct values and groups of large integer arrays, and objects in arrays for gathers by index."""

from __future__ import annotations

import numpy as np


def sorted_unique(values: np.ndarray) -> np.ndarray:
    """``np.unique`` of a 1-D array, by one sort and a comparison of neighbours: numpy 2.4's ``np.unique`` hashes
    first and took 70 ms on the 260,000 pair codes of a 5,000-plane graph, where this takes 3 ms."""
    ordered = np.sort(np.asarray(values).ravel())
    if len(ordered) < 2:
        return ordered
    return ordered[np.concatenate([[True], ordered[1:] != ordered[:-1]])]


def grouped(rows: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``rows`` ordered by their ``labels`` (stably: in row order within a label), their labels in that order, and
    where each label's run starts among them."""
    order = np.argsort(labels, kind="stable")
    rows, labels = rows[order], labels[order]
    starts = np.flatnonzero(np.concatenate([[True], labels[1:] != labels[:-1]])) if len(rows) else order
    return rows, labels, starts


def rows_of_sets(batch: np.ndarray, sets: int) -> list[np.ndarray]:
    """The rows of each of ``sets`` sets that ``batch (N,)`` names, in row order within a set (an empty array for a
    set with none)."""
    batch = np.asarray(batch)
    order = np.argsort(batch, kind="stable")
    bounds = np.searchsorted(batch[order], np.arange(sets + 1))
    return [order[bounds[b] : bounds[b + 1]] for b in range(sets)]


def rows_of_ids(ids: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """The row in ``ids (N,)`` (distinct) of each of ``wanted`` (any shape), −1 where it is not there: one sort of
    ``ids``, the rest vectorised."""
    ids, wanted = np.asarray(ids, dtype=np.int64), np.asarray(wanted, dtype=np.int64)
    if not len(ids):
        return np.full(wanted.shape, -1)
    if np.all(ids[1:] > ids[:-1]):  # already in order (a step's planes and pairs mostly keep theirs): no sort
        at = np.minimum(np.searchsorted(ids, wanted), len(ids) - 1)
    else:
        order = np.argsort(ids)
        at = order[np.minimum(np.searchsorted(ids, wanted, sorter=order), len(order) - 1)]
    return np.where(ids[at] == wanted, at, -1)


def changed_rows(ids: np.ndarray, values: np.ndarray, before_ids: np.ndarray, before_values: np.ndarray) -> np.ndarray:
    """Which rows ``(N,)`` of ``ids (N,)`` with ``values (N, F)`` are new or changed against ``before_ids`` with
    ``before_values``."""
    was = rows_of_ids(before_ids, ids)
    changed = was < 0
    changed[~changed] = np.any(before_values[was[~changed]] != values[~changed], axis=1)
    return changed


def object_array(items) -> np.ndarray:
    """``items`` (a sized sequence) as a 1-D object array, one item per element (``np.array`` would make rows of
    tuples or sets), for gathers and scatters by index at C speed."""
    return np.fromiter(items, dtype=object, count=len(items))

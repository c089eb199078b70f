"""Temporal stabilization: communities matched to tracks over time, with hit/miss rules and EMA confidence.

At each step the current communities are matched one-to-one to the live tracks (Hungarian assignment
on IoU, a match needs IoU ≥ ``tau_j``); a track that missed a few steps can still be matched. A new
track is tentative until it has ``confirm_hits`` hits, and is retired after more than ``max_misses``
misses in a row. Its confidence follows ``q_t = β·q_{t−1} + (1 − β)·q'_t`` (``q'_t = 0`` on a miss),
and it is a node while it is confirmed and ``q_t > tau_sn``. Track ids never change or get reused.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from f3dsg.errors import InvalidInputError, checked_count
from f3dsg.sorting import object_array


@dataclass(frozen=True)
class TrackerSettings:
    """The defaults were chosen by ``f3dsg tune --what tracker --per-environment 3 --r2v 20`` on validation replays
    (``evaluate.tuning.tune_tracker``): best room + wall plane-IoU over the replay steps, ties to the least
    community variance."""

    tau_j: float = 0.1
    """Least IoU between a community and a track to match."""
    confirm_hits: int = 2
    """Hits before a tentative track can become a node (from 2 on, a community seen once never does)."""
    max_misses: int = 2
    """Misses in a row that a track survives; one more retires it (0 retires it at its first miss, as the
    unstabilized baseline does; the tuning grid starts at 1, so that a room missed for one step keeps its id)."""
    beta: float = 0.75
    """Weight of the past in the confidence EMA."""
    tau_sn: float = 0.3
    """Least EMA confidence for a confirmed track to be a node (on validation replays the gates 0–0.3 tie on
    IoU, and 0.3 has the least variance)."""

    def __post_init__(self) -> None:
        if not 0.0 < self.tau_j <= 1.0:
            raise InvalidInputError(
                f"tau_j must lie in (0, 1] (at 0 a community matches a track it shares no plane with), got {self.tau_j}"
            )
        checked_count(self.confirm_hits, "confirm_hits")
        checked_count(self.max_misses, "max_misses", least=0)
        if not 0.0 <= self.beta < 1.0:
            raise InvalidInputError(f"beta must lie in [0, 1) (at 1 a confidence never moves), got {self.beta}")
        if not 0.0 <= self.tau_sn < 1.0:
            raise InvalidInputError(f"tau_sn must lie in [0, 1), got {self.tau_sn}")


@dataclass(frozen=True)
class Track:
    """One track as the tracker holds it at the time it is asked (``CommunityTracker.tracks`` and ``nodes``)."""

    id: int
    members: frozenset[int]
    confidence: float
    hits: int = 1
    misses: int = 0
    payload: object = None
    """Whatever the caller attaches to the latest observation (e.g. a wall's centroid)."""


def iou(a: frozenset, b: frozenset) -> float:
    union = len(a | b)
    return len(a & b) / union if union else 0.0


def assignment(communities: list[frozenset], tracks: list[frozenset]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The one-to-one pairs of greatest total IoU among those sharing a plane, as arrays of community rows, track
    rows and IoU.

    The dense assignment's optimum, found faster on a large map: a community equal to a track is matched to it
    first (an optimum holds such a pair, since 1 − IoU is a metric), and the rest is solved per connected
    component of the community–track pairs that share a plane (pairs that share nothing add nothing)."""
    track_of = {members: k for k, members in enumerate(tracks)}  # the last of equal tracks
    equal = np.array([track_of.get(members, -1) for members in communities], dtype=np.int64)
    seen = np.flatnonzero(equal >= 0)
    _, at = np.unique(equal[seen], return_index=True)
    matched = seen[np.sort(at)]  # the first community equal to each track
    unmatched = np.ones(len(communities), dtype=bool)
    unmatched[matched] = False
    free = np.ones(len(tracks), dtype=bool)
    free[equal[matched]] = False
    tracks_of: dict[int, list[int]] = {}
    for k in np.flatnonzero(free).tolist():
        for plane in tracks[k]:
            tracks_of.setdefault(plane, []).append(k)
    rows, cols, weights = [], [], []
    for r in np.flatnonzero(unmatched).tolist():
        members = communities[r]
        for k in sorted({k for plane in members for k in tracks_of.get(plane, ())}):
            rows.append(r)
            cols.append(k)
            weights.append(iou(members, tracks[k]))
    out = [(matched, equal[matched], np.ones(len(matched)))]
    if rows:
        rows, cols, weights = np.array(rows), np.array(cols), np.array(weights)
        size = len(communities) + len(tracks)
        edges = coo_matrix((np.ones(len(rows)), (rows, len(communities) + cols)), shape=(size, size))
        _, component = connected_components(edges, directed=False)
        of_pair = component[rows]
        alone = np.bincount(of_pair)[of_pair] == 1  # a community and a track that overlap nothing else
        out.append((rows[alone], cols[alone], weights[alone]))
        shared = np.flatnonzero(~alone)
        order = shared[np.argsort(of_pair[shared], kind="stable")]
        for group in np.split(order, np.flatnonzero(np.diff(of_pair[order])) + 1) if len(order) else ():
            local_rows, row_at = np.unique(rows[group], return_inverse=True)
            local_cols, col_at = np.unique(cols[group], return_inverse=True)
            block = np.zeros((len(local_rows), len(local_cols)))
            block[row_at, col_at] = weights[group]
            i, j = linear_sum_assignment(block, maximize=True)
            positive = block[i, j] > 0
            out.append((local_rows[i[positive]], local_cols[j[positive]], block[i, j][positive]))
    return tuple(np.concatenate(parts).astype(dtype) for parts, dtype in zip(zip(*out), (np.int64, np.int64, float)))


@dataclass
class CommunityTracker:
    """The tracks as arrays, one row per track, oldest first: ids, EMA confidences, hits and misses in a row, and
    each track's latest members and payload in object arrays, so that a step updates thousands of tracks in a few
    array operations."""

    settings: TrackerSettings = field(default_factory=TrackerSettings)
    next_id: int = 0

    def __post_init__(self) -> None:
        self.ids = np.zeros(0, dtype=np.int64)
        self.confidence = np.zeros(0)
        self.hits = np.zeros(0, dtype=np.int64)
        self.misses = np.zeros(0, dtype=np.int64)
        self.members = object_array([])
        """Each track's latest members (``frozenset``)."""
        self.payloads = object_array([])

    def update(self, communities: list[tuple[frozenset[int], float, object]]) -> None:
        """Match this step's ``(members, confidence, payload)`` communities to the tracks and update them."""
        s = self.settings
        members, q, payloads = zip(*communities) if communities else ((), (), ())
        members, q, payloads = object_array(members), np.array(q, dtype=float), object_array(payloads)
        rows = cols = np.zeros(0, dtype=np.int64)
        if len(self.ids) and len(members):
            rows, cols, similarity = assignment(members, self.members)
            rows, cols = rows[similarity >= s.tau_j], cols[similarity >= s.tau_j]
        missed = np.ones(len(self.ids), dtype=bool)
        missed[cols] = False
        self.confidence[cols] = s.beta * self.confidence[cols] + (1 - s.beta) * q[rows]
        self.confidence[missed] *= s.beta
        self.hits[cols] += 1
        self.misses[cols] = 0
        self.misses[missed] += 1
        self.members[cols], self.payloads[cols] = members[rows], payloads[rows]
        alive = self.misses <= s.max_misses
        born = np.ones(len(members), dtype=bool)
        born[rows] = False
        born = np.flatnonzero(born)
        self.ids = np.concatenate([self.ids[alive], self.next_id + np.arange(len(born))])
        self.next_id += len(born)
        self.confidence = np.concatenate([self.confidence[alive], q[born]])
        self.hits = np.concatenate([self.hits[alive], np.ones(len(born), dtype=np.int64)])
        self.misses = np.concatenate([self.misses[alive], np.zeros(len(born), dtype=np.int64)])
        self.members = np.concatenate([self.members[alive], members[born]])
        self.payloads = np.concatenate([self.payloads[alive], payloads[born]])

    def node_rows(self) -> np.ndarray:
        """The rows of the tracks that are nodes now: confirmed (``confirm_hits``) and confident (``tau_sn``)."""
        return np.flatnonzero((self.hits >= self.settings.confirm_hits) & (self.confidence > self.settings.tau_sn))

    @property
    def tracks(self) -> list[Track]:
        """Every live track, as a snapshot."""
        return [self._track(k) for k in range(len(self.ids))]

    def nodes(self) -> list[Track]:
        """The tracks that are nodes now, as snapshots."""
        return [self._track(k) for k in self.node_rows().tolist()]

    def _track(self, k: int) -> Track:
        return Track(
            int(self.ids[k]),
            self.members[k],
            float(self.confidence[k]),
            int(self.hits[k]),
            int(self.misses[k]),
            self.payloads[k],
        )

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


@dataclass
class Track:
    id: int
    members: frozenset[int]
    confidence: float
    hits: int = 1
    misses: int = 0
    payload: object = None
    """Whatever the caller attaches to the latest observation (e.g. a wall's centroid)."""

    def is_node(self, settings: TrackerSettings) -> bool:
        return self.hits >= settings.confirm_hits and self.confidence > settings.tau_sn


def iou(a: frozenset, b: frozenset) -> float:
    union = len(a | b)
    return len(a & b) / union if union else 0.0


def assignment(communities: list[frozenset], tracks: list[frozenset]) -> list[tuple[int, int, float]]:
    """The one-to-one ``(community, track, IoU)`` pairs of greatest total IoU among those sharing a plane.

    The dense assignment's optimum, found faster on a large map: a community equal to a track is matched to it
    first (an optimum holds such a pair, since 1 − IoU is a metric), and the rest is solved per connected
    component of the community–track pairs that share a plane (pairs that share nothing add nothing)."""
    same_members: dict[frozenset, list[int]] = {}
    for k, members in enumerate(tracks):
        same_members.setdefault(members, []).append(k)
    pairs, left, taken = [], [], set()
    for r, members in enumerate(communities):
        if same_members.get(members):
            k = same_members[members].pop()
            pairs.append((r, k, 1.0))
            taken.add(k)
        else:
            left.append(r)
    tracks_of: dict[int, list[int]] = {}
    for k, members in enumerate(tracks):
        if k not in taken:
            for plane in members:
                tracks_of.setdefault(plane, []).append(k)
    rows, cols, weights = [], [], []
    for r in left:
        members = communities[r]
        for k in sorted({k for plane in members for k in tracks_of.get(plane, ())}):
            rows.append(r)
            cols.append(k)
            weights.append(iou(members, tracks[k]))
    if not rows:
        return pairs
    rows, cols, weights = np.array(rows), np.array(cols), np.array(weights)
    size = len(communities) + len(tracks)
    edges = coo_matrix((np.ones(len(rows)), (rows, len(communities) + cols)), shape=(size, size))
    _, component = connected_components(edges, directed=False)
    of_pair = component[rows]
    alone = np.bincount(of_pair)[of_pair] == 1  # a community and a track that overlap nothing else
    pairs += zip(rows[alone].tolist(), cols[alone].tolist(), weights[alone].tolist())
    shared = np.flatnonzero(~alone)
    order = shared[np.argsort(of_pair[shared], kind="stable")]
    for group in np.split(order, np.flatnonzero(np.diff(of_pair[order])) + 1) if len(order) else ():
        local_rows, row_at = np.unique(rows[group], return_inverse=True)
        local_cols, col_at = np.unique(cols[group], return_inverse=True)
        block = np.zeros((len(local_rows), len(local_cols)))
        block[row_at, col_at] = weights[group]
        for i, j in zip(*linear_sum_assignment(block, maximize=True)):
            if block[i, j] > 0:
                pairs.append((int(local_rows[i]), int(local_cols[j]), float(block[i, j])))
    return pairs


@dataclass
class CommunityTracker:
    settings: TrackerSettings = field(default_factory=TrackerSettings)
    tracks: list[Track] = field(default_factory=list)
    next_id: int = 0

    def update(self, communities: list[tuple[frozenset[int], float, object]]) -> None:
        """Match this step's ``(members, confidence, payload)`` communities to the tracks and update them."""
        s = self.settings
        matched_tracks, matched_communities = set(), set()
        if self.tracks and communities:
            for r, c, similarity in assignment([c[0] for c in communities], [t.members for t in self.tracks]):
                if similarity >= s.tau_j:
                    track = self.tracks[c]
                    members, q, payload = communities[r]
                    track.members, track.payload = members, payload
                    track.confidence = s.beta * track.confidence + (1 - s.beta) * q
                    track.hits += 1
                    track.misses = 0
                    matched_tracks.add(c)
                    matched_communities.add(r)
        for k, track in enumerate(self.tracks):
            if k not in matched_tracks:
                track.misses += 1
                track.confidence *= s.beta
        self.tracks = [t for t in self.tracks if t.misses <= s.max_misses]
        for r, (members, q, payload) in enumerate(communities):
            if r not in matched_communities:
                self.tracks.append(Track(self.next_id, members, q, payload=payload))
                self.next_id += 1

    def nodes(self) -> list[Track]:
        """The tracks that are nodes now."""
        return [t for t in self.tracks if t.is_node(self.settings)]

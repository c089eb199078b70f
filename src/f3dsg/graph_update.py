"""The proximity graph kept up to date while planes are inserted, moved and removed: equal to a rebuild.

A step re-queries the k nearest neighbours only of the planes whose neighbourhood can have changed (a changed
plane among them or now within their reach, or a tie at their k-th neighbour, which a rebuilt tree may break
otherwise), the near pairs only of the changed planes, and the features only of the pairs that read a changed
plane: one of their own two, or those that a sight line of theirs crosses another number of times than before
(``graph.planes_crossed`` counts them). ``GraphChange`` says what changed, so that Sem-GAT redoes only the states
that read it (``models.sem_gat_states``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from f3dsg.geometry import segment_endpoints
from f3dsg.graph import (
    DETECTION_K,
    NEAR,
    PlaneGraph,
    boxes_meeting,
    near_pairs,
    neighbour_pairs,
    pair_features,
    plane_graph,
    planes_crossed,
    proximity_pairs,
    segment_boxes,
    sight_lines,
    sight_points,
    unique_pairs,
)
from f3dsg.sorting import rows_of_ids


@dataclass(frozen=True)
class GraphChange:
    """A graph and how it differs from the one before: ``node_from (N,)`` and ``pair_from (P,)`` give each node's
    row and each pair's index in the previous graph (−1: new, or, for a pair, its features changed), and
    ``edge_from (2P,)`` each directed edge's (−1 where its pair's is); ``node_to`` gives each previous node's row
    here (−1: gone); ``new_lengths (N,)`` marks the nodes whose input
    feature (the length) is new, ``touched (N,)`` those with
    an edge that is new, gone or changed, ``moved (N,)`` those whose centroid, normal or length is new (a
    pair's features are relative, so a pair can keep them while both its planes move)."""

    graph: PlaneGraph
    node_from: np.ndarray
    node_to: np.ndarray
    pair_from: np.ndarray
    edge_from: np.ndarray
    new_lengths: np.ndarray
    touched: np.ndarray
    moved: np.ndarray


@dataclass(frozen=True)
class _Planes:
    """One step's plane arrays with what the next step needs: each row's k + 1 nearest rows (itself among
    them), the distance of the farthest of them, whether the next one is as far, the near pairs, the pairs
    and their features."""

    ids: np.ndarray
    centroids: np.ndarray
    normals: np.ndarray
    lengths: np.ndarray
    neighbours: np.ndarray
    reach: np.ndarray
    tied: np.ndarray
    near: np.ndarray
    pairs: np.ndarray
    features: np.ndarray


class IncrementalGraph:
    """The proximity graph of ``k`` neighbours per plane over a sequence of plane sets."""

    def __init__(self, k: int = DETECTION_K) -> None:
        self.k = k
        self.last: _Planes | None = None

    def update(self, ids: np.ndarray, centroids: np.ndarray, normals: np.ndarray, lengths: np.ndarray) -> GraphChange:
        """The graph of planes ``ids (N,)`` with 2-D ``centroids (N, 2)``, ``normals (N, 2)`` and ``lengths (N,)``."""
        ids = np.asarray(ids, dtype=np.int64)
        n, old = len(ids), self.last
        if old is None or min(n, len(old.ids)) < self.k + 3:
            return self._rebuild(ids, centroids, normals, lengths, 0 if old is None else len(old.ids))
        node_from = rows_of_ids(old.ids, ids)
        known = node_from >= 0
        same = known.copy()
        same[known] = (
            np.all(old.centroids[node_from[known]] == centroids[known], axis=1)
            & np.all(old.normals[node_from[known]] == normals[known], axis=1)
            & (old.lengths[node_from[known]] == lengths[known])
        )
        moved = np.flatnonzero(~same)
        to_new = np.full(len(old.ids), -1)
        to_new[node_from[known]] = np.flatnonzero(known)
        kept_old = np.full(len(old.ids), -1)
        kept_old[node_from[same]] = np.flatnonzero(same)

        neighbours, reach, tied = self._neighbours(old, node_from, same, kept_old, moved, centroids)
        moved_near = near_pairs(centroids, normals, lengths, NEAR, rows=moved)
        near = unique_pairs(np.concatenate([_carried_pairs(old.near, kept_old)[0], moved_near]), n)
        pairs = neighbour_pairs(neighbours, near)
        previous, valid = _carried_pairs(old.pairs, kept_old)
        pair_from = rows_of_ids(previous[:, 0] * n + previous[:, 1], pairs[:, 0] * n + pairs[:, 1])
        pair_from[pair_from >= 0] = valid[pair_from[pair_from >= 0]]
        now = segment_endpoints(centroids[moved], normals[moved], lengths[moved])
        before = _old_segments(old, np.flatnonzero(kept_old < 0))
        p = len(old.pairs)
        fresh = np.flatnonzero((pair_from < 0) | _recounted(pairs, centroids, normals, lengths, now, before))
        width = old.features.shape[1]
        computed = pair_features(centroids, normals, lengths, pairs[fresh]).reshape(2, len(fresh), width)
        # a recounted pair whose counts stay at their cap keeps its features
        was = pair_from[fresh]
        forward, backward = _directions(old, kept_old, np.maximum(was, 0))
        unchanged = (was >= 0) & np.all(old.features[forward] == computed[0], axis=1)
        unchanged &= np.all(old.features[backward] == computed[1], axis=1)
        pair_from[fresh[~unchanged]] = -1
        fresh, computed = fresh[~unchanged], computed[:, ~unchanged]
        # every pair's features from the previous ones (np.take: several times numpy's fancy index), the fresh redone
        edge_from = np.concatenate(_directions(old, kept_old, np.maximum(pair_from, 0)))
        features = np.take(old.features, edge_from, axis=0)
        features[fresh], features[fresh + len(pairs)] = computed[0], computed[1]
        edge_from[np.concatenate([fresh, fresh + len(pairs)])] = -1
        reused = np.flatnonzero(pair_from >= 0)

        touched = np.zeros(n, dtype=bool)
        touched[pairs[fresh].ravel()] = True
        gone = np.ones(p, dtype=bool)
        gone[pair_from[reused]] = False
        ends = to_new[old.pairs[gone]].ravel()
        touched[ends[ends >= 0]] = True
        new_lengths = ~known
        new_lengths[known] = old.lengths[node_from[known]] != lengths[known]
        self.last = _Planes(ids, centroids, normals, lengths, neighbours, reach, tied, near, pairs, features)
        graph = plane_graph(ids, lengths, pairs, features)
        return GraphChange(graph, node_from, to_new, pair_from, edge_from, new_lengths, touched, ~same)

    def _neighbours(self, old: _Planes, node_from, same, kept_old, moved, centroids):
        """Each row's k + 1 nearest rows, re-queried where the previous answer may no longer hold."""
        n = len(centroids)
        neighbours = np.zeros((n, self.k + 1), dtype=np.int64)
        reach, tied = np.zeros(n), np.ones(n, dtype=bool)
        rows = np.flatnonzero(same)
        carried = kept_old[old.neighbours[node_from[rows]]]
        neighbours[rows] = carried
        reach[rows] = old.reach[node_from[rows]]
        tied[rows] = old.tied[node_from[rows]] | np.any(carried < 0, axis=1)
        stale = tied | ~same
        if len(moved):
            nearest, _ = cKDTree(centroids[moved]).query(centroids, k=1)
            stale |= nearest <= reach
        stale = np.flatnonzero(stale)
        neighbours[stale], reach[stale], tied[stale] = _nearest(cKDTree(centroids), centroids[stale], self.k)
        return neighbours, reach, tied

    def _rebuild(self, ids, centroids, normals, lengths, before: int) -> GraphChange:
        """The graph built whole (``graph.proximity_pairs``), with what the next step needs when there are enough
        planes to update it (``before``: the nodes of the graph before, none carried)."""
        n = len(ids)
        if n >= self.k + 3:
            neighbours, reach, tied = _nearest(cKDTree(centroids), centroids, self.k)
            near = near_pairs(centroids, normals, lengths, NEAR)
            pairs = neighbour_pairs(neighbours, near)
            features = pair_features(centroids, normals, lengths, pairs)
            self.last = _Planes(ids, centroids, normals, lengths, neighbours, reach, tied, near, pairs, features)
        else:
            pairs = proximity_pairs(centroids, normals, lengths, self.k)
            features = pair_features(centroids, normals, lengths, pairs)
            self.last = None
        everything = np.ones(n, dtype=bool)
        return GraphChange(
            plane_graph(ids, lengths, pairs, features),
            np.full(n, -1),
            np.full(before, -1),
            np.full(len(pairs), -1),
            np.full(2 * len(pairs), -1),
            everything,
            everything,
            everything,
        )


def _carried_pairs(pairs: np.ndarray, kept_old: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The previous pairs ``(P, 2)`` whose planes are both kept unchanged, as this step's rows with ``i < j``,
    and their indices among ``pairs``."""
    rows = kept_old[pairs]
    valid = np.flatnonzero((rows[:, 0] >= 0) & (rows[:, 1] >= 0))
    i, j = rows[valid, 0], rows[valid, 1]
    return np.stack([np.minimum(i, j), np.maximum(i, j)], axis=1), valid


def _nearest(tree: cKDTree, points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The k + 1 nearest rows of ``points`` as ``graph.knn_pairs`` asks the tree, the farthest one's distance,
    and whether the next row is as far (a tie that the tree could break either way)."""
    distances, neighbours = tree.query(points, k=k + 1)
    further, _ = tree.query(points, k=k + 2)
    return neighbours.reshape(-1, k + 1), distances.reshape(-1, k + 1)[:, -1], further[:, -1] == further[:, -2]


def _directions(old: _Planes, kept_old: np.ndarray, was: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The previous feature rows of the forward and backward edges of the previous pairs ``was``: a pair's forward
    edge runs from its lower row, so where the planes came in another order the two directions swap."""
    p = len(old.pairs)
    flipped = kept_old[old.pairs[was, 0]] > kept_old[old.pairs[was, 1]]
    return np.where(flipped, was + p, was), np.where(flipped, was, was + p)


def _old_segments(old: _Planes, rows: np.ndarray) -> np.ndarray:
    return segment_endpoints(old.centroids[rows], old.normals[rows], old.lengths[rows])


def _recounted(pairs, centroids, normals, lengths, now: np.ndarray, before: np.ndarray) -> np.ndarray:
    """Which pairs ``(P, 2)`` of unchanged planes cross another number of the changed planes on a line of
    ``graph.pair_crossings``, ``(P,)``: the segments of the changed planes where they are now ``(S, 2, 2)`` against
    where they were ``(S', 2, 2)`` (a plane that stayed is crossed the same). Only a pair whose sight-line box meets
    one of those segments' boxes can be (the box ``graph.planes_crossed`` queries): a pair's box is the union of its
    planes' boxes, so it reaches past a side of the segments' whole box only if one of its planes' boxes does: four
    bits per plane leave the few pairs near the change, whose boxes alone are made and whose lines are counted."""
    hit = np.zeros(len(pairs), dtype=bool)
    segments = np.concatenate([now, before])
    if not len(segments) or not len(pairs):
        return hit
    points = sight_points(centroids, normals, lengths)
    low = np.minimum(np.minimum(points[:, 0], points[:, 1]), np.minimum(points[:, 2], centroids))
    high = np.maximum(np.maximum(points[:, 0], points[:, 1]), np.maximum(points[:, 2], centroids))
    seg_low, seg_high = segment_boxes(segments)
    (left, bottom), (right, top) = seg_low.min(axis=0), seg_high.max(axis=0)
    sides = (
        (high[:, 0] >= left).astype(np.uint8)
        | (high[:, 1] >= bottom).astype(np.uint8) << 1
        | (low[:, 0] <= right).astype(np.uint8) << 2
        | (low[:, 1] <= top).astype(np.uint8) << 3
    )
    candidates = np.flatnonzero((sides[pairs[:, 0]] | sides[pairs[:, 1]]) == 15)
    i, j = pairs[candidates, 0], pairs[candidates, 1]
    meeting, _ = boxes_meeting(np.minimum(low[i], low[j]), np.maximum(high[i], high[j]), seg_low, seg_high)
    candidates = np.unique(candidates[meeting])
    lines = sight_lines(centroids, normals, lengths, pairs[candidates, 0], pairs[candidates, 1], points)
    nobody = np.full(len(candidates), -1)
    counts = [planes_crossed(*lines, ends, nobody, nobody) for ends in (now, before)]
    hit[candidates[np.any(counts[0] != counts[1], axis=1)]] = True
    return hit

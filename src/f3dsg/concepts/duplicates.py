"""Near-duplicate planes: one face mapped many times over (a robot that sits still, a front end that never
merges). Detection runs on one plane of each group and gives the others the same rooms and walls.

Without this the proximity graph links every copy with every other (their segments all lie within ``NEAR``
of each other) and each pair's sight lines cross every other copy: time and memory grow with the cube of
the copies (1,000 copies of one plane asked for 74 GiB). Two planes are copies when their normals agree
within ``DUPLICATE_ANGLE``, each one's middle lies within ``DUPLICATE_OFFSET`` of the other's line, and each
covers ``DUPLICATE_SHARE`` of the other along it; a group is the copies linked to one another, its
representative the longest plane (then the smallest id).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from f3dsg.geometry import segment_endpoints, tangent
from f3dsg.graph import boxes_meeting, segment_boxes
from f3dsg.scene import Scene
from f3dsg.sorting import changed_rows, rows_of_ids, sorted_unique

DUPLICATE_ANGLE = math.radians(1.0)
DUPLICATE_OFFSET = 0.02
"""Largest distance (m) of a copy's middle from the other's line: within a front end's noise on one face,
well below the thinnest wall, whose two faces face away from each other anyway."""
DUPLICATE_SHARE = 0.9


@dataclass(frozen=True)
class Duplicates:
    """``kept``: the scene with one plane per group; ``copies``: the other plane ids of each kept plane's group."""

    kept: Scene
    copies: dict[int, tuple[int, ...]]

    def rooms(self, members: frozenset[int]) -> frozenset[int]:
        """A room's planes with every copy of each."""
        return frozenset(members).union(*(self.copies.get(p, ()) for p in members))

    def walls(self, pair: frozenset[int]) -> list[frozenset[int]]:
        """A wall of two kept planes, and one more wall for each copy of either with the other kept plane."""
        a, b = sorted(pair)
        return (
            [frozenset((a, b))]
            + [frozenset((c, b)) for c in self.copies.get(a, ())]
            + [frozenset((a, c)) for c in self.copies.get(b, ())]
        )


class NearSegments:
    """The pairs of planes whose segments come within ``DUPLICATE_OFFSET``, kept from step to step: a step asks
    only the segments of the planes that are new or moved again (the others' pairs are as they were)."""

    def __init__(self) -> None:
        self.ids = np.zeros(0, dtype=np.int64)
        self.geometry = np.zeros((0, 5))
        self.pairs = np.zeros((0, 2), dtype=np.int64)
        """Plane ids, the smaller first."""

    def rows(self, ids: np.ndarray, geometry: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The near pairs ``i < j`` as rows of ``ids (N,)``, whose planes have ``geometry (N, 5)`` and segments
        ``ends (N, 2, 2)``: the moved ones against every box within reach (``graph.boxes_meeting``), then the
        exact distance of those candidates alone."""
        moved = np.flatnonzero(changed_rows(ids, geometry, self.ids, self.geometry))
        at = rows_of_ids(ids, self.pairs)
        unmoved = np.ones(len(ids), dtype=bool)
        unmoved[moved] = False
        carried = at[np.all((at >= 0) & unmoved[at], axis=1)]
        low, high = segment_boxes(ends)
        query, other = boxes_meeting(*segment_boxes(ends[moved], DUPLICATE_OFFSET), low, high)
        query = moved[query]
        within = shapely.dwithin(shapely.linestrings(ends[query]), shapely.linestrings(ends[other]), DUPLICATE_OFFSET)
        i, j = np.concatenate([carried[:, 0], query[within]]), np.concatenate([carried[:, 1], other[within]])
        i, j = np.minimum(i, j), np.maximum(i, j)
        codes = sorted_unique((i * len(ids) + j)[i < j])
        i, j = codes // len(ids), codes % len(ids)
        named = np.stack([ids[i], ids[j]], axis=1)
        self.ids, self.geometry, self.pairs = ids.copy(), geometry.copy(), np.sort(named, axis=1)
        return i, j


def near_duplicates(scene: Scene, near: NearSegments | None = None) -> Duplicates:
    """The groups of copies among ``scene``'s planes (candidates from one R-tree query over the segments, or, with
    ``near``, over those that changed since its last step)."""
    arrays = scene.arrays()
    ids, count = arrays["ids"], len(scene.planes)
    if count < 2:
        return Duplicates(scene, {})
    centroids, normals, lengths = arrays["centroids"][:, :2], arrays["normals"], arrays["lengths"]
    ends = segment_endpoints(centroids, normals, lengths)
    if near is None:
        segments = shapely.linestrings(ends)
        i, j = shapely.STRtree(segments).query(segments, predicate="dwithin", distance=DUPLICATE_OFFSET)
        i, j = i[i < j], j[i < j]
    else:
        i, j = near.rows(ids, np.column_stack([centroids, normals, lengths]), ends)
    t = tangent(normals)
    same = np.einsum("ki,ki->k", normals[i], normals[j]) > math.cos(DUPLICATE_ANGLE)
    close = (
        np.maximum(
            np.abs(np.einsum("ki,ki->k", centroids[i] - centroids[j], normals[j])),
            np.abs(np.einsum("ki,ki->k", centroids[j] - centroids[i], normals[i])),
        )
        < DUPLICATE_OFFSET
    )
    along = np.einsum("ki,ki->k", centroids[j] - centroids[i], t[i])
    shared = np.minimum(0.5 * lengths[i], along + 0.5 * lengths[j]) - np.maximum(
        -0.5 * lengths[i], along - 0.5 * lengths[j]
    )
    covers = shared >= DUPLICATE_SHARE * np.maximum(lengths[i], lengths[j])
    copy = same & close & covers
    if not copy.any():
        return Duplicates(scene, {})
    links = coo_matrix((np.ones(int(copy.sum())), (i[copy], j[copy])), shape=(count, count))
    _, group = connected_components(links, directed=False)
    order = np.lexsort((ids, -lengths))  # longest first, then smallest id
    representative = {}
    for row in order:
        representative.setdefault(int(group[row]), int(row))
    copies: dict[int, list[int]] = {}
    for row in range(count):
        kept = representative[int(group[row])]
        if kept != row:
            copies.setdefault(int(ids[kept]), []).append(int(ids[row]))
    keep = np.sort(np.fromiter(representative.values(), np.int64, len(representative)))
    return Duplicates(scene.subset(keep, scene.meta), {k: tuple(sorted(v)) for k, v in copies.items()})

"""The proximity graph over planes, with features invariant to any rigid motion of the scene.

Every plane is linked to its ``k`` nearest neighbours by centroid distance, and to every plane whose
segment comes within ``NEAR`` of its own. A pair that either side picked becomes one unordered pair
``(i, j)`` with both directed edges: edge ``e`` is ``i → j`` and edge ``e + P`` is ``j → i``, each with
features measured in its source plane's frame (x along the source normal, y along its tangent). Training
graphs are built by the same function and then labelled, so no positive pair exists that inference would
not see.
"""

from __future__ import annotations

import numpy as np
import shapely
import torch
from scipy.spatial import cKDTree
from torch_geometric.data import Data

from f3dsg.errors import InvalidInputError
from f3dsg.geometry import segment_endpoints, tangent
from f3dsg.scene import Scene
from f3dsg.sorting import sorted_unique

TRAINING_K = 15
"""Neighbours per plane of the graphs Sem-GAT is trained on (a smaller k trains faster and generalises to more)."""
DETECTION_K = 25
"""Neighbours per plane of the detection graph, more than ``TRAINING_K``: the extra pairs between the parts of a
big room are evidence for the linkage (chosen by ``f3dsg tune``: the smallest k within 0.002 of the best
validation score; numbers in ``docs/experiments.md``). Every default that builds a graph uses it."""
LENGTH_SCALE = 5.0
"""Plane lengths are divided by this (m): a typical room side maps to about 1."""
DISTANCE_SCALE = 10.0
"""Distances are divided by this (m): the k-NN neighbourhood of a plane spans a few metres."""
NEAR = 0.5
"""Pairs whose segments come this close (m) are linked too, whatever k: the faces of one wall meet in the
graph, even when one of them is a long corridor face whose centroid is far away (the shipped Sem-GAT was
trained on graphs with this reach; faces of a thicker wall are k-NN neighbours in practice)."""
NONE, SAME_ROOM, SAME_WALL = 0, 1, 2
CLASS_NAMES = ("none", "same-room", "same-wall")
EDGE_FEATURES = (
    "distance",
    "cos_bearing",
    "sin_bearing",
    "cos_normal_angle",
    "sin_normal_angle",
    "offset_along_normal",
    "offset_along_tangent",
    "endpoint_gap",
    "planes_between",
    "clearest_sight",
)
"""Per directed edge, in the source frame; distances scaled by ``DISTANCE_SCALE``. ``endpoint_gap`` is the
smallest distance between an endpoint of one segment and an endpoint of the other (corners meet);
``planes_between`` the number of other planes that the line between the two centroids crosses (a wall in
between), and ``clearest_sight`` the fewest crossed by any of nine lines between points of the two planes
(zero when they see each other, as planes of one room do even around an L's corner); both capped at
``MAX_PLANES_BETWEEN`` and divided by it."""
MAX_PLANES_BETWEEN = 3
SIGHT_INSET = 0.1
SIGHT_OFFSET = 0.05
"""Sight points sit ``SIGHT_INSET`` of a plane's length in from its ends and ``SIGHT_OFFSET`` (m) in front."""


def knn_pairs(centroids: np.ndarray, k: int) -> np.ndarray:
    """Unordered pairs ``(P, 2)`` with ``i < j`` where j is among i's k nearest neighbours or vice versa."""
    n = len(centroids)
    if n < 2 or k < 1:
        return np.zeros((0, 2), dtype=np.int64)
    _, neighbours = cKDTree(centroids).query(centroids, k=min(k, n - 1) + 1)
    return neighbour_pairs(neighbours)


def neighbour_pairs(neighbours: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
    """Unordered pairs ``(P, 2)``, ``i < j``, of each row i with the rows of its nearest neighbours ``(N, K)``
    (a k-NN query of the points themselves: each row's own index among them is skipped), and the pairs ``near``
    ``(M, 2)``, ``i < j``, if given, in one sort."""
    n, count = neighbours.shape
    src = np.repeat(np.arange(n), count)
    dst = neighbours.reshape(-1)
    keep = src != dst
    src, dst = src[keep], dst[keep]
    pairs = np.stack([np.minimum(src, dst), np.maximum(src, dst)], axis=1)
    return unique_pairs(pairs if near is None else np.concatenate([pairs, near]), n)


def unique_pairs(pairs: np.ndarray, n: int) -> np.ndarray:
    """The distinct rows of index pairs ``(P, 2)`` over ``n`` nodes in lexicographic order (``np.unique(…,
    axis=0)`` through one integer code per pair, which sorts far faster)."""
    codes = sorted_unique(pairs[:, 0].astype(np.int64) * n + pairs[:, 1])
    return np.stack([codes // n, codes % n], axis=1)


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def near_pairs(
    centroids: np.ndarray, normals: np.ndarray, lengths: np.ndarray, distance: float, rows: np.ndarray | None = None
) -> np.ndarray:
    """Unordered pairs ``(P, 2)``, ``i < j``, where an end of one segment comes within ``distance`` of the
    other (only the pairs that have one of ``rows`` in them, if given: an incremental update asks for the
    planes that changed). Two segments that cross with every end farther away are not found (walls meet at
    their ends, and the k-NN pairs hold such crossings); counting them would change the graphs the shipped
    Sem-GAT was trained on."""
    if len(centroids) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    ends = segment_endpoints(centroids, normals, lengths)
    a, b = ends[:, 0], ends[:, 1]
    low, high = segment_boxes(ends, distance)
    if rows is None:
        boxes = shapely.box(low[:, 0], low[:, 1], high[:, 0], high[:, 1])
        i, j = shapely.STRtree(boxes).query(boxes)
    else:
        rows = np.asarray(rows, dtype=np.int64)
        query, j = boxes_meeting(low[rows], high[rows], low, high)
        i = rows[query]
        i, j = np.minimum(i, j), np.maximum(i, j)
    keep = i < j
    i, j = i[keep], j[keep]
    gap = np.minimum.reduce(
        [
            _point_segment_distance(a[i], a[j], b[j]),
            _point_segment_distance(b[i], a[j], b[j]),
            _point_segment_distance(a[j], a[i], b[i]),
            _point_segment_distance(b[j], a[i], b[i]),
        ]
    )
    near = np.stack([i[gap <= distance], j[gap <= distance]], axis=1).astype(np.int64)
    return near if rows is None else unique_pairs(near, len(centroids))


def segment_boxes(ends: np.ndarray, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The lower and upper corners ``(S, 2)`` of the boxes of segments ``ends (S, 2, 2)``, grown by ``margin``."""
    return np.minimum(ends[:, 0], ends[:, 1]) - margin, np.maximum(ends[:, 0], ends[:, 1]) + margin


BOX_BLOCK = 1_000_000
"""Box comparisons that ``boxes_meeting`` makes at once (a few MB of temporaries)."""


def boxes_meeting(
    low: np.ndarray, high: np.ndarray, other_low: np.ndarray, other_high: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The index pairs ``(query, other)`` of the boxes ``(Q, 2)`` and ``(N, 2)`` (lower and upper corners) that
    meet, edges included, as an STRtree query of shapely boxes finds them: for the few boxes of an update's
    changed planes, one vectorised test against every box is faster than building the tree."""
    step = max(1, BOX_BLOCK // max(len(other_low), 1))
    queries, others = [np.zeros(0, dtype=np.int64)], [np.zeros(0, dtype=np.int64)]
    for start in range(0, len(low), step):
        lo, hi = low[start : start + step, None], high[start : start + step, None]
        meets = (other_high[None, :, 0] >= lo[..., 0]) & (other_high[None, :, 1] >= lo[..., 1])
        meets &= (other_low[None, :, 0] <= hi[..., 0]) & (other_low[None, :, 1] <= hi[..., 1])
        query, other = np.nonzero(meets)
        queries.append(query + start)
        others.append(other)
    return np.concatenate(queries), np.concatenate(others)


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z of (a − o) × (b − o) for 2-D points (last axis): which side of line o→a the point b lies on."""
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])


CROSSING_BLOCK = 32_768
"""Candidate (pair, segment) rows tested at once by ``planes_crossed``: a whole 5,000-plane map holds some 690,000,
whose line-by-line temporaries took 450 MB at once; in blocks they take under 25 MB, in the same time."""


def planes_crossed(p: np.ndarray, q: np.ndarray, ends: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """For each pair k and each of its L lines ``p[k, l] → q[k, l]`` (``(P, L, 2)``), how many plane
    segments (``ends (N, 2, 2)``) other than ``src[k]`` and ``dst[k]`` it crosses, ``(P, L)``.

    Candidates are the segments whose bounding box meets the pair's box around all its lines, from one
    shapely STRtree query (a box is queried as its diagonal, which has the same envelope: one small
    geometry per pair instead of one per line) of a tree of the segments that meet the box of all the pairs
    (an update's few pairs near a change need only the segments there); the exact test is vectorised numpy
    (proper crossings only: both segments strictly separate each other's ends)."""
    if not len(p):
        return np.zeros(p.shape[:2], dtype=np.int64)
    corners = np.concatenate([p, q], axis=1)
    diagonals = np.stack([corners.min(axis=1), corners.max(axis=1)], axis=1)
    whole = diagonals[:, 0].min(axis=0, keepdims=True), diagonals[:, 1].max(axis=0, keepdims=True)
    _, near = boxes_meeting(*whole, *segment_boxes(ends))
    pair, plane = shapely.STRtree(shapely.linestrings(ends[near])).query(shapely.linestrings(diagonals))
    plane = near[plane]
    other = (plane != src[pair]) & (plane != dst[pair])
    pair, plane = pair[other], plane[other]
    lines = p.shape[1]
    counts = np.zeros(p.shape[0] * lines, dtype=np.int64)
    for start in range(0, len(pair), CROSSING_BLOCK):
        at, seg = pair[start : start + CROSSING_BLOCK], plane[start : start + CROSSING_BLOCK]
        pe, qe = p[at], q[at]
        ap, bp = ends[seg, 0][:, None], ends[seg, 1][:, None]
        crossing = (_cross(pe, qe, ap) * _cross(pe, qe, bp) < 0) & (_cross(ap, bp, pe) * _cross(ap, bp, qe) < 0)
        counts += np.bincount((at[:, None] * lines + np.arange(lines))[crossing], minlength=len(counts))
    return counts.reshape(p.shape[:2])


def sight_points(centroids: np.ndarray, normals: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Three points ``(N, 3, 2)`` per plane from which it looks at others: its middle and two points
    ``SIGHT_INSET`` of its length in from the ends, all ``SIGHT_OFFSET`` out into its free space (so a
    line between collinear faces does not run along the wall line through the corners)."""
    t = tangent(normals)
    along = np.array([-0.5 + SIGHT_INSET, 0.0, 0.5 - SIGHT_INSET])
    return (
        centroids[:, None, :]
        + along[None, :, None] * lengths[:, None, None] * t[:, None, :]
        + SIGHT_OFFSET * normals[:, None, :]
    )


def sight_lines(
    centroids: np.ndarray,
    normals: np.ndarray,
    lengths: np.ndarray,
    i: np.ndarray,
    j: np.ndarray,
    points: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The starts and ends ``(P, 10, 2)`` of the lines of pairs ``(i, j)`` whose crossings ``pair_crossings``
    counts: the centroid-to-centroid line, then the 3 × 3 lines between their sight points (``points``, every
    plane's ``sight_points`` where the caller has them; else made for every plane where the pairs have more ends
    than there are planes, as a whole graph's do, and for their ends only where they have fewer)."""
    a, b = np.repeat(np.arange(3), 3), np.tile(np.arange(3), 3)
    if points is None and 2 * len(i) > len(centroids):
        points = sight_points(centroids, normals, lengths)
    if points is not None:
        at_i, at_j = points[i], points[j]
    else:
        at_i, at_j = (sight_points(centroids[k], normals[k], lengths[k]) for k in (i, j))
    p = np.concatenate([centroids[i][:, None], at_i[:, a]], axis=1)
    q = np.concatenate([centroids[j][:, None], at_j[:, b]], axis=1)
    return p, q


def pair_crossings(
    centroids: np.ndarray, normals: np.ndarray, lengths: np.ndarray, i: np.ndarray, j: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``planes_between`` and ``clearest_sight`` counts ``(P,)`` of pairs ``(i, j)``: planes crossed by the
    centroid-to-centroid line, and the fewest crossed by any of the 3 × 3 lines between their sight points."""
    p, q = sight_lines(centroids, normals, lengths, i, j)
    crossed = planes_crossed(p, q, segment_endpoints(centroids, normals, lengths), i, j)
    return crossed[:, 0], crossed[:, 1:].min(axis=1)


def edge_features(
    centroids: np.ndarray, normals: np.ndarray, lengths: np.ndarray, src: np.ndarray, dst: np.ndarray
) -> np.ndarray:
    """Per-direction features ``(E, len(EDGE_FEATURES) − 2)`` of edges ``src → dst`` (all but the symmetric
    ``planes_between`` and ``clearest_sight``)."""
    n_s, n_d = normals[src], normals[dst]
    t_s = tangent(n_s)
    delta = centroids[dst] - centroids[src]
    along_n = np.einsum("ij,ij->i", delta, n_s)
    along_t = np.einsum("ij,ij->i", delta, t_s)
    distance = np.hypot(along_n, along_t)
    safe = np.where(distance > 1e-9, distance, 1.0)
    cos_b = np.where(distance > 1e-9, along_n / safe, 1.0)
    sin_b = np.where(distance > 1e-9, along_t / safe, 0.0)
    cos_a = np.einsum("ij,ij->i", n_s, n_d)
    sin_a = n_s[:, 0] * n_d[:, 1] - n_s[:, 1] * n_d[:, 0]
    ends = segment_endpoints(centroids, normals, lengths)
    gaps = np.linalg.norm(ends[src][:, :, None, :] - ends[dst][:, None, :, :], axis=-1).reshape(len(src), 4)
    return np.stack(
        [
            distance / DISTANCE_SCALE,
            cos_b,
            sin_b,
            cos_a,
            sin_a,
            along_n / DISTANCE_SCALE,
            along_t / DISTANCE_SCALE,
            gaps.min(axis=1) / DISTANCE_SCALE,
        ],
        axis=1,
    )


class PlaneGraph(Data):
    """PyG ``Data`` whose pair tensors batch correctly: ``pair_index`` shifts by nodes, ``pair_edges`` by edges."""

    def __inc__(self, key, value, *args, **kwargs):
        if key == "pair_edges":
            return self.edge_index.shape[1]
        return super().__inc__(key, value, *args, **kwargs)

    def __cat_dim__(self, key, value, *args, **kwargs):
        if key == "pair_edges":
            return -1
        return super().__cat_dim__(key, value, *args, **kwargs)


def pair_features(centroids: np.ndarray, normals: np.ndarray, lengths: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Features ``(2P, len(EDGE_FEATURES))`` of both directions of the pairs ``(P, 2)``: the forward edges
    ``i → j`` first, then the backward ones."""
    if not len(pairs):
        return np.zeros((0, len(EDGE_FEATURES)))
    src = np.concatenate([pairs[:, 0], pairs[:, 1]])
    dst = np.concatenate([pairs[:, 1], pairs[:, 0]])
    symmetric = (
        np.minimum(
            np.stack(pair_crossings(centroids, normals, lengths, pairs[:, 0], pairs[:, 1]), axis=1), MAX_PLANES_BETWEEN
        )
        / MAX_PLANES_BETWEEN
    )
    return np.column_stack([edge_features(centroids, normals, lengths, src, dst), np.tile(symmetric, (2, 1))])


def proximity_pairs(centroids: np.ndarray, normals: np.ndarray, lengths: np.ndarray, k: int) -> np.ndarray:
    """The graph's unordered pairs ``(P, 2)`` in lexicographic order: k-NN or within ``NEAR``."""
    return unique_pairs(
        np.concatenate([knn_pairs(centroids, k), near_pairs(centroids, normals, lengths, NEAR)]), len(lengths)
    )


def build_proximity_graph(scene: Scene, k: int = DETECTION_K) -> PlaneGraph:
    """The k-NN graph of a scene.

    ``x (N, 1)`` scaled lengths; ``edge_index (2, 2P)`` both directions of each pair; ``edge_attr (2P, F)``;
    ``pair_index (2, P)`` the node indices of each unordered pair (i < j); ``pair_edges (2, P)`` its
    forward and backward edge; ``plane_ids (N,)`` the scene's plane ids.
    """
    arrays = scene.arrays()
    centroids, normals, lengths = arrays["centroids"][:, :2], arrays["normals"], arrays["lengths"]
    pairs = proximity_pairs(centroids, normals, lengths, k)
    return plane_graph(arrays["ids"], lengths, pairs, pair_features(centroids, normals, lengths, pairs))


def plane_graph(ids: np.ndarray, lengths: np.ndarray, pairs: np.ndarray, features: np.ndarray) -> PlaneGraph:
    """The ``PlaneGraph`` of planes ``ids (N,)`` with ``lengths (N,)``, pairs ``(P, 2)`` and their features
    ``(2P, F)`` (``pair_features``)."""
    return pair_graph(ids, (lengths / LENGTH_SCALE).reshape(-1, 1), pairs, features.reshape(-1, len(EDGE_FEATURES)))


def pair_graph(ids: np.ndarray, nodes: np.ndarray, pairs: np.ndarray, features: np.ndarray) -> PlaneGraph:
    """The ``PlaneGraph`` layout of any pair graph: nodes ``ids (N,)`` with features ``nodes (N, Fv)``, unordered
    pairs ``(P, 2)`` and the features ``(2P, Fe)`` of their forward edges, then of their backward ones."""
    forward = np.arange(len(pairs))

    def tensor(values, dtype) -> torch.Tensor:
        # from a numpy copy (writable, contiguous): the same values as torch.tensor(values, dtype), several times faster
        return torch.from_numpy(np.array(values, dtype=dtype, order="C"))

    return PlaneGraph(
        x=tensor(nodes, np.float32).view(-1, nodes.shape[1]),
        edge_index=tensor(np.concatenate([pairs, pairs[:, ::-1]]).T, np.int64).view(2, -1),
        edge_attr=tensor(features, np.float32).view(-1, features.shape[1]),
        pair_index=tensor(pairs.T, np.int64).view(2, -1),
        pair_edges=tensor(np.stack([forward, forward + len(pairs)]), np.int64).view(2, -1),
        plane_ids=tensor(ids, np.int64),
        num_nodes=len(nodes),
    )


def ground_truth_pairs(scene: Scene) -> tuple[set[tuple[int, int]], set[tuple[int, int]]]:
    """All same-room and same-wall plane-id pairs ``(a, b)`` with ``a < b`` of the scene's ground truth."""
    if scene.ground_truth is None:
        raise InvalidInputError("scene has no ground truth to label pairs with")
    room_pairs = set()
    for room in scene.ground_truth.rooms:
        members = sorted(room.planes)
        room_pairs.update((a, b) for i, a in enumerate(members) for b in members[i + 1 :])
    wall_pairs = {tuple(sorted(w.planes)) for w in scene.ground_truth.walls}
    return room_pairs, wall_pairs


def pair_labels(graph: Data, scene: Scene) -> torch.Tensor:
    """Class of each pair of the graph (``NONE``, ``SAME_ROOM``, ``SAME_WALL``); a wall wins over a room."""
    room_pairs, wall_pairs = ground_truth_pairs(scene)
    ids = graph.plane_ids.numpy()
    labels = np.full(graph.pair_index.shape[1], NONE, dtype=np.int64)
    for k, (i, j) in enumerate(graph.pair_index.T.numpy()):
        key = tuple(sorted((int(ids[i]), int(ids[j]))))
        if key in wall_pairs:
            labels[k] = SAME_WALL
        elif key in room_pairs:
            labels[k] = SAME_ROOM
    return torch.tensor(labels)


def graph_recall(graph: Data, scene: Scene) -> dict[str, float]:
    """Share of ground-truth same-room and same-wall pairs that the proximity graph contains (the ceiling)."""
    room_pairs, wall_pairs = ground_truth_pairs(scene)
    ids = graph.plane_ids.numpy()
    present = {tuple(sorted((int(ids[i]), int(ids[j])))) for i, j in graph.pair_index.T.numpy()}
    return {
        "same-room": len(room_pairs & present) / len(room_pairs) if room_pairs else 1.0,
        "same-wall": len(wall_pairs & present) / len(wall_pairs) if wall_pairs else 1.0,
        "same-room pairs": len(room_pairs),
        "same-wall pairs": len(wall_pairs),
    }

"""S-Graphs+ free-space rooms on a plane set, and S-Graphs' room factor (``research/baselines_room_detection.md`` §2).

S-Graphs+ (snt-arg/lidar_situational_graphs, the "old" ``room_segmentation``) finds rooms in the skeleton of the
free space: skeleton vertices with more than ``VERTEX_DISTANCE_THRESHOLD`` of clearance fall into clusters, cut at
passages narrower than about 1.6 m; the vertices left out rejoin the cluster of a neighbour; small clusters are
dropped. Each cluster then takes, among the map's planes, the X planes (|n_x| largest) and Y planes that most of
its vertices lie near: both pairs make a 4-plane room (x1, x2, y1, y2), one pair a 2-plane corridor (S-Graphs'
"infinite room"), at most one per cluster. Centres follow ``plane_utils.cpp``: the midpoints of opposite planes'
foot points (the points of the planes nearest the origin), added.

Limitations, S-Graphs' own: a room is 4 planes or a corridor 2, so an L-shaped (6-plane), U-shaped or triangular
room comes out as at most 4 of its planes or not at all; X / Y classes assume a Manhattan world, and the width
and centre formulas are exact only for axis-aligned walls. It makes no walls (S-Graphs took them from a GNN).

Deviations, each small: (1) S-Graphs scores the planes of the latest keyframe window, which from inside a room
are the faces seen from it; given all map planes at once, a vertex counts for a plane only if it lies in front of
it (on the side its normal points to, the side a face is seen from), or the other face of a thin wall, 0.1–0.3 m
behind, would score as high as the room's own. (2) The corridor centre's sub-cluster is the vertices near the
chosen pair (S-Graphs' buffers collect those of every candidate plane). (3) All four alignment checks are made
(S-Graphs skips y1's). (4) The corridor centre is defined where S-Graphs' divides by zero. The skeleton is
``free_space.skeleton_graph``'s, not voxblox's sparse graph; the ESDF cap of 5 m (``esdf_max_distance_m``) is left
out, as no threshold here reaches it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import gtsam
import networkx as nx
import numpy as np
import shapely
from scipy.spatial import cKDTree

from f3dsg.baselines.free_space import FreeSpace, skeleton_graph
from f3dsg.concepts.covariance import CLASSIC_VARIANCE
from f3dsg.concepts.detector import MIN_PLANES, make_concept
from f3dsg.concepts.location import Location
from f3dsg.errors import InvalidInputError
from f3dsg.factors import plane_key, room_key
from f3dsg.factors.concept import checked_covariance
from f3dsg.geometry import segment_endpoints
from f3dsg.scene import ConceptGraph, Scene
from f3dsg.sorting import rows_of_sets

MIN_GVD_DISTANCE = 0.5
"""Least clearance (m) of a skeleton cell: voxblox_skeleton's ``min_gvd_distance`` (snt-arg/mav_voxblox_planning,
``voxblox_skeleton/launch/skeletonize_map_realtime.launch``)."""
VERTEX_SPACING = 0.3
"""Spacing (m) of the skeleton vertices between junctions and ends: the research note's proposal for voxblox's
sparse graph, whose vertices sit some 0.3 m apart on an office map (not a parameter of its code)."""
VERTEX_DISTANCE_THRESHOLD = 0.8
"""Vertices with more clearance (m) than this seed clusters: ``vertex_distance_threshold`` of
``voxblox_skeleton/include/voxblox_skeleton/ros/skeleton_vis.h`` (uninitialised in the realtime node; 0.8 as in
the research note)."""
MIN_CLUSTER_POINTS = 10
"""Least vertices in a cluster: ``apps/room_segmentation_node.cpp`` (lidar_situational_graphs)."""
MIN_CLUSTER_HULL_AREA = 1.5
"""Least area (m²) of a cluster's 2-D convex hull: ``apps/room_segmentation_node.cpp``."""
MIN_CLUSTER_EXTENT = 0.5
"""Least side (m) of a cluster's bounding box: ``RoomAnalyzer::perform_room_segmentation``
(``src/s_graphs/frontend/room_analyzer.cpp``)."""
DOWNSAMPLE_ABOVE = 500
"""A cluster with more vertices than this is voxel-downsampled first: ``point_cloud_size_thres`` in
``RoomAnalyzer::extract_room_planes``."""
DOWNSAMPLE_VOXEL = 0.1
"""Voxel side (m) of that downsampling: ``RoomAnalyzer::downsample_cloud_data``."""
PLANE_POINT_SPACING = 0.05
"""Spacing (m) of the points that stand for a plane's point cloud along its segment (research note §4)."""
POINT_HULL_DIST_THRES = 1.0
"""A vertex within this distance (m, 2-D) of a plane point counts for the plane: ``point_hull_dist_thres`` of
``RoomAnalyzer::find_plane_points`` as the research note reads it (one stored version of the file has 1.5)."""
VERTEX_NEIGH_THRES = 2
"""Least count of vertices for a plane of a pair to be found: ``vertex_neigh_thres`` (``room_analyzer.cpp``)."""
ROOM_WIDTH_THRESHOLD = 1.0
"""Least width (m) between the planes of a pair: ``room_width_threshold`` (``room_analyzer.cpp``)."""
ALIGNMENT_LENGTH = 0.5
"""Least length (m) of each plane of one pair on the inner side of each plane of the other: the research note's
proposal for S-Graphs' alignment checks (``is_x1_plane_aligned_w_y`` etc., more than 500 cloud points each)."""
CENTRE_TO_CLUSTER = 0.5
"""A room's or corridor's centre must lie within this distance (m) of a vertex of its cluster:
``RoomAnalyzer::extract_centroid_location``."""
ROOM_DIST_THRESHOLD = 1.0
"""Candidates whose centres lie closer than this (m) are one entity to the back end: ``room_dist_threshold``
(``src/s_graphs/backend/finite_room_mapper.cpp``, ``infinite_room_mapper.cpp``)."""
ROOM_PLANES = 4
"""Planes of a room factor: x1, x2, y1, y2."""


@dataclass(frozen=True)
class PlaneSet:
    """The scene's planes as S-Graphs reads them: ``centroids (N, 2)``, horizontal unit ``normals (N, 2)``,
    ``segments (N, 2, 2)``, ``axis (N,)`` (0 for X planes, |n_x| ≥ |n_y|; 1 for Y) and sample ``points (P, 2)``
    every ``PLANE_POINT_SPACING`` along each segment with their plane rows ``owners (P,)`` and a ``tree`` of them."""

    ids: np.ndarray
    centroids: np.ndarray
    normals: np.ndarray
    segments: np.ndarray
    axis: np.ndarray
    points: np.ndarray
    owners: np.ndarray
    tree: cKDTree

    @classmethod
    def of(cls, scene: Scene) -> "PlaneSet":
        arrays = scene.arrays()
        centroids, normals, lengths = arrays["centroids"][:, :2], arrays["normals"], arrays["lengths"]
        segments = segment_endpoints(centroids, normals, lengths).reshape(-1, 2, 2)
        counts = np.maximum(np.ceil(lengths / PLANE_POINT_SPACING).astype(np.int64), 1) + 1
        owners = np.repeat(np.arange(len(lengths)), counts)
        index = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        fraction = index / np.repeat(counts - 1, counts)
        points = segments[owners, 0] + fraction[:, None] * (segments[owners, 1] - segments[owners, 0])
        return cls(arrays["ids"], centroids, normals, segments, plane_axes(normals), points, owners, cKDTree(points))

    def __len__(self) -> int:
        return len(self.ids)


@dataclass(frozen=True)
class Candidate:
    """A room (4 plane rows x1, x2, y1, y2) or corridor (2 rows) of one cluster, with its centre ``(2,)`` m."""

    rows: tuple[int, ...]
    centre: np.ndarray


def sgraphs_concepts(scene: Scene, free: FreeSpace) -> ConceptGraph:
    """S-Graphs+ rooms (4 planes) and corridors (2 planes) of ``scene`` in the free space ``free``: centroids by
    S-Graphs' formulas, the classic covariance, confidence 1; no walls. Fewer than two planes or no free space
    give an empty graph."""
    if len(scene.planes) < MIN_PLANES or free.empty:
        return ConceptGraph()
    planes = PlaneSet.of(scene)
    candidates = [
        found for cluster in free_space_clusters(free) if (found := room_or_corridor(cluster, planes)) is not None
    ]
    rooms = [
        make_concept(k, [int(planes.ids[r]) for r in c.rows], 1.0, Location.classic(c.centre))
        for k, c in enumerate(deduplicated(candidates))
    ]
    return ConceptGraph(tuple(rooms))


def free_space_clusters(free: FreeSpace) -> list[np.ndarray]:
    """Vertex positions ``(M, 2)`` of each free-space cluster that passes S-Graphs' filters (§2.1): the skeleton
    (clearance ≥ ``MIN_GVD_DISTANCE``, vertices every ``VERTEX_SPACING``) cut into clusters at
    ``VERTEX_DISTANCE_THRESHOLD``, the other vertices re-attached, at least ``MIN_CLUSTER_POINTS`` vertices and a
    hull of ``MIN_CLUSTER_HULL_AREA``."""
    graph = skeleton_graph(free, MIN_GVD_DISTANCE, VERTEX_SPACING)
    out = []
    for members in vertex_clusters(graph):
        points = np.array([graph.nodes[v]["position"] for v in members])
        if len(points) >= MIN_CLUSTER_POINTS and shapely.MultiPoint(points).convex_hull.area >= MIN_CLUSTER_HULL_AREA:
            out.append(points)
    return out


def vertex_clusters(graph: nx.Graph) -> list[list[int]]:
    """Clusters of skeleton vertices: the components of the vertices with more than ``VERTEX_DISTANCE_THRESHOLD``
    of clearance (over edges whose ends are both kept); then each other vertex joins the cluster of its first
    labelled neighbour (in node order), repeatedly, so chains of them follow their cluster. Vertices that reach no
    cluster stay out."""
    kept = [v for v in graph if graph.nodes[v]["clearance"] > VERTEX_DISTANCE_THRESHOLD]
    label = {}
    for k, component in enumerate(sorted(nx.connected_components(graph.subgraph(kept)), key=min)):
        label.update(dict.fromkeys(component, k))
    changed = True
    while changed:
        changed = False
        for v in sorted(set(graph) - set(label)):
            labelled = [label[u] for u in sorted(graph[v]) if u in label]
            if labelled:
                label[v] = labelled[0]
                changed = True
    clusters: dict[int, list[int]] = {}
    for v, k in sorted(label.items()):
        clusters.setdefault(k, []).append(v)
    return [clusters[k] for k in sorted(clusters)]


def downsampled(points: np.ndarray) -> np.ndarray:
    """One point per ``DOWNSAMPLE_VOXEL`` voxel (their mean, as PCL's voxel grid) when there are more than
    ``DOWNSAMPLE_ABOVE``, else ``points``."""
    if len(points) <= DOWNSAMPLE_ABOVE:
        return points
    _, voxel, counts = np.unique(
        np.floor(points / DOWNSAMPLE_VOXEL).astype(np.int64), axis=0, return_inverse=True, return_counts=True
    )
    sums = np.zeros((len(counts), 2))
    np.add.at(sums, voxel.reshape(-1), points)
    return sums / counts[:, None]


def plane_support(points: np.ndarray, planes: PlaneSet) -> np.ndarray:
    """``near (N, M)``: whether cluster point m lies within ``POINT_HULL_DIST_THRES`` of a point of plane n and in
    front of it (the plane-set stand-in for the keyframe window, see the module docstring)."""
    near = np.zeros((len(planes), len(points)), dtype=bool)
    found = planes.tree.query_ball_point(points, POINT_HULL_DIST_THRES)
    point_rows = np.repeat(np.arange(len(points)), [len(f) for f in found])
    plane_rows = planes.owners[np.fromiter((i for f in found for i in f), dtype=np.int64, count=len(point_rows))]
    ahead = np.einsum("kd,kd->k", planes.normals[plane_rows], points[point_rows] - planes.centroids[plane_rows]) > 0
    near[plane_rows[ahead], point_rows[ahead]] = True
    return near


def best_pair(scores: np.ndarray, planes: PlaneSet, axis: int) -> tuple[int, int] | None:
    """The pair (first, second) of ``axis`` planes (0: X, 1: Y) that S-Graphs finds: the best-scoring plane facing
    +axis and the best facing −axis (scene order breaks ties), each with at least ``VERTEX_NEIGH_THRES`` points,
    the first below the second along the axis."""
    rows = []
    for sign in (1, -1):
        candidates = np.flatnonzero((planes.axis == axis) & (sign * planes.normals[:, axis] > 0) & (scores > 0))
        if not len(candidates):
            return None
        rows.append(int(candidates[np.argmax(scores[candidates])]))
    first, second = rows
    if min(scores[first], scores[second]) < VERTEX_NEIGH_THRES:
        return None
    if planes.centroids[first, axis] >= planes.centroids[second, axis]:
        return None
    return first, second


def plane_axes(normals: np.ndarray) -> np.ndarray:
    """S-Graphs' axis of each plane ``(N,)``: 0 for an X plane (``|n_x| ≥ |n_y|``), 1 for a Y plane."""
    return (np.abs(normals[:, 1]) > np.abs(normals[:, 0])).astype(np.int64)


def foot_points(centroids: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The point of each plane's line nearest the origin ``(…, 2)``, ``|d|·n`` once S-Graphs'
    ``correct_plane_direction`` has made d ≤ 0 (the same as ``(n·c)·n``)."""
    return np.sum(normals * centroids, axis=-1, keepdims=True) * normals


def foot_point(planes: PlaneSet, row: int) -> np.ndarray:
    return foot_points(planes.centroids[row], planes.normals[row])


def room_centres(centroids: np.ndarray, normals: np.ndarray, batch: np.ndarray, sets: int) -> np.ndarray:
    """S-Graphs' ``room_center`` ``(B, 2)`` of each set of planes ``(N, 2)``, ``(N, 2)`` grouped by ``batch`` that is
    an X pair and a Y pair, each facing each other, as S-Graphs' rooms are; NaN for any other set."""
    feet, axis = foot_points(centroids, normals), plane_axes(normals)
    centres = np.full((sets, 2), np.nan)
    for b, rows in enumerate(rows_of_sets(batch, sets)):
        if len(rows) != ROOM_PLANES:
            continue
        pairs = [rows[axis[rows] == a] for a in (0, 1)]
        if all(len(p) == 2 and normals[p[0]] @ normals[p[1]] < 0 for p in pairs):
            centres[b] = 0.5 * feet[rows].sum(0)
    return centres


def width_between_planes(planes: PlaneSet, first: int, second: int) -> float:
    """S-Graphs' ``width_between_planes``: 0 for planes facing the same way, else |v_x + v_y| with v the difference
    of their foot points (exact for axis-aligned planes only)."""
    if planes.normals[first] @ planes.normals[second] > 0:
        return 0.0
    v = foot_point(planes, second) - foot_point(planes, first)
    return float(abs(v[0] + v[1]))


def room_center(planes: PlaneSet, rows: Sequence[int]) -> np.ndarray:
    """S-Graphs' ``room_center``: the midpoint of the X pair's foot points plus that of the Y pair's (exact when the
    pairs are perpendicular), for ``rows`` x1, x2, y1, y2."""
    return 0.5 * sum(foot_point(planes, r) for r in rows)


def corridor_center(planes: PlaneSet, first: int, second: int, q: np.ndarray) -> np.ndarray:
    """S-Graphs' corridor ("infinite room") centre: the midpoint m of the pair's foot points moved along the
    mid-line to the point ``q`` (the centre of the cluster part near the planes). S-Graphs takes the mid-line's
    normal as m/|m|, undefined when the mid-line passes through the origin; the first plane's normal is the same
    direction (up to sign, which the projection ignores) and always defined."""
    m = 0.5 * (foot_point(planes, first) + foot_point(planes, second))
    u = planes.normals[first]
    return m + (q - (q @ u) * u)


def length_in_front(planes: PlaneSet, row: int, of: int) -> float:
    """Length (m) of plane ``of``'s segment on the side of plane ``row`` that its normal points to."""
    a, b = planes.segments[of] - planes.centroids[row]
    sa, sb = planes.normals[row] @ a, planes.normals[row] @ b
    length = float(np.linalg.norm(b - a))
    if sa > 0 and sb > 0:
        return length
    if sa <= 0 and sb <= 0:
        return 0.0
    return length * max(sa, sb) / abs(sa - sb)


def aligned(planes: PlaneSet, rows: Sequence[int]) -> bool:
    """S-Graphs' alignment checks on segments: each plane of either pair has ``ALIGNMENT_LENGTH`` of each plane of
    the other pair in front of it."""
    x_pair, y_pair = rows[:2], rows[2:]
    return all(
        length_in_front(planes, p, q) >= ALIGNMENT_LENGTH
        for mine, theirs in ((x_pair, y_pair), (y_pair, x_pair))
        for p in mine
        for q in theirs
    )


def near_cluster(centre: np.ndarray, points: np.ndarray) -> bool:
    """Whether ``centre`` lies within ``CENTRE_TO_CLUSTER`` of a cluster point (S-Graphs' "centroid inside")."""
    return bool(np.linalg.norm(points - centre, axis=1).min() <= CENTRE_TO_CLUSTER)


def room_or_corridor(points: np.ndarray, planes: PlaneSet) -> Candidate | None:
    """S-Graphs' ``perform_room_segmentation`` for one cluster of vertex positions ``(M, 2)`` (§2.2): both pairs
    give a room if wide enough, aligned and centred on the cluster (no fallback to a corridor); one pair gives a
    corridor if wide enough and centred on the cluster."""
    extent = points.max(0) - points.min(0)
    if extent.min() < MIN_CLUSTER_EXTENT:
        return None
    points = downsampled(points)
    near = plane_support(points, planes)
    scores = near.sum(1)
    pairs = [best_pair(scores, planes, axis) for axis in (0, 1)]
    if all(pairs):
        rows = (*pairs[0], *pairs[1])
        if min(width_between_planes(planes, *p) for p in pairs) < ROOM_WIDTH_THRESHOLD or not aligned(planes, rows):
            return None
        centre = room_center(planes, rows)
        return Candidate(rows, centre) if near_cluster(centre, points) else None
    pair = pairs[0] or pairs[1]
    if pair is None or width_between_planes(planes, *pair) < ROOM_WIDTH_THRESHOLD:
        return None
    close = points[near[list(pair)].any(0)]
    q = 0.5 * (close.min(0) + close.max(0))
    centre = corridor_center(planes, *pair, q)
    return Candidate(pair, centre) if near_cluster(centre, points) else None


def deduplicated(candidates: Sequence[Candidate]) -> list[Candidate]:
    """What S-Graphs' back end keeps of one batch (§2.4): a room with the planes of an earlier one within
    ``ROOM_DIST_THRESHOLD`` is that room; a corridor near a room or sharing a room's pair is absorbed; a corridor
    near an earlier one or with its pair is that corridor."""
    rooms = [c for c in candidates if len(c.rows) == ROOM_PLANES]
    corridors = [c for c in candidates if len(c.rows) != ROOM_PLANES]
    kept: list[Candidate] = []
    for c in rooms:
        if not any(set(c.rows) == set(k.rows) and _close(c, k) for k in kept):
            kept.append(c)
    for c in corridors:
        if not any(_close(c, k) or set(c.rows) <= set(k.rows) for k in kept):
            kept.append(c)
    return kept


def _close(a: Candidate, b: Candidate) -> bool:
    return bool(np.linalg.norm(a.centre - b.centre) < ROOM_DIST_THRESHOLD)


# --- the room factor -------------------------------------------------------------------------------------------


def sgraphs_room_centre(planes: Sequence[gtsam.OrientedPlane3]) -> tuple[np.ndarray, list[np.ndarray]]:
    """S-Graphs' room centre from four plane variables (x1, x2, y1, y2 in any order) and its Jacobians: with f_k =
    −d_k·n_k each plane's point nearest the origin, ``ρ = ½ Σ_k f_k[:2]`` (the X pair's midpoint plus the Y pair's,
    ``edge_room.cpp``); ``∂ρ/∂v_k = −½ [d_k·B_k, n_k]`` (xy rows) in the plane's local coordinates (the normal's
    ``Unit3`` basis B_k, then d)."""
    centre = np.zeros(2)
    jacobians = []
    for plane in planes:
        a, b, c, d = plane.planeCoefficients()
        n = np.array([a, b, c])
        centre -= 0.5 * d * n[:2]
        jacobian = np.empty((2, 3))
        jacobian[:, :2] = -0.5 * d * plane.normal().basis()[:2]
        jacobian[:, 2] = -0.5 * n[:2]
        jacobians.append(jacobian)
    return centre, jacobians


def sgraphs_room_factor(room: int, planes: Sequence[int], covariance: np.ndarray | None = None) -> gtsam.CustomFactor:
    """S-Graphs' room factor as a GTSAM ``CustomFactor``: ``e = ρ' − ½ Σ_k f_k[:2]`` on the ``Point2`` key ``room``
    and the four ``OrientedPlane3`` keys ``planes`` (x1, x2, y1, y2; ``room_key``, ``plane_key``), with exact
    Jacobians; ``covariance`` (2×2) defaults to the classic ``CLASSIC_VARIANCE``·I."""
    planes = [int(k) for k in planes]
    if len(planes) != ROOM_PLANES or len(set(planes)) != ROOM_PLANES or room in planes:
        raise InvalidInputError(
            f"an S-Graphs room factor needs one room key and {ROOM_PLANES} distinct plane keys, "
            f"got {len(planes)} plane keys"
        )
    covariance = checked_covariance(CLASSIC_VARIANCE * np.eye(2) if covariance is None else covariance, "a room factor")

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list[np.ndarray] | None) -> np.ndarray:
        centre, per_plane = sgraphs_room_centre([values.atOrientedPlane3(k) for k in planes])
        if jacobians is not None:
            jacobians[0] = np.eye(2)
            for k, jacobian in enumerate(per_plane):
                jacobians[k + 1] = -jacobian
        return values.atPoint2(room) - centre

    return gtsam.CustomFactor(gtsam.noiseModel.Gaussian.Covariance(covariance), [room, *planes], error)


def sgraphs_factors(graph: ConceptGraph) -> list[gtsam.CustomFactor]:
    """One S-Graphs room factor per 4-plane room of ``graph`` (keys ``room_key``, ``plane_key``, the room's own
    covariance). Corridors get none here: S-Graphs' corridor factor ties a pair of planes to a point along their
    mid-line, another residual."""
    return [
        sgraphs_room_factor(room_key(r.id), [plane_key(p) for p in r.planes], np.array(r.covariance))
        for r in graph.rooms
        if len(r.planes) == ROOM_PLANES
    ]

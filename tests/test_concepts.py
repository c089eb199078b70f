"""Concept pieces on hand-made cases: pair classes, rooms, walls, and the tracker."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from f3dsg.concepts.pairs import confident_classes
from f3dsg.concepts.rooms import linkage_rooms, linkage_weights, room_communities
from f3dsg.concepts.tracker import CommunityTracker, TrackerSettings
from f3dsg.concepts.walls import wall_overlaps
from f3dsg.errors import InvalidInputError
from f3dsg.graph import NONE, SAME_ROOM
from f3dsg.scene import Plane


def test_confidence_is_the_mc_mean_of_the_winning_class_and_tau_e_rejects():
    # 2 passes, 3 pairs
    probabilities = torch.tensor(
        [
            [[0.1, 0.8, 0.1], [0.2, 0.3, 0.5], [0.6, 0.2, 0.2]],
            [[0.1, 0.6, 0.3], [0.2, 0.5, 0.3], [0.4, 0.3, 0.3]],
        ]
    )
    pair_index = torch.tensor([[0, 1, 2], [1, 2, 3]])
    out = confident_classes(probabilities, pair_index, tau_e=0.5)
    assert out.pairs.tolist() == [[0, 1], [1, 2], [2, 3]]
    assert out.confidence == pytest.approx([0.7, 0.4, 0.5])
    assert out.classes.tolist() == [SAME_ROOM, NONE, NONE]  # 0.4 < tau_e; the third is none anyway
    # the spread is the standard deviation over the passes (of 2 here: half the difference)
    assert out.spread[:, SAME_ROOM] == pytest.approx([0.1, 0.1, 0.05])


def test_rooms_are_communities_of_two_or_more():
    # two squares of same-room pairs joined by one weak pair
    square = [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)]
    pairs = np.array(square + [(a + 4, b + 4) for a, b in square] + [(3, 4)])
    confidence = np.array([0.9] * 12 + [0.55])
    rooms = room_communities(pairs, confidence)
    assert [sorted(r) for r, _ in rooms] == [[0, 1, 2, 3], [4, 5, 6, 7]]
    assert rooms[0][1] == pytest.approx(0.9)
    assert room_communities(np.zeros((0, 2), dtype=int), np.zeros(0)) == []


def test_linkage_rooms_weigh_the_none_pairs_across_an_opening():
    # two rooms of 4 planes seen into each other through an opening: one confident same-room pair
    # across (0.7) among 4 cross pairs of the proximity graph, the other three near 0; an L-shaped
    # room 8-9-10 whose arms 8 and 10 do not see each other (0.1) but both see 9
    square = [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)]
    pairs = square + [(a + 4, b + 4) for a, b in square] + [(3, 4), (2, 4), (3, 5), (2, 5)] + [(8, 9), (9, 10), (8, 10)]
    p = [0.9] * 12 + [0.7, 0.05, 0.05, 0.05] + [0.8, 0.8, 0.1]
    rooms = linkage_rooms(np.array(pairs), np.array(p), threshold=0.375)
    assert [sorted(r) for r, _ in rooms] == [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10]]
    assert rooms[0][1] == pytest.approx(0.9)
    assert rooms[2][1] == pytest.approx((0.8 + 0.8 + 0.1) / 3)
    # the cross pairs alone, mean 0.2125 across: merged only at a threshold below that
    assert len(linkage_rooms(np.array(pairs), np.array(p), threshold=0.2)) == 2
    assert linkage_rooms(np.zeros((0, 2), dtype=int), np.zeros(0), 0.375) == []
    assert linkage_rooms(np.array([(0, 1)]), np.array([0.3]), 0.375) == []  # below the threshold: no room of 2


def test_linkage_weights_let_the_pairs_the_passes_agree_on_decide():
    # two rooms of 4 planes (0.95 inside, so they form first) and two pairs between them, 0.1 and 0.9;
    # unweighted the mean across is 0.5 and the rooms merge
    square = [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)]
    pairs = np.array(square + [(a + 4, b + 4) for a, b in square] + [(3, 4), (2, 5)])
    p = np.array([0.95] * 12 + [0.1, 0.9])
    spread = np.array([0.0] * 12 + [0.18, 0.18])
    assert len(linkage_rooms(pairs, p, threshold=0.375)) == 1
    weights = linkage_weights(spread, floor=0.02)
    assert weights[:12] == pytest.approx(1.0) and weights[12] == pytest.approx(0.1)
    # weighted, both cross pairs are disputed alike: the mean stays 0.5
    assert len(linkage_rooms(pairs, p, threshold=0.375, weights=weights)) == 1
    spread[13] = 0.0  # now the 0.9 is agreed on and the 0.1 disputed: (0.9 + 0.1 · 0.1) / 1.1 = 0.83
    rooms = linkage_rooms(pairs, p, threshold=0.375, weights=linkage_weights(spread, floor=0.02))
    assert [sorted(r) for r, _ in rooms] == [list(range(8))]
    assert rooms[0][1] == pytest.approx((0.95 * 12 + 0.9 + 0.1 * 0.1) / 13.1)  # the weighted mean inside
    spread[13], spread[12] = 0.18, 0.0  # the 0.1 agreed on, the 0.9 disputed: (0.1 + 0.09) / 1.1 = 0.17
    assert len(linkage_rooms(pairs, p, threshold=0.375, weights=linkage_weights(spread, floor=0.02))) == 2
    assert linkage_weights(np.array([0.0, 0.3]), floor=math.inf) == pytest.approx([1.0, 1.0])


def test_linkage_rooms_refuse_bad_weights():
    pairs, p = np.array([(0, 1), (1, 2)]), np.array([0.9, 0.8])
    for weights in (np.ones(3), np.array([1.0, 0.0]), np.array([1.0, np.nan])):
        with pytest.raises(InvalidInputError):
            linkage_rooms(pairs, p, 0.375, weights=weights)
    with pytest.raises(InvalidInputError, match="one P"):
        linkage_rooms(pairs, p[:1], 0.375)


def _naive_average_linkage(pairs, p, threshold, weights):
    """Weighted average linkage by brute force: every step rescans all cluster pairs (the reference for the heap)."""
    clusters = {a: {a} for pair in pairs for a in pair}
    while True:
        links: dict[tuple[int, int], list[float]] = {}
        name = {a: min(c) for c in clusters.values() for a in c}
        for (i, j), q, w in zip(pairs, p, weights):
            a, b = sorted((name[i], name[j]))
            if a != b:
                link = links.setdefault((a, b), [0.0, 0.0])
                link[0] += w * q
                link[1] += w
        candidates = [(s / n, -a, -b) for (a, b), (s, n) in links.items() if s / n >= threshold]
        if not candidates:
            return sorted(sorted(c) for c in clusters.values() if len(c) >= 2)
        _, a, b = max(candidates)
        clusters[-a] |= clusters.pop(-b)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 11), st.integers(0, 11), st.integers(0, 8), st.sampled_from([1.0, 0.5, 0.25])),
        max_size=40,
    ),
    st.sampled_from([0.25, 0.375, 0.5, 0.625]),
    st.booleans(),
)
def test_linkage_rooms_equal_brute_force_average_linkage(rows, threshold, weighted):
    # probabilities in eighths, weights in binary fractions: sums are exact, so ties break the same way in both
    unique = {tuple(sorted((i, j))): (q / 8, w if weighted else 1.0) for i, j, q, w in rows if i != j}
    pairs, p, weights = list(unique), [v[0] for v in unique.values()], [v[1] for v in unique.values()]
    found = linkage_rooms(
        np.array(pairs, dtype=int).reshape(-1, 2),
        np.array(p),
        threshold=threshold,
        weights=np.array(weights) if weighted else None,
    )
    assert sorted(sorted(r) for r, _ in found) == _naive_average_linkage(pairs, p, threshold, weights)
    for room, confidence in found:  # the weighted mean P(same-room) of the pairs inside the room
        inside = [(q, w) for (i, j), q, w in zip(pairs, p, weights) if i in room and j in room]
        assert confidence == pytest.approx(sum(q * w for q, w in inside) / sum(w for _, w in inside))


def _wall(c, n, length):
    """How planes 0 and 1 overlap if they can be the two faces of one wall, else None."""
    ok, fo = wall_overlaps(c, n, length, np.array([0]), np.array([1]))
    return type(fo)(fo.overlap[0], fo.gap[0], fo.centroid[0]) if ok[0] else None


def _planes(*rows):
    c = np.array([r[0] for r in rows], dtype=float)
    n = np.array([r[1] for r in rows], dtype=float)
    length = np.array([r[2] for r in rows], dtype=float)
    return c, n, length


@pytest.mark.parametrize(
    "b, ok",
    [
        (((0.0, -0.2), (0, -1), 3.0), True),  # the other face of a 0.2 m wall
        (((0.0, -0.2), (0, 1), 3.0), False),  # parallel, not antiparallel
        (((0.0, 2.0), (0, -1), 3.0), False),  # facing each other across a 2 m room
        (((0.0, 0.2), (0, -1), 3.0), False),  # 0.2 m in front, facing away: across free space
        (((0.0, -1.5), (0, -1), 3.0), False),  # too thick for a wall
        (((0.0, -0.64), (0, -1), 3.0), True),  # a 0.6 m wall, its faces 2 cm off each way
        (((0.0, -0.7), (0, -1), 3.0), False),  # thicker than any wall under that noise
        (((2.9, -0.2), (0, -1), 3.0), False),  # overlap 0.1 m < 0.3 m
    ],
)
def test_wall_check(b, ok):
    c, n, length = _planes(((0.0, 0.0), (0, 1), 3.0), b)
    fo = _wall(c, n, length)
    assert (fo is not None) == ok
    if ok:
        assert fo.centroid == pytest.approx([0.0, b[0][1] / 2])
        swapped = _wall(c[::-1].copy(), n[::-1].copy(), length[::-1].copy())
        assert swapped.centroid == pytest.approx(fo.centroid)  # the order of the two faces does not matter


@pytest.mark.parametrize("tilt, ok", [(0.0, True), (25.0, True), (29.0, True), (31.0, False), (45.0, False)])
def test_a_short_face_whose_normal_is_off_by_up_to_30_degrees_is_still_a_face_of_the_wall(tilt, ok):
    """A robot-run map's 0.4 m plane on a wall end, its normal turned by ``tilt`` from the 2 m face's reversed one,
    0.12 m behind it: one wall up to ``MAX_ANTIPARALLEL_DEG`` (30°), two unrelated planes beyond."""
    turn = np.radians(tilt)
    c, n, length = _planes(((0.0, 0.0), (0, 1), 2.0), ((0.6, -0.12), (np.sin(turn), -np.cos(turn)), 0.4))
    fo = _wall(c, n, length)
    assert (fo is not None) == ok
    if ok:
        assert fo.gap == pytest.approx(0.12, abs=0.02)


def test_wall_gap_is_measured_where_the_faces_overlap():
    # a 6 m face and a 1 m face 0.1 m behind its far end, the short one's normal off by 5 deg: extended to the
    # long face's centroid 2.5 m away, the tilted line puts that centroid 0.12 m in front of it; at the shared
    # part the gap is the wall's 0.1 m
    tilt = np.radians(5.0)
    c, normals, length = _planes(((0.0, 0.0), (0, 1), 6.0), ((-2.5, -0.1), (np.sin(tilt), -np.cos(tilt)), 1.0))
    fo = _wall(c, normals, length)
    assert fo is not None and fo.gap == pytest.approx(0.1, abs=0.005)
    assert _wall(c[::-1].copy(), normals[::-1].copy(), length[::-1].copy()) is not None


def test_detection_settings_are_checked():
    from f3dsg.concepts import DetectionSettings
    from f3dsg.errors import InvalidInputError

    for bad in (
        dict(passes=0),
        dict(tau_e=1.5),
        dict(resolution=0.0),
        dict(k=0),
        dict(spread_floor=0.0),
        dict(spread_floor=-1.0),
        dict(spread_floor=float("nan")),
    ):
        with pytest.raises(InvalidInputError):
            DetectionSettings(**bad)
    assert DetectionSettings(spread_floor=math.inf).spread_floor == math.inf  # unweighted linkage


def _step(tracker, *communities):
    tracker.update([(frozenset(c), 0.9, None) for c in communities])
    return {t.id: set(t.members) for t in tracker.nodes()}


def test_a_room_growing_one_plane_at_a_time_keeps_its_id():
    tracker = CommunityTracker()
    seen = [_step(tracker, set(range(n))) for n in range(2, 8)]
    assert seen[0] == {}  # tentative after one sighting
    assert all(list(s) == [0] for s in seen[1:])
    assert seen[-1][0] == set(range(7))


def test_a_room_missing_for_one_step_keeps_its_id():
    tracker = CommunityTracker()
    _step(tracker, {1, 2, 3})
    _step(tracker, {1, 2, 3})
    during = _step(tracker)
    after = _step(tracker, {1, 2, 3, 4})
    assert list(during) == [0] and list(after) == [0]


PLANES_OF_A_ROOM = [
    Plane(0, (2.0, 0.0, 1.25), (0.0, 1.0, 0.0), 4.0),
    Plane(1, (4.0, 2.0, 1.25), (-1.0, 0.0, 0.0), 4.0),
    Plane(2, (2.0, 4.0, 1.25), (0.0, -1.0, 0.0), 4.0),
    Plane(3, (0.0, 2.0, 1.25), (1.0, 0.0, 0.0), 4.0),
]


@pytest.fixture
def model_seeds():
    """A detector whose Sem-GAT records the seed of each step's Monte-Carlo passes."""
    from f3dsg.concepts.detector import ConceptDetector
    from f3dsg.models.loading import load_sem_gat

    seeds = []

    class SeedSpy:
        def __init__(self, model):
            self.model = model

        def monte_carlo_probabilities(self, graph, passes, seed, sampled):
            seeds.append(seed)
            return self.model.monte_carlo_probabilities(graph, passes=passes, seed=seed, sampled=sampled)

    return ConceptDetector(SeedSpy(load_sem_gat()), incremental=False), seeds


def test_a_miss_decays_the_confidence_by_beta():
    tracker = CommunityTracker(TrackerSettings(beta=0.25))
    tracker.update([(frozenset({1, 2, 3}), 0.8, None)])
    tracker.update([])  # q_t = β·q_{t−1} + (1 − β)·0 on a miss
    assert tracker.tracks[0].confidence == pytest.approx(0.25 * 0.8)


def test_online_steps_share_one_set_of_dropout_masks(model_seeds):
    # every step draws the passes of the settings' seed: an unchanged plane set is detected alike at every step,
    # and the incremental detector's cached probabilities are those of a full forward
    detector, seeds = model_seeds
    graphs = [detector.update(PLANES_OF_A_ROOM) and detector.graph for _ in range(3)]
    assert seeds == [detector.settings.seed] * 3
    assert graphs[1] == graphs[2]


def test_a_community_seen_once_never_becomes_a_node():
    tracker = CommunityTracker()
    steps = [_step(tracker, {1, 2, 3}, {7, 8})] + [_step(tracker, {1, 2, 3}) for _ in range(5)]
    assert all(set(s) <= {0} for s in steps)
    assert all(t.members != frozenset({7, 8}) for t in tracker.tracks)  # retired


def test_matching_is_one_to_one_and_low_confidence_is_not_a_node():
    tracker = CommunityTracker(TrackerSettings(tau_sn=0.5, beta=0.5))
    tracker.update([(frozenset({1, 2, 3, 4}), 0.9, None)])
    # the room splits: only one half may continue the track, the other starts a new one
    tracker.update([(frozenset({1, 2, 3}), 0.9, None), (frozenset({4, 5}), 0.9, None)])
    assert sorted(t.id for t in tracker.tracks) == [0, 1]
    assert tracker.tracks[0].members == frozenset({1, 2, 3})
    tracker.update([(frozenset({1, 2, 3}), 0.1, None)])  # q = 0.5·0.9 + 0.5·0.1 = 0.5, not above 0.5
    assert [t.id for t in tracker.nodes()] == []


plane_sets = st.lists(st.frozensets(st.integers(0, 14), min_size=1, max_size=6), max_size=8)


@settings(max_examples=300, deadline=None)
@given(communities=plane_sets, others=plane_sets, unchanged=st.integers(0, 8))
def test_the_fast_assignment_is_the_dense_optimum(communities, others, unchanged):
    from scipy.optimize import linear_sum_assignment

    from f3dsg.concepts.tracker import assignment, iou

    tracks = others + communities[:unchanged]  # some communities equal to a track, as online
    rows, cols, weights = assignment(communities, tracks)
    dense = np.array([[iou(c, t) for t in tracks] for c in communities]).reshape(len(communities), len(tracks))
    best = dense[linear_sum_assignment(dense, maximize=True)].sum() if dense.size else 0.0
    assert weights.sum() == pytest.approx(best)
    assert len(set(rows.tolist())) == len(set(cols.tolist())) == len(rows)  # one to one
    assert all(w == iou(communities[r], tracks[c]) > 0 for r, c, w in zip(rows, cols, weights))


def _tracks_one_by_one(steps, settings):
    """The tracker's rules track by track (the reference for its arrays), matched by the same ``assignment``."""
    from f3dsg.concepts.tracker import assignment

    tracks, next_id = [], 0  # [id, members, confidence, hits, misses, payload]
    for communities in steps:
        matched, taken = {}, set()
        if tracks and communities:
            for r, c, w in zip(*assignment([m for m, _, _ in communities], [t[1] for t in tracks])):
                if w >= settings.tau_j:
                    matched[int(c)] = int(r)
                    taken.add(int(r))
        for c, track in enumerate(tracks):
            if c in matched:
                members, q, payload = communities[matched[c]]
                track[1:] = [members, settings.beta * track[2] + (1 - settings.beta) * q, track[3] + 1, 0, payload]
            else:
                track[2] *= settings.beta
                track[4] += 1
        tracks = [t for t in tracks if t[4] <= settings.max_misses]
        for r, (members, q, payload) in enumerate(communities):
            if r not in taken:
                tracks.append([next_id, members, q, 1, 0, payload])
                next_id += 1
        yield [tuple(t) for t in tracks]


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.lists(st.tuples(st.frozensets(st.integers(0, 9), min_size=1, max_size=4), st.floats(0, 1)), max_size=5),
        max_size=8,
    ),
    st.sampled_from([TrackerSettings(), TrackerSettings(tau_j=0.5, max_misses=0, beta=0.25)]),
)
def test_the_tracker_arrays_follow_its_rules_track_by_track(steps, tracking):
    steps = [[(members, q, (k, r)) for r, (members, q) in enumerate(step)] for k, step in enumerate(steps)]
    tracker = CommunityTracker(tracking)
    for communities, expected in zip(steps, _tracks_one_by_one(steps, tracking)):
        tracker.update(communities)
        assert [(t.id, t.members, t.confidence, t.hits, t.misses, t.payload) for t in tracker.tracks] == expected
        nodes = [t[0] for t in expected if t[3] >= tracking.confirm_hits and t[2] > tracking.tau_sn]
        assert [t.id for t in tracker.nodes()] == nodes


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"tau_j": 0.0}, "tau_j must lie in"),
        ({"tau_j": math.nan}, "tau_j must lie in"),
        ({"confirm_hits": 0}, "confirm_hits"),
        ({"max_misses": -1}, "max_misses"),
        ({"max_misses": 1.5}, "max_misses"),
        ({"beta": 1.0}, "beta must lie in"),
        ({"tau_sn": -0.1}, "tau_sn must lie in"),
    ],
)
def test_tracker_settings_refuse_values_that_break_tracking(bad, message):
    with pytest.raises(InvalidInputError, match=message):
        TrackerSettings(**bad)


def test_faces_seen_each_in_part_are_a_wall_when_the_overlap_may_be_negative():
    from f3dsg.concepts.walls import wall_overlaps

    # the two faces of a 0.2 m wall, seen over x in [0, 1.5] and [1.8, 3]: 0.3 m apart along it
    c, n, length = _planes(((0.75, 0.0), (0, 1), 1.5), ((2.4, -0.2), (0, -1), 1.2))
    for least, ok in ((0.3, False), (0.0, False), (-0.25, False), (-0.5, True)):
        found, fo = wall_overlaps(c, n, length, np.array([0]), np.array([1]), least)
        assert bool(found[0]) == ok, least
    assert fo.separation[0] == pytest.approx(0.3) and fo.gap[0] == pytest.approx(0.2)
    assert fo.centroid[0] == pytest.approx([1.65, -0.1])  # between the near ends, halfway through the wall

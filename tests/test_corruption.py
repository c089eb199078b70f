"""Corruption profiles: planes as a front end sees them, with the ground truth carried along."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import centreline_plan
from f3dsg.corruption import NORMAL_NOISE_LENGTH, PROFILES, CorruptionProfile, corrupt
from f3dsg.errors import InvalidInputError
from f3dsg.floorplan import derive_scene


@pytest.fixture
def corridor_scene():
    outline = [((0, 0), (12, 0)), ((12, 0), (12, 6)), ((12, 6), (0, 6)), ((0, 6), (0, 0))]
    inner = [((0, 2), (12, 2)), ((4, 2), (4, 6)), ((8, 2), (8, 6))]
    return derive_scene(centreline_plan(outline + inner))


def test_none_profile_keeps_the_scene(corridor_scene):
    out = corrupt(corridor_scene, "none")
    assert out.planes == corridor_scene.planes
    assert out.ground_truth == corridor_scene.ground_truth


def test_same_seed_same_scene(corridor_scene):
    assert corrupt(corridor_scene, "heavy", seed=3) == corrupt(corridor_scene, "heavy", seed=3)
    assert corrupt(corridor_scene, "heavy", seed=3) != corrupt(corridor_scene, "heavy", seed=4)


def test_split_pieces_inherit_room_and_walls(corridor_scene):
    profile = CorruptionProfile(split=0.999, split_gap=(0.1, 0.2))
    out = corrupt(corridor_scene, profile, seed=0)
    assert len(out.planes) > len(corridor_scene.planes)
    total = sum(p.length for p in out.planes)
    assert total < sum(p.length for p in corridor_scene.planes)
    # every piece still belongs to exactly one room, and rooms keep their number
    members = [pid for r in out.ground_truth.rooms for pid in r.planes]
    assert sorted(members) == sorted(p.id for p in out.planes)
    assert len(out.ground_truth.rooms) == len(corridor_scene.ground_truth.rooms)
    # every ground-truth wall of pieces joins pieces of the two faces of an original wall and overlaps
    for wall in out.ground_truth.walls:
        a, b = (out.plane(pid) for pid in wall.planes)
        assert np.dot(a.normal, b.normal) == pytest.approx(-1.0)
    assert len(out.ground_truth.walls) >= len(corridor_scene.ground_truth.walls)


def test_dropout_removes_planes_from_rooms_and_walls(corridor_scene):
    out = corrupt(corridor_scene, CorruptionProfile(dropout=0.5), seed=1)
    kept = {p.id for p in out.planes}
    assert 0 < len(kept) < len(corridor_scene.planes)
    for r in out.ground_truth.rooms:
        assert set(r.planes) <= kept
    assert len(out.ground_truth.walls) < len(corridor_scene.ground_truth.walls)


def test_noise_has_the_documented_size(corridor_scene):
    profile = CorruptionProfile(position_noise=0.03, normal_noise=np.radians(2.0))
    angles, offsets = [], []
    for seed in range(40):
        out = corrupt(corridor_scene, profile, seed=seed)
        for clean, noisy in zip(corridor_scene.planes, out.planes):
            n0, n1 = np.array(clean.normal[:2]), np.array(noisy.normal[:2])
            scale = min(1.0, NORMAL_NOISE_LENGTH / clean.length)  # long planes are fitted better
            angles.append(np.arctan2(n0[0] * n1[1] - n0[1] * n1[0], n0 @ n1) / scale)
            offsets.append((np.array(noisy.centroid[:2]) - clean.centroid[:2]) @ n0)
    assert np.degrees(np.std(angles)) == pytest.approx(2.0, rel=0.2)
    assert np.std(offsets) == pytest.approx(0.03, rel=0.2)


def test_shuffled_ids_are_a_permutation(corridor_scene):
    out = corrupt(corridor_scene, CorruptionProfile(shuffle_ids=True), seed=2)
    assert sorted(p.id for p in out.planes) == list(range(len(corridor_scene.planes)))
    by_length = sorted(round(p.length, 6) for p in out.planes)
    assert by_length == sorted(round(p.length, 6) for p in corridor_scene.planes)


def test_profiles_validate():
    assert set(PROFILES) >= {"none", "frontend", "heavy"}
    with pytest.raises(InvalidInputError, match="dropout"):
        CorruptionProfile(dropout=1.5)
    with pytest.raises(InvalidInputError, match="split_gap"):
        CorruptionProfile(split_gap=(0.5, 0.1))
    square = derive_scene(centreline_plan([((0, 0), (4, 0)), ((4, 0), (4, 4)), ((4, 4), (0, 4)), ((0, 4), (0, 0))]))
    for seed in (-1, 1.5, True, 2**32):
        with pytest.raises(InvalidInputError, match="seed must be an integer"):
            corrupt(square, "frontend", seed=seed)
    with pytest.raises(InvalidInputError, match="unknown corruption profile 'wild'"):
        corrupt(
            derive_scene(centreline_plan([((0, 0), (4, 0)), ((4, 0), (4, 4)), ((4, 4), (0, 4)), ((0, 4), (0, 0))])),
            "wild",
        )


def test_a_wall_seen_in_part_is_still_a_wall_with_the_plans_centroid(corridor_scene):
    """DESIGN.md §5: the overlap is judged on the plan, so two faces of a wall whose observed pieces no longer
    overlap are still a wall, and its centroid is where the faces overlap on the plan."""
    from f3dsg.geometry import facing_overlap

    plan_centroids = {w.centroid for w in corridor_scene.ground_truth.walls}
    overlaps = []
    for seed in range(30):
        out = corrupt(corridor_scene, CorruptionProfile(occlusion=0.999), seed=seed)
        assert {w.centroid for w in out.ground_truth.walls} <= plan_centroids
        # no split: at most one pair per wall (none where a face's piece no longer reaches the wall at all)
        assert len({w.centroid for w in out.ground_truth.walls}) == len(out.ground_truth.walls)
        for wall in out.ground_truth.walls:
            a, b = (out.plane(p) for p in wall.planes)
            overlaps.append(
                facing_overlap(
                    np.array(a.centroid[:2]), a.normal_2d, a.length, np.array(b.centroid[:2]), b.normal_2d, b.length
                ).overlap
            )
    assert min(overlaps) < 0.3  # walls that the former rule (observed overlap ≥ 0.3 m) dropped

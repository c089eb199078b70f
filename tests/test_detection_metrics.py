"""Detection metrics on hand-made cases, values worked out by hand."""

import math

import pytest

from f3dsg.evaluate.detection import community_variance, entity_metrics, match_entities


def test_plane_level_counts_with_hungarian_matching():
    truth = [{1, 2, 3, 4}, {5, 6, 7, 8, 9, 10}]
    predicted = [{1, 2, 3, 5}, {6, 7, 8}, {11, 12}]
    # P1 pairs with the 4-plane room (3 shared), P2 with the 6-plane room (3 shared), P3 with nothing
    m = entity_metrics(predicted, truth)
    assert (m.total.tp, m.total.fp, m.total.fn) == (6, 3, 4)
    assert m.total.precision == pytest.approx(6 / 9)
    assert m.total.recall == pytest.approx(6 / 10)
    assert m.total.iou == pytest.approx(6 / 13)
    assert m.by_size[4].iou == pytest.approx(3 / 5)
    assert m.by_size[6].iou == pytest.approx(3 / 6)


def test_matching_is_one_to_one():
    # both predictions overlap the big room most, but only one may take it
    truth = [frozenset({1, 2, 3, 4, 5}), frozenset({6, 7})]
    predicted = [frozenset({1, 2, 3}), frozenset({4, 5, 6})]
    assert sorted(match_entities(predicted, truth)) == [(0, 0), (1, 1)]
    m = entity_metrics(predicted, truth)
    assert (m.total.tp, m.total.fp, m.total.fn) == (4, 2, 3)


def test_unmatched_truth_counts_as_false_negatives_and_empty_cases():
    m = entity_metrics([], [{1, 2}, {3, 4, 5}])
    assert (m.total.tp, m.total.fp, m.total.fn) == (0, 0, 5)
    assert m.total.iou == 0.0
    nothing = entity_metrics([], []).total  # nothing to count: undefined, not perfect
    assert math.isnan(nothing.iou) and math.isnan(nothing.recall) and math.isnan(nothing.precision)
    assert entity_metrics([{1, 2}], []).total.precision == 0.0
    assert math.isnan(entity_metrics([{1, 2}], []).total.recall)


def test_metrics_accumulate_over_scenes():
    m = entity_metrics([{1, 2}], [{1, 2}])
    entity_metrics([{1}], [{1, 2}], into=m)
    assert (m.total.tp, m.total.fp, m.total.fn) == (3, 0, 1)


def test_draws_of_a_test_set_pool_their_counts_and_keep_each_draws_iou():
    """``pooled_draws``: two draws of one set count as one set of both draws' entities (by size too), and each
    draw's own IoU is kept for the spread between draws."""
    from f3dsg.evaluate.detection_report import ENTITIES, pooled_draws

    def draw(predicted: list[set[int]]) -> dict:
        return {"rect": {"scenes": 1, **{entity: entity_metrics(predicted, [{1, 2, 3, 4}]) for entity in ENTITIES}}}

    one, two = draw([{1, 2, 3, 4}]), draw([{1, 2}])
    pooled = pooled_draws([one, two])["rect"]
    assert (pooled["rooms"].total.tp, pooled["rooms"].total.fp, pooled["rooms"].total.fn) == (6, 0, 2)
    assert pooled["walls"].by_size[4].iou == pytest.approx(6 / 8)
    assert pooled["scenes"] == 1 and pooled["draws"] == 2 and pooled["draw_iou"]["rooms"] == [1.0, 0.5]
    assert (one["rect"]["rooms"].total.tp, one["rect"]["rooms"].total.fn) == (4, 0)  # the draws are left as they were


def test_community_variance():
    snapshots = [{1: {1, 2}}, {1: {1, 2, 3}}, {1: {1, 3}, 2: {5, 6}}]
    # step 1: plane 3 joins (1); step 2: plane 2 leaves track 1, track 2 appears with 2 planes (3)
    assert community_variance(snapshots) == pytest.approx(2.0)
    assert community_variance(snapshots[:1]) == 0.0
    assert community_variance([{1: {1, 2}}, {}]) == pytest.approx(2.0)

"""Incremental detection: the graph, Sem-GAT's states and the online detector equal a full re-detect after any edit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import storey_above
from f3dsg.concepts import ConceptDetector
from f3dsg.concepts.detector import STAGES, DetectionSettings, IncrementalState, StageClock, observe
from f3dsg.concepts.location import Locator
from f3dsg.concepts.pairs import confident_classes
from f3dsg.corruption import corrupt
from f3dsg.evaluate.benchmark import benchmark_online
from f3dsg.floorplan import derive_scene
from f3dsg.floorplan.synthetic import generate_floorplan
from f3dsg.graph import build_proximity_graph
from f3dsg.graph_update import IncrementalGraph
from f3dsg.models.loading import load_sem_gat
from f3dsg.models.sem_gat import EDGE_BLOCK
from f3dsg.models.sem_gat_states import NODE_BLOCK, PAIR_BLOCK, SemGATStates
from f3dsg.scene import Scene

GRAPH_TENSORS = ("x", "edge_index", "edge_attr", "pair_index", "pair_edges", "plane_ids")


def _scene(environment: str, seed: int, corrupted: bool = True) -> Scene:
    scene = derive_scene(generate_floorplan(environment, seed=seed))
    return corrupt(scene, "frontend", seed=seed) if corrupted else scene


CLEAN = _scene("rect", 0, corrupted=False)  # a clean plan: many exactly equal distances (k-NN ties)
NOISY = _scene("l-shaped", 1)


def _arrays(planes) -> tuple[np.ndarray, ...]:
    arrays = Scene(tuple(planes)).arrays()
    return arrays["ids"], arrays["centroids"][:, :2], arrays["normals"], arrays["lengths"]


def _edited(planes: list, edit: tuple, new_id: int) -> list:
    """One edit as a robot's map makes it: a plane moved along its normal, grown, removed, a new one, or two
    planes listed in each other's place."""
    kind, index, amount = edit
    planes = list(planes)
    index %= len(planes)
    plane = planes[index]
    if kind == "move":
        shift = amount * np.asarray(plane.normal[:2])
        planes[index] = dataclasses.replace(
            plane, centroid=(plane.centroid[0] + shift[0], plane.centroid[1] + shift[1], plane.centroid[2])
        )
    elif kind == "grow":
        planes[index] = dataclasses.replace(plane, length=plane.length + abs(amount))
    elif kind == "remove" and len(planes) > 3:
        planes.pop(index)
    elif kind == "swap":  # the map lists two planes in each other's place
        other = int(amount * 1000) % len(planes)
        planes[index], planes[other] = planes[other], planes[index]
    elif kind == "insert":
        copy = dataclasses.replace(
            plane, id=new_id, centroid=(plane.centroid[0] + amount, plane.centroid[1] - amount, plane.centroid[2])
        )
        planes.insert(index, copy)
    return planes


EDITS = st.lists(
    st.lists(
        st.tuples(
            st.sampled_from(["move", "grow", "remove", "insert", "swap"]),
            st.integers(0, 10_000),
            st.sampled_from([0.0, 0.03, -0.2, 0.5, 1.5]),
        ),
        min_size=1,
        max_size=6,
    ),
    min_size=1,
    max_size=4,
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(steps=EDITS, clean=st.booleans(), k=st.sampled_from([4, 8]))
def test_incremental_graph_equals_a_rebuild_after_any_edits(steps, clean, k):
    planes = list((CLEAN if clean else NOISY).planes)
    graph, new_id = IncrementalGraph(k), 10_000
    graph.update(*_arrays(planes))
    for edits in steps:
        for edit in edits:
            planes, new_id = _edited(planes, edit, new_id), new_id + 1
        change = graph.update(*_arrays(planes))
        rebuilt = build_proximity_graph(Scene(tuple(planes)), k=k)
        for name in GRAPH_TENSORS:
            assert torch.equal(getattr(change.graph, name), getattr(rebuilt, name)), name


def test_incremental_graph_reports_what_changed():
    planes = list(NOISY.planes)
    graph = IncrementalGraph(8)
    first = graph.update(*_arrays(planes))
    assert (first.node_from == -1).all() and first.new_lengths.all()
    same = graph.update(*_arrays(planes))
    assert (same.node_from == np.arange(len(planes))).all() and (same.node_to == np.arange(len(planes))).all()
    assert (same.pair_from == np.arange(len(same.pair_from))).all()
    assert not same.new_lengths.any() and not same.touched.any()
    grown = graph.update(*_arrays(_edited(planes, ("grow", 3, 0.2), 0)))
    assert np.flatnonzero(grown.new_lengths).tolist() == [3] and np.flatnonzero(grown.moved).tolist() == [3]
    assert not same.moved.any() and first.moved.all()
    assert grown.touched[3] and 0 < (grown.pair_from < 0).sum() < len(grown.pair_from) / 2


@pytest.fixture(scope="module")
def sem_gat():
    return load_sem_gat()


@pytest.mark.parametrize(
    "sampled, pair_block", [("all", PAIR_BLOCK), ("decoder", PAIR_BLOCK), ("all", 5), ("decoder", 7)]
)
def test_sem_gat_states_equal_a_full_forward_after_random_edits(sem_gat, sampled, pair_block, monkeypatch):
    # pairs decoded, nodes renewed and edges updated in blocks give the same numbers
    small = pair_block < PAIR_BLOCK
    monkeypatch.setattr("f3dsg.models.sem_gat_states.PAIR_BLOCK", pair_block)
    monkeypatch.setattr("f3dsg.models.sem_gat_states.NODE_BLOCK", pair_block if small else NODE_BLOCK)
    for module in ("sem_gat", "sem_gat_states"):
        monkeypatch.setattr(f"f3dsg.models.{module}.EDGE_BLOCK", pair_block if small else EDGE_BLOCK)
    rng = np.random.default_rng(3)
    planes = list(_scene("eight-plane", 2).planes)
    states, graph, new_id = SemGATStates(sem_gat, passes=10, seed=7, sampled=sampled), IncrementalGraph(), 10_000
    most_pairs = 0
    for step in range(5):
        if step:
            # a keyframe's worth of change around one spot: the planes nearest to a random plane
            centroids = np.array([p.centroid[:2] for p in planes])
            spot = centroids[rng.integers(len(planes))]
            nearest = np.argsort(np.hypot(*(centroids - spot).T))[:6]
            for index in sorted(nearest, reverse=True):
                kind = str(rng.choice(["move", "grow", "remove", "insert", "swap"]))
                edit = (kind, int(index), float(rng.normal(0, 0.1)))
                planes, new_id = _edited(planes, edit, new_id), new_id + 1
        change = graph.update(*_arrays(planes))
        probabilities = states.update(change)
        full = sem_gat.monte_carlo_probabilities(
            build_proximity_graph(Scene(tuple(planes))), passes=10, seed=7, sampled=sampled
        )
        assert probabilities.shape == full.shape
        # blocks of 5 or 7 rows sum their float32 products in another order than one block: 2e-6 there
        assert (probabilities - full).abs().max() <= (2e-6 if small else 1e-6)
        if step:
            assert (change.pair_from >= 0).any()  # most pairs were carried, not recomputed
        if sampled == "decoder":  # kept edge states: one slot per pair, its two rows for the pair's two edges
            rows, pairs = states.edge_rows, len(change.pair_from)
            assert len(np.unique(rows)) == len(rows) == 2 * pairs
            assert np.array_equal(rows[:pairs] // 2, rows[pairs:] // 2)
            most_pairs = max(most_pairs, pairs)
            assert len(states.edges[0]) <= 2 * (most_pairs * 9 // 8 + 1)  # freed slots are taken again


class CountingLocator(Locator):
    """The shipped Met-GNNs, counting the concepts they are asked to locate."""

    def __init__(self) -> None:
        super().__init__()
        self.located = 0

    def locate(self, kind, communities, *planes, seed=0):
        self.located += len(communities)
        return super().locate(kind, communities, *planes, seed=seed)


def _same_concepts(mine, theirs):
    """``mine`` after checking that it holds the rooms and walls of ``theirs``: ids, planes, centroids, confidences."""
    for a, b in ((mine.rooms, theirs.rooms), (mine.walls, theirs.walls)):
        assert [(c.id, c.planes) for c in a] == [(c.id, c.planes) for c in b]
        assert np.allclose([c.centroid for c in a], [c.centroid for c in b], atol=1e-6)
        assert np.allclose([c.confidence for c in a], [c.confidence for c in b], atol=1e-6)
    return mine


def test_online_detector_finds_what_a_full_redetect_finds(sem_gat):
    scene = _scene("l-shaped", 4)
    rng = np.random.default_rng(5)
    order = rng.permutation(len(scene.planes))
    locator = CountingLocator()
    incremental = ConceptDetector(sem_gat, locator=locator)
    full = ConceptDetector(sem_gat, incremental=False)
    planes = list(scene.planes)
    for step, known in enumerate((12, 20, 30, len(planes), len(planes))):
        if step == 4:
            planes = _edited(planes, ("move", int(order[0]), 0.05), 0)
        subset = [planes[i] for i in sorted(order[:known])]
        before = locator.located
        incremental.update(subset)
        full.update(subset)
        a = _same_concepts(incremental.graph, full.graph)
        if step == 4:  # one plane moved: only the concepts it belongs to are located again
            assert 0 < locator.located - before < len(a.rooms) + len(a.walls)
    # pruned to the last step's concepts, each once
    found = incremental.found
    assert len(incremental.carried.locations) == len(found.rooms) + len(found.walls)


def test_online_detector_over_storeys_that_appear_change_and_go_finds_what_a_full_redetect_finds(sem_gat):
    ground = list(_scene("l-shaped", 4).planes)
    upper = list(storey_above(_scene("rect", 2).planes, 50_000))
    incremental, full = ConceptDetector(sem_gat), ConceptDetector(sem_gat, incremental=False)
    steps = (ground, ground + upper[:20], ground + upper, _edited(ground, ("move", 3, 0.05), 0) + upper, upper)
    for planes in steps:
        incremental.update(planes)
        full.update(planes)
        a = _same_concepts(incremental.graph, full.graph)
    assert a.rooms and all(min(c.planes) >= 50_000 for c in a.rooms + a.walls)


@pytest.mark.parametrize("environment", ["l-shaped", "mixed"])
def test_rooms_and_walls_of_steady_pairs_are_carried_and_equal_a_full_redetect(sem_gat, environment):
    planes = list(_scene(environment, 4).planes)
    moved = _edited(planes, ("move", 5, 0.05), 0)
    grown = _edited(_edited(moved, ("insert", 9, 0.3), 20_000), ("remove", 2, 0.0), 0)
    carried, found = IncrementalState(sem_gat, DetectionSettings()), []
    reordered = grown[::-1]
    for step in (planes, planes, moved, grown, reordered, _edited(reordered, ("move", 7, 0.04), 0)):
        mine, theirs = observe(sem_gat, Scene(tuple(step)), carried=carried), observe(sem_gat, Scene(tuple(step)))
        for kind in ("rooms", "walls"):
            assert len(getattr(mine, kind)) == len(getattr(theirs, kind)) > 0
            for a, b in zip(getattr(mine, kind), getattr(theirs, kind)):
                assert a.planes == b.planes and math.isclose(a.confidence, b.confidence, abs_tol=1e-6)
                assert np.array_equal(a.location.centroid, b.location.centroid)
        found.append(mine)
        if len(found) == 2:  # nothing changed: every pair steady, every room and wall the one before
            assert carried.steady.all()
            assert all(a is b for a, b in zip(found[0].rooms + found[0].walls, found[1].rooms + found[1].walls))
        if len(found) == 3:  # one plane moved: the pairs its change reaches are not steady, the other rooms carried
            assert 0 < carried.steady.sum() < len(carried.steady)
            assert 0 < sum(any(a is b for b in found[1].rooms) for a in mine.rooms) < len(mine.rooms)


def test_the_online_benchmark_times_both_detectors_on_the_same_steps(tmp_path):
    result = benchmark_online(sizes=(60,), changes=(1, 8), repeat=2, out_png=str(tmp_path / "online.png"))
    assert [s.changed for s in result.steps] == [1, 8]
    for step in result.steps:
        assert step.equal and step.map_planes >= 50 and step.incremental_s > 0 and step.full_s > 0
        assert step.incremental_mean_s > 0 and step.full_mean_s > 0  # of 2 steps, the median is their mean
        assert math.isclose(step.incremental_mean_s, step.incremental_s) and math.isclose(step.full_mean_s, step.full_s)
        assert list(step.incremental_stages_s) == list(STAGES) and all(t >= 0 for t in step.full_stages_s.values())
        assert 0 < sum(step.incremental_stages_s.values()) <= step.incremental_mean_s * 1.5
        assert step.full_stages_s["sem-gat"] > 0 and step.incremental_stages_s["sem-gat"] > 0
    assert (tmp_path / "online.png").stat().st_size > 0 and "full re-detect" in str(result)
    assert result.as_dict()["steps"][1]["changed"] == 8


def test_pair_classes_carried_from_step_to_step_equal_those_of_a_full_forward(sem_gat):
    planes, chosen = list(_scene("l-shaped", 4).planes), DetectionSettings()
    carried = IncrementalState(sem_gat, chosen)
    for step in (planes, _edited(planes, ("move", 5, 0.05), 0), _edited(planes, ("remove", 3, 0.0), 0)):
        scene = Scene(tuple(step))
        mine = carried.classes(scene, chosen.tau_e, StageClock())
        graph = build_proximity_graph(scene, k=chosen.k)
        probabilities = sem_gat.monte_carlo_probabilities(
            graph, passes=chosen.passes, seed=chosen.seed, sampled=chosen.sampled
        )
        theirs = confident_classes(probabilities, graph.pair_index, chosen.tau_e)
        assert np.array_equal(mine.pairs, theirs.pairs) and np.array_equal(mine.classes, theirs.classes)
        assert mine.mean.dtype == theirs.mean.dtype == np.float32
        assert np.allclose(mine.mean, theirs.mean, atol=1e-6) and np.allclose(mine.spread, theirs.spread, atol=1e-6)
        assert np.allclose(mine.confidence, theirs.confidence, atol=1e-6)
    assert 0 < carried.states.renewed.sum() < len(carried.states.renewed)  # some pairs' statistics were carried


def test_a_dropped_detector_and_its_plane_sets_are_freed_without_the_cyclic_collector(sem_gat):
    # a robot run makes a plane set every step and may drop a detector: no reference cycle may keep either (and their
    # states, 125 MB on 5,000 planes) alive until a collection
    import gc
    import weakref

    detector = ConceptDetector(sem_gat, locator=Locator())
    scenes = [NOISY, Scene(NOISY.planes[:-3])]
    for scene in scenes:
        detector.update(scene)
    gone = [weakref.ref(detector.carried), weakref.ref(scenes[1])]
    gc.disable()
    try:
        del detector, scenes, scene
        assert [ref() for ref in gone] == [None, None]
    finally:
        gc.enable()

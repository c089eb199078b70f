"""Scene and concept-graph model: validation, JSON formats, and robustness to junk input."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import run_cli
from f3dsg.errors import InvalidInputError
from f3dsg.scene import (
    Concept,
    ConceptGraph,
    Plane,
    Scene,
    json_ready,
    read_graph,
    read_scene,
    write_graph,
    write_json,
    write_scene,
)


def _plane(pid=0, **kw):
    data = {"id": pid, "centroid": [1.0, 2.0, 1.25], "normal": [0.0, 1.0, 0.0], "length": 3.0}
    data.update(kw)
    return data


def _scene(planes, **extra):
    return {"format": "f3dsg.scene/1", "planes": planes, **extra}


def test_scene_round_trip(tmp_path, two_room_plan):
    from f3dsg.floorplan import derive_scene

    scene = derive_scene(two_room_plan)
    write_scene(scene, tmp_path / "s.json")
    again = read_scene(tmp_path / "s.json")
    assert again == scene
    assert json.loads((tmp_path / "s.json").read_text())["format"] == "f3dsg.scene/1"


def test_graph_round_trip(tmp_path):
    graph = ConceptGraph(
        rooms=(Concept(1000, (0, 1, 2), (1.0, 2.0), ((0.01, 0.002), (0.002, 0.02)), 0.9),),
        walls=(Concept(2000, (3, 4), (0.5, 0.0), ((1e-4, 0.0), (0.0, 1e-4)), 0.7),),
    )
    write_graph(graph, tmp_path / "g.json")
    assert read_graph(tmp_path / "g.json") == graph


@pytest.mark.parametrize(
    "planes, message",
    [
        ([_plane(centroid=[math.nan, 0, 0])], "plane 0 centroid has a non-finite value"),
        ([_plane(normal=[0, 0.5, 0])], "plane 0 normal is not a unit vector"),
        ([_plane(normal=[0, 0, 0])], "plane 0 normal is not a unit vector"),
        ([_plane(normal=[0, 0, 1])], "not horizontal"),
        ([_plane(length=0)], "plane 0 length must be positive"),
        ([_plane(length=-1)], "plane 0 length must be positive"),
        ([_plane(length=1e9)], "absurdly large"),
        ([_plane(length=1e-300)], "plane 0 length 1e-300 m is shorter than 0.001 m"),
        ([_plane(height=1e-6)], "plane 0 height 1e-06 m is shorter than 0.001 m"),
        ([_plane(centroid=[1e12, 0, 0])], "absurd value"),
        ([_plane(0), _plane(0)], "duplicate plane id 0"),
        ([_plane(id="a")], "plane id must be an integer"),
        ([_plane(id=True)], "plane id must be an integer"),
        ([{"id": 0, "centroid": [0, 0, 0]}], "has no 'normal'"),
        ([_plane(centroid=[0, 0])], "must have 3 values"),
        ([_plane(centroid="105")], "plane 0 centroid must be a list of 3 numbers, got '105'"),
        ([_plane(centroid=[True, 0, 0])], "plane 0 centroid must be a list of 3 numbers"),
        ([_plane(centroid={"x": 0, "y": 0, "z": 0})], "plane 0 centroid must be a list of 3 numbers"),
        ([_plane(length="3.8")], "plane 0 length must be a number, got '3.8'"),
        ([_plane(height="2.5")], "plane 0 height must be a number"),
    ],
)
def test_bad_planes_are_named(planes, message):
    with pytest.raises(InvalidInputError, match=message):
        Scene.from_dict(_scene(planes))


def test_ground_truth_must_refer_to_known_planes():
    gt = {"rooms": [{"id": 0, "planes": [0, 7], "centroid": [0, 0], "polygon": [[0, 0], [1, 0], [1, 1]]}]}
    with pytest.raises(InvalidInputError, match=r"ground-truth room 0 refers to unknown plane ids \[7\]"):
        Scene.from_dict(_scene([_plane(0)], ground_truth=gt))


def test_a_room_needs_planes():
    room = {"id": 4, "planes": [], "centroid": [0, 0], "covariance": [[1, 0], [0, 1]], "confidence": 1}
    with pytest.raises(InvalidInputError, match="concept 4 has no planes"):
        ConceptGraph.from_dict({"format": "f3dsg.graph/1", "rooms": [room], "walls": []})


def test_nan_is_refused_where_it_is(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text(
        '{"format": "f3dsg.scene/1", "planes": [' + json.dumps(_plane(0)) + ', {"id": 7, "centroid": '
        '[1, NaN, 0], "normal": [1, 0, 0], "length": 2}]}'
    )
    with pytest.raises(
        InvalidInputError, match=r"scene.json: JSON contains NaN at planes\[1\] \(id 7\)\.centroid\[1\]"
    ):
        read_scene(path)


def test_wall_needs_exactly_two_planes():
    wall = {"id": 5, "planes": [0], "centroid": [0, 0], "covariance": [[1, 0], [0, 1]], "confidence": 1}
    with pytest.raises(InvalidInputError, match="wall 5 must have exactly 2 planes"):
        ConceptGraph.from_dict({"format": "f3dsg.graph/1", "rooms": [], "walls": [wall]})


@pytest.mark.parametrize(
    "covariance, confidence, message",
    [
        ([[1, 2], [0, 1]], 0.5, "not symmetric"),
        ([[1, 0], [0, -1]], 0.5, "not positive semi-definite"),
        ([[1, 0], [0, 1]], 1.5, r"confidence must lie in \[0, 1\]"),
        ([[1, 0]], 0.5, "2x2"),
    ],
)
def test_bad_concepts_are_named(covariance, confidence, message):
    room = {"id": 3, "planes": [0, 1], "centroid": [0, 0], "covariance": covariance, "confidence": confidence}
    with pytest.raises(InvalidInputError, match=message):
        ConceptGraph.from_dict({"format": "f3dsg.graph/1", "rooms": [room], "walls": []})


def test_a_concept_believed_anew_equals_one_made_whole_and_its_belief_is_checked():
    room = Concept(3, (0, 1), (0.5, 2.0), ((0.1, 0.0), (0.0, 0.2)), 0.5)
    moved = room.believed((0.3, 0.4), 0.75)
    assert moved == Concept(3, (0, 1), (0.5, 2.0), ((0.3, 0.0), (0.0, 0.4)), 0.75) and room.confidence == 0.5
    assert room.believed((np.float64(0.3), 1), 1) == Concept(3, (0, 1), (0.5, 2.0), ((0.3, 0.0), (0.0, 1.0)), 1.0)
    with pytest.raises(InvalidInputError, match=r"concept 3 confidence must lie in \[0, 1\]"):
        room.believed((0.3, 0.4), 1.5)
    with pytest.raises(InvalidInputError, match="concept 3 covariance is not positive semi-definite"):
        room.believed((0.3, -0.4), 0.5)
    with pytest.raises(InvalidInputError, match="concept 3 covariance row has a non-finite value"):
        room.believed((0.3, float("nan")), 0.5)
    with pytest.raises(InvalidInputError, match="concept 3 covariance row has an absurd value"):
        room.believed((2e5, 0.4), 0.5)


def test_format_string_is_checked():
    with pytest.raises(InvalidInputError, match="unsupported format 'f3dsg.scene/2'"):
        Scene.from_dict({"format": "f3dsg.scene/2", "planes": []})
    with pytest.raises(InvalidInputError, match="unsupported format 'f3dsg.scene/1'"):
        ConceptGraph.from_dict({"format": "f3dsg.scene/1"})


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "file is empty"),
        ("  \n", "file is empty"),
        ("{planes: 1", "not valid JSON"),
        ('{"a": NaN}', "NaN"),
        ('{"a": ' + "7" * 5000 + "}", "an integer with 5000 digits"),
        ('{"a": -' + "7" * 5000 + "}", "an integer with 5000 digits"),
        ("[" * 200_000, "nested too deeply"),
        ('{"format": "f3dsg.scene/1", "planes": [], "planes": []}', "the key 'planes' twice"),
        ('{"format": "f3dsg.scene/1", "planes": [{"id": 0, "id": 1}]}', "the key 'id' twice"),
    ],
)
def test_bad_files(tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(InvalidInputError, match=f"^{re.escape(str(tmp_path))}.*{message}"):
        read_scene(path)


def test_unreadable_paths_are_named(tmp_path, monkeypatch):
    with pytest.raises(InvalidInputError, match="cannot read it \\(Is a directory\\)"):
        read_scene(tmp_path)

    def refuse(self, *args, **kwargs):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "read_text", refuse)
    with pytest.raises(InvalidInputError, match="locked.json: cannot read it \\(Permission denied\\)"):
        read_scene(tmp_path / "locked.json")


@pytest.mark.parametrize(
    "text",
    [
        "[" * 200_000,
        '{"a": ' + "9" * 5000 + "}",
        '{"format": "f3dsg.scene/1", "planes": [], "planes": []}',
        json.dumps(_scene([_plane(centroid="105")])),
        json.dumps(_scene([_plane(length="3.8")])),
    ],
    ids=["deep nesting", "big integer", "duplicate key", "string centroid", "string length"],
)
def test_junk_files_exit_2_from_the_cli(tmp_path, text):
    path = tmp_path / "scene.json"
    path.write_text(text)
    result = run_cli("detect", str(path), "-o", str(tmp_path / "out.json"))
    assert result.returncode == 2
    assert result.stderr.startswith(f"f3dsg: error: {path}: ")
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "out.json").exists()


def test_empty_and_tiny_scenes_are_valid():
    for n in range(3):
        scene = Scene.from_dict(_scene([_plane(i) for i in range(n)]))
        assert len(scene.planes) == n


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20,
)
plane_like = st.fixed_dictionaries(
    {"id": json_values, "centroid": json_values, "normal": json_values, "length": json_values}
)


@settings(max_examples=300, deadline=None)
@given(st.one_of(json_values, st.lists(plane_like, max_size=3).map(lambda ps: _scene(ps))))
def test_junk_never_crashes_the_parser(data):
    """Whatever JSON arrives, parsing either succeeds or raises InvalidInputError, nothing else."""
    try:
        Scene.from_dict(data)
    except InvalidInputError:
        pass
    try:
        ConceptGraph.from_dict(data)
    except InvalidInputError:
        pass


def _json_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


almost_numbers = (
    st.integers(-5, 5) | st.floats(-10, 10) | st.booleans() | st.from_regex(r"[0-9]{1,3}(\.[0-9])?", fullmatch=True)
)
"""Values that ``float()`` takes, numbers or not: small enough that three of them make a plausible centroid."""
centroids = st.one_of(json_values, almost_numbers, st.lists(almost_numbers, min_size=3, max_size=3))


@settings(max_examples=300, deadline=None)
@given(centroids, json_values | almost_numbers)
def test_only_real_numbers_make_a_centroid_and_a_length(centroid, length):
    """Strings, booleans and objects convert to floats or iterate, but are never accepted as coordinates."""
    try:
        Plane.from_dict(_plane(centroid=centroid, length=length), 0)
    except InvalidInputError:
        return
    assert isinstance(centroid, list) and len(centroid) == 3 and all(_json_number(v) for v in centroid)
    assert _json_number(length)


def test_numpy_arrays_and_scalars_are_numbers():
    """Library code builds planes from numpy values; numpy booleans and 2-D arrays are still rejected."""
    centroid, normal = np.array([1.0, 2.0, 0.5], dtype=np.float32), np.array([0.0, 1.0, 0.0])
    plane = Plane(np.int64(3), centroid, normal, np.float64(2.0), np.float32(2.5))
    assert plane == Plane(3, (1.0, 2.0, 0.5), (0.0, 1.0, 0.0), 2.0, 2.5)
    assert all(type(v) is float for v in (*plane.centroid, plane.length, plane.height))
    with pytest.raises(InvalidInputError, match="plane 0 centroid must be a list of 3 numbers"):
        Plane(0, np.array([True, False, True]), (0.0, 1.0, 0.0), 2.0)
    with pytest.raises(InvalidInputError, match="plane 0 centroid must be a list of 3 numbers"):
        Plane(0, np.zeros((3, 1)), (0.0, 1.0, 0.0), 2.0)
    with pytest.raises(InvalidInputError, match="plane 0 length must be a number"):
        Plane(0, (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), np.bool_(True))


def test_plane_segment_follows_the_convention():
    p = Plane(0, (0.0, 0.0, 1.0), (0.0, 1.0, 0.0), 2.0)
    # t = (-ny, nx) = (-1, 0)
    assert p.segment.tolist() == [[1.0, 0.0], [-1.0, 0.0]]


def test_huge_integers_are_rejected_not_crashed():
    with pytest.raises(InvalidInputError, match="plane 0 length"):
        Scene.from_dict(_scene([_plane(length=10**400)]))


def test_ids_beyond_json_and_int64_range_are_rejected():
    with pytest.raises(InvalidInputError, match="out of range"):
        Scene.from_dict(_scene([_plane(2**63)]))


def test_slightly_tilted_normals_work_downstream():
    from f3dsg.corruption import corrupt

    n = [0.0, 0.995, 0.0999]
    scene = Scene.from_dict(_scene([_plane(0, normal=n), _plane(1, normal=n, centroid=[5.0, 2.0, 1.0])]))
    out = corrupt(scene, "frontend", seed=0)
    assert all(abs(np.linalg.norm(p.normal) - 1.0) < 1e-9 for p in out.planes)
    assert np.linalg.norm(scene.arrays()["normals"], axis=1) == pytest.approx([1.0, 1.0])
    assert np.linalg.norm(np.diff(scene.planes[0].segment, axis=0)) == pytest.approx(3.0)


def test_results_with_non_finite_values_are_written_as_strict_json(tmp_path):
    # a ratio over nothing, an infinite setting: results, written as text that strict JSON can hold
    write_json(json_ready({"ratio": math.nan, "floors": (math.inf, -math.inf, 0.05), "count": 3}), tmp_path / "r.json")
    assert json.loads((tmp_path / "r.json").read_text()) == {
        "ratio": "nan",
        "floors": ["inf", "-inf", 0.05],
        "count": 3,
    }


def _at_heights(heights, tall=None) -> Scene:
    tall = [None] * len(heights) if tall is None else tall
    return Scene(
        tuple(Plane(i, (float(i), 0.0, z), (0.0, 1.0, 0.0), 1.0, h) for i, (z, h) in enumerate(zip(heights, tall)))
    )


def test_storeys_split_planes_where_their_heights_leap_and_keep_their_order():
    scene = _at_heights([4.3, 1.2, 7.4, 0.6, 4.0, 1.9, 7.0, 4.2, 1.0, 7.1, 1.3, 4.1, 7.2])
    storeys = [[p.id for p in storey.planes] for storey in scene.storeys()]
    assert storeys == [[1, 3, 5, 8, 10], [0, 4, 7, 11], [2, 6, 9, 12]]
    # a stray plane or two at an odd height stay with the storey next to them
    assert [len(s.planes) for s in _at_heights([1.2] * 6 + [3.0, 3.1]).storeys()] == [8]
    assert [len(s.planes) for s in _at_heights([1.2] * 6 + [3.0] * 4).storeys()] == [6, 4]
    # one storey, however its planes' heights spread below the gap, is the scene itself (ground truth kept)
    for heights in ([1.25] * 4, [0.5, 1.25, 2.0, 1.0], [0.0, 1.5, 3.0, 4.5]):
        one = _at_heights(heights)
        assert one.storeys() == (one,) and one.storeys()[0] is one
    assert len(_at_heights([0.0] * 4 + [1.5 + 1e-9] * 4).storeys()) == 2
    # full-height walls of two storeys (2.7 m high, a 0.3 m slab between) are two storeys; 6 m walls, their
    # centroids 1.65 m above the others', stay with the storey they stand on: an atrium's on a storey of its own,
    # a stairwell's rising through two storeys
    walls = [1.35] * 4 + [4.35] * 4
    assert [len(s.planes) for s in _at_heights(walls, [2.7] * 8).storeys()] == [4, 4]
    atrium = [1.35] * 4 + [3.0] * 4
    assert [len(s.planes) for s in _at_heights(atrium, [2.7] * 4 + [6.0] * 4).storeys()] == [8]
    assert [len(s.planes) for s in _at_heights(atrium, [2.7] * 4 + [None] * 4).storeys()] == [4, 4]
    lobby = _at_heights([0.4] * 4 + [2.1] * 4, [0.8] * 4 + [4.2] * 4)  # 4.2 m walls above their railings
    assert [len(s.planes) for s in lobby.storeys()] == [8]
    stairwell = _at_heights(walls + [3.0, 6.1], [2.7] * 8 + [6.0, 6.0])
    assert [[p.id for p in s.planes] for s in stairwell.storeys()] == [[0, 1, 2, 3, 8], [4, 5, 6, 7, 9]]
    assert Scene(()).storeys()[0].planes == ()


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-20, 20), min_size=0, max_size=40),
    st.lists(st.one_of(st.none(), st.floats(0.01, 8)), min_size=40, max_size=40),
)
def test_storeys_partition_the_planes_in_order(heights, tall):
    from f3dsg.scene import MIN_STOREY_PLANES, STOREY_GAP, TALL_PLANE

    scene = _at_heights(heights, tall[: len(heights)])
    storeys = scene.storeys()
    ids = [[p.id for p in s.planes] for s in storeys]
    assert sorted(i for part in ids for i in part) == list(range(len(heights)))
    assert all(part == sorted(part) for part in ids)
    if len(storeys) > 1:
        marking = [[p for p in s.planes if (p.height or 0.0) <= TALL_PLANE] for s in storeys]
        assert all(len(part) >= MIN_STOREY_PLANES for part in marking)
        for lower, upper in zip(marking, marking[1:]):  # bottom up, a leap between them that no extent crosses
            top = max(p.centroid[2] for p in lower)
            assert min(p.centroid[2] for p in upper) - top > STOREY_GAP
            assert all(p.centroid[2] + 0.5 * (p.height or 0.0) < min(q.centroid[2] for q in upper) for p in lower)


@pytest.mark.parametrize("unit, metres", [("mm", 0.001), ("cm", 0.01), ("in", 0.0254)])
def test_a_plane_set_in_another_unit_is_refused_naming_the_unit(tmp_path, unit, metres):
    """A map in millimetres used to run through detection and fail at its covariances ('absurd value'); it is now
    refused up front, by the file and by the detector, naming the unit it looks like."""
    from f3dsg.concepts.detector import observe
    from f3dsg.floorplan import derive_scene
    from f3dsg.floorplan.synthetic import generate_floorplan

    scene = derive_scene(generate_floorplan("rect", seed=1))
    data = scene.to_dict()
    data.pop("ground_truth")
    for p in data["planes"]:
        p["centroid"] = [v / metres for v in p["centroid"]]
        p["length"], p["height"] = p["length"] / metres, p["height"] / metres
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(data))
    result = run_cli("detect", str(path), "-o", str(tmp_path / "graph.json"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert f"{path}: the planes are" in result.stderr and re.search(f"it looks like [^;]*\\b{unit}\\b", result.stderr)
    with pytest.raises(InvalidInputError, match="implausible in metres .* it looks like"):
        observe(None, Scene.from_dict(data))
    path.write_text(json.dumps(scene.to_dict()))
    assert read_scene(path).planes == scene.planes  # the same plan in metres passes


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_arrays_reused_from_the_step_before_equal_arrays_made_anew(data):
    import dataclasses

    rng, count = np.random.default_rng(data.draw(st.integers(0, 2**16))), data.draw(st.integers(0, 12))
    before = Scene(tuple(Plane(k, tuple(rng.normal(size=3).tolist()), (0.6, 0.8, 0.0), 3.0) for k in range(count)))
    before.arrays()  # an empty step before too: a robot run's first map may have no planes
    planes = list(before.planes)
    for k in data.draw(st.sets(st.integers(0, count - 1))) if count else ():  # moved: a new object
        planes[k] = dataclasses.replace(planes[k], centroid=(float(rng.normal()), 0.0, 1.0), length=2.0)
    for k in data.draw(st.sets(st.integers(0, count - 1), max_size=4)) if count else ():  # same values, new object
        planes[k] = dataclasses.replace(planes[k])
    gone = data.draw(st.sets(st.integers(0, count - 1), max_size=4)) if count else set()
    planes = [p for k, p in enumerate(planes) if k not in gone]
    planes += [Plane(100 + k, (1.0, 2.0, 1.25), (0.0, -1.0, 0.0), 1.5) for k in range(data.draw(st.integers(0, 3)))]
    planes = data.draw(st.permutations(planes))
    after, anew = Scene(tuple(planes)), Scene(tuple(planes))
    after.reuse_arrays(before)
    for name, values in anew.arrays().items():
        assert np.array_equal(after.arrays()[name], values) and not after.arrays()[name].flags.writeable


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(0, 11), unique=True))
def test_a_subset_cuts_the_arrays_that_its_planes_give(rows):
    rng = np.random.default_rng(len(rows))
    scene = Scene(tuple(Plane(k, tuple(rng.normal(size=3).tolist()), (0.6, -0.8, 0.0), 1.0 + k) for k in range(12)))
    part = scene.subset(np.array(rows, dtype=np.int64), {"from": "test"})
    anew = Scene(tuple(scene.planes[r] for r in rows))
    assert part.planes == anew.planes and part.meta == {"from": "test"} and part.ground_truth is None
    for name, values in anew.arrays().items():
        assert np.array_equal(part.arrays()[name], values) and not part.arrays()[name].flags.writeable

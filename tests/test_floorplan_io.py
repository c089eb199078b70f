"""GeoJSON floor plans: reading, writing and the errors for malformed files."""

from __future__ import annotations

import copy
import json
import warnings

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import mapping

from f3dsg.errors import InvalidInputError
from f3dsg.floorplan import Floorplan, read_floorplan


def _write(tmp_path, data) -> str:
    path = tmp_path / "plan.geojson"
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return str(path)


def _feature(kind, geometry, **props):
    return {"type": "Feature", "geometry": geometry, "properties": {"kind": kind, **props}}


SQUARE = {"type": "Polygon", "coordinates": [[[0, 0], [4, 0], [4, 0.2], [0, 0.2], [0, 0]]]}


@pytest.mark.parametrize(
    "features, message",
    [
        (
            [_feature("wall", {"type": "Polygon", "coordinates": [[[0, 0], [4, 0], [4, 0.2], [0, 0.2]]]})],
            "ring 0 is not closed",
        ),
        ([_feature("wall", {"type": "LineString", "coordinates": [[0, 0], [4, 0]]})], "needs properties.thickness"),
        (
            [_feature("wall", {"type": "LineString", "coordinates": [[0, 0], [4, 0]]}, thickness=-1)],
            "thickness must be a positive",
        ),
        (
            [_feature("wall", {"type": "LineString", "coordinates": [[0, 0], ["a", 0]]}, thickness=0.1)],
            "not \\[x, y\\]",
        ),
        (
            [_feature("wall", {"type": "Point", "coordinates": [0, 0]})],
            "must be a \\(Multi\\)Polygon or \\(Multi\\)LineString",
        ),
        ([_feature("door", SQUARE)], "properties.kind must be"),
        ([_feature("room", SQUARE)], "no wall features"),
        (
            [_feature("wall", {"type": "LineString", "coordinates": [[0, 0], [1e9, 0]]}, thickness=0.1)],
            "absurd coordinate",
        ),
        (
            [_feature("wall", {"type": "LineString", "coordinates": [[0, 0], [10**400, 0]]}, thickness=0.1)],
            "absurd coordinate",
        ),
        (
            [_feature("wall", {"type": "LineString", "coordinates": [[0, 0], [1, 0]]}, thickness=10**400)],
            "absurdly large",
        ),
        (
            [_feature("wall", {"type": "MultiLineString", "coordinates": []}, thickness=0.1)],
            "MultiLineString has no parts",
        ),
        (
            [_feature("wall", {"type": "MultiPolygon", "coordinates": [SQUARE["coordinates"], [[[0, 0], [1, 0]]]]})],
            "feature 0 part 1 ring 0 needs at least 4 positions",
        ),
        (
            [_feature("room", {"type": "MultiLineString", "coordinates": [[[0, 0], [1, 0]]]})],
            "a room must be a \\(Multi\\)Polygon, got 'MultiLineString'",
        ),
        # a bow tie whose two lobes cancel: its trouble is the crossing, not the area
        (
            [_feature("wall", {"type": "Polygon", "coordinates": [[[0, 0], [4, 0.2], [4, 0], [0, 0.2], [0, 0]]]})],
            "polygon is invalid \\(self-intersecting",
        ),
        # a bow tie: mending it would drop half the wall
        (
            [_feature("wall", {"type": "Polygon", "coordinates": [[[0, 0], [4, 0.4], [4, 0], [0, 0.2], [0, 0]]]})],
            "polygon is invalid \\(self-intersecting: Self-intersection",
        ),
    ],
)
def test_malformed_features_are_named(tmp_path, features, message):
    path = _write(tmp_path, {"type": "FeatureCollection", "features": features})
    with pytest.raises(InvalidInputError, match=message):
        read_floorplan(path)


def test_nan_and_non_geojson(tmp_path):
    nan = (
        '{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"kind": "wall", '
        '"thickness": 0.1}, "geometry": {"type": "LineString", "coordinates": [[0, NaN], [1, 0]]}}]}'
    )
    with pytest.raises(InvalidInputError, match="NaN"):
        read_floorplan(_write(tmp_path, nan))
    with pytest.raises(InvalidInputError, match="must be a GeoJSON FeatureCollection"):
        read_floorplan(_write(tmp_path, {"type": "Feature"}))


def test_duplicate_keys_and_unreadable_numbers_are_named(tmp_path):
    """Plans share the scene reader, so a repeated key is an error rather than the last value winning."""
    feature = '{"type": "Feature", "properties": {"kind": "wall", "thickness": 0.1, "thickness": 9}, "geometry": null}'
    with pytest.raises(InvalidInputError, match="the key 'thickness' twice"):
        read_floorplan(_write(tmp_path, '{"type": "FeatureCollection", "features": [' + feature + "]}"))
    with pytest.raises(InvalidInputError, match="an integer with 5000 digits"):
        read_floorplan(_write(tmp_path, '{"type": "FeatureCollection", "features": [' + "1" * 5000 + "]}"))


def test_polygon_walls_and_rooms_with_labels(tmp_path):
    from f3dsg.floorplan import derive_scene

    outer = [[-0.1, -0.1], [4.1, -0.1], [4.1, 4.1], [-0.1, 4.1], [-0.1, -0.1]]
    inner = [[0.1, 0.1], [3.9, 0.1], [3.9, 3.9], [0.1, 3.9], [0.1, 0.1]]
    room = {"type": "Polygon", "coordinates": [[[1, 1], [2, 1], [2, 2], [1, 2], [1, 1]]]}
    path = _write(
        tmp_path,
        {
            "type": "FeatureCollection",
            "features": [
                _feature("wall", {"type": "Polygon", "coordinates": [outer, inner]}),
                _feature("room", room, label="kitchen"),
            ],
        },
    )
    scene = derive_scene(read_floorplan(path))
    assert len(scene.planes) == 4
    assert scene.meta["room_labels"] == {"0": "kitchen"}


def test_a_wall_whose_ring_touches_itself_in_a_sliver_is_mended(tmp_path):
    # a drawing slip: the ring runs 1 mm back along an edge; the sliver is dropped, the wall stays whole
    ring = [[0, 0], [4, 0], [4, 0.2], [2, 0.2], [2, 0.199], [2, 0.2], [0, 0.2], [0, 0]]
    plan = read_floorplan(
        _write(
            tmp_path,
            {"type": "FeatureCollection", "features": [_feature("wall", {"type": "Polygon", "coordinates": [ring]})]},
        )
    )
    assert len(plan.walls) == 1 and abs(plan.walls[0].footprint.area - 0.8) < 1e-9


def _box_plan(scale: float = 1.0, side: float = 4.0, thickness: float = 0.2) -> dict:
    """A square room of ``side`` metres with walls ``thickness`` thick, drawn in units of ``1 / scale`` m."""
    ring = [[0, 0], [side, 0], [side, side], [0, side], [0, 0]]
    walls = [
        _feature(
            "wall",
            {"type": "LineString", "coordinates": [[x / scale, y / scale] for x, y in (a, b)]},
            thickness=thickness / scale,
        )
        for a, b in zip(ring, ring[1:])
    ]
    return {"type": "FeatureCollection", "features": walls}


@pytest.mark.parametrize("unit, metres", [("mm", 0.001), ("cm", 0.01)])
def test_a_plan_in_another_unit_is_refused_by_name_and_read_with_its_scale(tmp_path, unit, metres):
    path = _write(tmp_path, _box_plan(metres))
    with pytest.raises(InvalidInputError, match=f"implausible in metres .* it looks like {unit}; give --units {unit}"):
        read_floorplan(path)
    plan = read_floorplan(path, scale=metres)
    assert plan.extent() == pytest.approx(4.2) and plan.wall_thickness() == pytest.approx(0.2)


def test_a_plan_in_degrees_is_refused_as_longitude_and_latitude(tmp_path):
    plan = _box_plan(1.0 / 9e-6)  # about 4 m across, in degrees near the origin of longitude and latitude
    with pytest.raises(InvalidInputError, match="longitude and latitude in degrees; project it to metres"):
        read_floorplan(_write(tmp_path, plan))


def test_walls_thicker_than_any_building_name_the_problem(tmp_path):
    with pytest.raises(InvalidInputError, match="walls 5 thick, implausible in metres"):
        read_floorplan(_write(tmp_path, _box_plan(thickness=5.0, side=40.0)))


def test_openings_and_rooms_on_no_wall_are_warned_of_by_feature(tmp_path):
    from f3dsg.floorplan import FloorplanWarning

    plan = _box_plan()
    far = {"type": "Polygon", "coordinates": [[[50, 50], [51, 50], [51, 51], [50, 51], [50, 50]]]}
    plan["features"] += [
        _feature("room", far, label="ghost"),
        _feature("opening", far),
        _feature("opening", {"type": "LineString", "coordinates": [[1, 0], [2, 0]]}),
    ]
    with pytest.warns(FloorplanWarning) as caught:
        read = read_floorplan(_write(tmp_path, plan))
    messages = sorted(str(w.message) for w in caught)
    assert messages == [
        "openings that touch no wall open nothing: features 5",
        "rooms in no space that the walls enclose name no room: features 4",
    ]
    assert len(read.openings) == 2 and len(read.rooms) == 1


def test_multi_part_features_read_as_one_feature_per_part(tmp_path):
    """GIS and CAD exports draw a plan's walls, doors or a room in several pieces as one Multi* feature: the plan
    and its planes are those of the same pieces drawn one feature each, and a warning names the feature once."""
    from f3dsg.floorplan import FloorplanWarning, derive_scene

    apart = _box_plan()
    apart["features"] += [
        _feature("opening", {"type": "LineString", "coordinates": [[1, 0], [1.9, 0]]}),
        _feature("opening", {"type": "LineString", "coordinates": [[0, 1], [0, 1.9]]}),
        _feature("room", {"type": "Polygon", "coordinates": [[[1, 1], [2, 1], [2, 2], [1, 2], [1, 1]]]}, label="hall"),
    ]
    walls = [f["geometry"]["coordinates"] for f in apart["features"][:4]]
    doors = [f["geometry"]["coordinates"] for f in apart["features"][4:6]]
    together = {
        "type": "FeatureCollection",
        "features": [
            _feature("wall", {"type": "MultiLineString", "coordinates": walls}, thickness=0.2),
            _feature("opening", {"type": "MultiLineString", "coordinates": doors}),
            _feature(
                "room",
                {"type": "MultiPolygon", "coordinates": [apart["features"][6]["geometry"]["coordinates"]]},
                label="hall",
            ),
        ],
    }
    one, other = read_floorplan(_write(tmp_path, apart)), read_floorplan(_write(tmp_path, together))
    assert (len(other.walls), len(other.openings), len(other.rooms)) == (4, 2, 1)
    assert other.walls_union().equals(one.walls_union())
    assert derive_scene(other).to_dict() == derive_scene(one).to_dict()
    assert all(a.region.equals(b.region) for a, b in zip(other.openings, one.openings))

    polygons = {
        "type": "FeatureCollection",
        "features": [
            _feature(
                "wall",
                {"type": "MultiPolygon", "coordinates": [mapping(w.footprint)["coordinates"] for w in one.walls]},
            ),
            _feature(
                "opening", {"type": "MultiPolygon", "coordinates": [[[[50, 50], [51, 50], [51, 51], [50, 50]]]] * 2}
            ),
        ],
    }
    with pytest.warns(FloorplanWarning, match="openings that touch no wall open nothing: features 1$"):
        plan = read_floorplan(_write(tmp_path, polygons))
    assert len(plan.walls) == 4 and plan.walls_union().equals(one.walls_union())


def _moved_by(data, dx: float, dy: float):
    """GeoJSON coordinates (nested lists) moved by ``(dx, dy)``; what is not a list of numbers is left as it is."""
    if not isinstance(data, list) or not data:
        return data
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in data[:2]) and len(data) >= 2:
        return [data[0] + dx, data[1] + dy, *data[2:]]
    return [_moved_by(part, dx, dy) for part in data]


def test_a_plan_in_a_projected_crs_is_read_near_its_origin_and_says_where_that_is(tmp_path):
    """UTM or a national grid puts a plan thousands of km from its file's origin: it is read in a frame moved to a
    round corner near it (kept as meta 'origin', with a warning), so its planes are the plan's own, to float."""
    from f3dsg.floorplan import FloorplanWarning, derive_scene, write_floorplan
    from f3dsg.floorplan.synthetic import generate_floorplan

    near = generate_floorplan("l-shaped", seed=2)
    write_floorplan(near, tmp_path / "near.geojson")
    data = json.loads((tmp_path / "near.geojson").read_text())
    for feature in data["features"]:
        feature["geometry"]["coordinates"] = _moved_by(feature["geometry"]["coordinates"], 512345.5, 5123456.25)
    with pytest.warns(
        FloorplanWarning, match=r"5149 km from its file's origin .* whose origin is at \(512000, 5123000\)"
    ):
        far = read_floorplan(_write(tmp_path, data))
    assert far.meta["origin"] == [512000.0, 5123000.0]
    planes, far_planes = derive_scene(near).planes, derive_scene(far).planes
    assert len(far_planes) == len(planes) > 50
    for p, q in zip(planes, far_planes):
        assert q.centroid == pytest.approx((p.centroid[0] + 345.5, p.centroid[1] + 456.25, p.centroid[2]), abs=1e-6)
        assert q.normal == pytest.approx(p.normal) and q.length == pytest.approx(p.length)

    write_floorplan(far, tmp_path / "local.geojson")  # written in its local frame: read again as it is
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_floorplan(tmp_path / "local.geojson").meta["origin"] == [512000.0, 5123000.0]
    local = json.loads((tmp_path / "local.geojson").read_text())
    for feature in local["features"]:  # moved far again: the two moves add up
        feature["geometry"]["coordinates"] = _moved_by(feature["geometry"]["coordinates"], 3e6, 0.0)
    with pytest.warns(FloorplanWarning, match=r"whose origin is at \(3512000, 5123000\)"):
        assert read_floorplan(_write(tmp_path, local)).meta["origin"] == [3512000.0, 5123000.0]
    data["f3dsg"] = {"origin": "north"}
    with pytest.raises(InvalidInputError, match="'f3dsg' origin has a position that is not \\[x, y\\]"):
        read_floorplan(_write(tmp_path, data))


def test_only_a_plan_wholly_far_from_its_origin_is_moved(tmp_path):
    """A plan near its origin that is large in its units (a 90 m building in mm) is not moved, but named in its
    unit, and one 120 m across is refused as beyond 100 km; one stray wall 50,000 km off is refused, not moved with
    the rest."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(InvalidInputError, match="it looks like mm"):
            read_floorplan(_write(tmp_path, _box_plan(0.001, side=90.0)))
        with pytest.raises(InvalidInputError, match="beyond 100 km of the file's origin: absurd in metres .* --units"):
            read_floorplan(_write(tmp_path, _box_plan(0.001, side=120.0)))
    stray = _box_plan()
    stray["features"].append(
        _feature("wall", {"type": "LineString", "coordinates": [[5e7, 0], [5e7, 3]]}, thickness=0.2)
    )
    with pytest.raises(InvalidInputError, match="feature 4 reaches beyond 100 km of the file's origin: absurd"):
        read_floorplan(_write(tmp_path, stray), scale=1.0)


def _door_plan() -> list[dict]:
    """A box room with a door, drawn in every kind of feature: what the fuzzing below mutates."""
    return _box_plan()["features"] + [
        _feature("opening", {"type": "LineString", "coordinates": [[1, 0], [1.9, 0]]}),
        _feature("room", {"type": "Polygon", "coordinates": [[[1, 1], [2, 1], [2, 2], [1, 2], [1, 1]]]}, label="hall"),
    ]


junk = st.sampled_from([float("nan"), 1e300, 2e5, 9.9e7, -0.0, "1", None, True, [], {}, [[0, 0]]]) | st.floats(-50, 50)


def _mutated(plan: list[dict], data) -> list[dict]:
    """``plan`` with a few random edits: a value anywhere replaced by junk, a geometry made Multi*, a feature
    repeated or dropped, a position moved, every feature moved far (as in a projected CRS)."""
    for _ in range(data.draw(st.integers(1, 3))):
        edit = data.draw(st.sampled_from(["replace", "multi", "repeat", "drop", "move", "far"]))
        k = data.draw(st.integers(0, len(plan) - 1)) if plan else None
        if k is None:
            return plan
        feature = plan[k]
        if edit == "far":
            dx, dy = data.draw(st.sampled_from([(5e5, 0.0), (-3e6, 5e6), (0.0, 9.9e7)]))
            for f in plan:  # a geometry already made junk stays junk
                if isinstance(f.get("geometry"), dict) and "coordinates" in f["geometry"]:
                    f["geometry"]["coordinates"] = _moved_by(f["geometry"]["coordinates"], dx, dy)
        elif edit == "drop":
            del plan[k]
        elif edit == "repeat":
            plan.append(copy.deepcopy(feature))
        elif edit == "multi" and isinstance(feature.get("geometry"), dict):
            geometry = feature["geometry"]
            feature["geometry"] = {
                "type": "Multi" + str(geometry.get("type")),
                "coordinates": [geometry.get("coordinates")],
            }
        else:
            node, key = feature, None
            while isinstance(node, (dict, list)) and node:  # walk down to a leaf's container
                keys = list(node) if isinstance(node, dict) else list(range(len(node)))
                key = data.draw(st.sampled_from(keys))
                if not isinstance(node[key], (dict, list)) or not node[key] or data.draw(st.booleans()):
                    break
                node = node[key]
            if key is not None:
                value = node[key]
                moved = isinstance(value, (int, float)) and not isinstance(value, bool) and edit == "move"
                node[key] = value + data.draw(st.floats(-3, 3)) if moved else copy.deepcopy(data.draw(junk))
    return plan


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_mutated_plans_never_crash_the_reader_or_the_ground_truth(data):
    """Whatever a GeoJSON plan's features hold, reading it and deriving its planes either work or raise
    InvalidInputError."""
    from f3dsg.floorplan import derive_scene

    features = _mutated(_door_plan(), data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            derive_scene(Floorplan.from_geojson({"type": "FeatureCollection", "features": features}))
        except InvalidInputError:
            pass

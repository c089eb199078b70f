"""GeoJSON floor plans: reading, writing and the errors for malformed files."""

from __future__ import annotations

import json

import pytest

from f3dsg.errors import InvalidInputError
from f3dsg.floorplan import read_floorplan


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
        ([_feature("wall", {"type": "Point", "coordinates": [0, 0]})], "must be a Polygon or LineString"),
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

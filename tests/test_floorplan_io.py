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
        ([_feature("wall", {"type": "Polygon", "coordinates": [[[0, 0], [4, 0], [4, 0.2], [0, 0.2]]]})], "ring 0 is not closed"),
        ([_feature("wall", {"type": "LineString", "coordinates": [[0, 0], [4, 0]]})], "needs properties.thickness"),
        ([_feature("wall", {"type": "LineString", "coordinates": [[0, 0], [4, 0]]}, thickness=-1)], "thickness must be a positive"),
        ([_feature("wall", {"type": "LineString", "coordinates": [[0, 0], ["a", 0]]}, thickness=0.1)], "not \\[x, y\\]"),
        ([_feature("wall", {"type": "Point", "coordinates": [0, 0]})], "must be a Polygon or LineString"),
        ([_feature("door", SQUARE)], "properties.kind must be"),
        ([_feature("room", SQUARE)], "no wall features"),
        ([_feature("wall", {"type": "LineString", "coordinates": [[0, 0], [1e9, 0]]}, thickness=0.1)], "absurd coordinate"),
        ([_feature("wall", {"type": "LineString", "coordinates": [[0, 0], [10**400, 0]]}, thickness=0.1)], "absurd coordinate"),
        ([_feature("wall", {"type": "LineString", "coordinates": [[0, 0], [1, 0]]}, thickness=10**400)], "absurdly large"),
        # a bow tie: mending it would drop half the wall
        ([_feature("wall", {"type": "Polygon", "coordinates": [[[0, 0], [4, 0.4], [4, 0], [0, 0.2], [0, 0]]]})],
         "polygon is invalid \\(self-intersecting: Self-intersection"),
    ],
)
def test_malformed_features_are_named(tmp_path, features, message):
    path = _write(tmp_path, {"type": "FeatureCollection", "features": features})
    with pytest.raises(InvalidInputError, match=message):
        read_floorplan(path)


def test_nan_and_non_geojson(tmp_path):
    nan = '{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"kind": "wall", "thickness": 0.1}, "geometry": {"type": "LineString", "coordinates": [[0, NaN], [1, 0]]}}]}'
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
        {"type": "FeatureCollection", "features": [
            _feature("wall", {"type": "Polygon", "coordinates": [outer, inner]}),
            _feature("room", room, label="kitchen"),
        ]},
    )
    scene = derive_scene(read_floorplan(path))
    assert len(scene.planes) == 4
    assert scene.meta["room_labels"] == {"0": "kitchen"}


def test_a_wall_whose_ring_touches_itself_in_a_sliver_is_mended(tmp_path):
    # a drawing slip: the ring runs 1 mm back along an edge; the sliver is dropped, the wall stays whole
    ring = [[0, 0], [4, 0], [4, 0.2], [2, 0.2], [2, 0.199], [2, 0.2], [0, 0.2], [0, 0]]
    plan = read_floorplan(_write(tmp_path, {"type": "FeatureCollection", "features": [
        _feature("wall", {"type": "Polygon", "coordinates": [ring]})]}))
    assert len(plan.walls) == 1 and abs(plan.walls[0].footprint.area - 0.8) < 1e-9

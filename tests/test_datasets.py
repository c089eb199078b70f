"""Training data: the corruption streams of training plans, their wall thicknesses, and robot-run snapshots."""

import json
import math

import numpy as np
import pytest

from f3dsg.datasets import (
    TRAINING_FIXTURES,
    TRAINING_WALLS,
    PlanSource,
    _front_end_view,
    _robot_run,
    scene_sets,
    training_variant,
)
from f3dsg.errors import InvalidInputError
from f3dsg.floorplan import derive_scene, write_floorplan
from f3dsg.floorplan.ground_truth import GROUND_TRUTH_VERSION
from f3dsg.floorplan.synthetic import ENVIRONMENTS, generate_floorplan
from f3dsg.scene import Scene
from f3dsg.slam.frontend import FRONT_END_VERSION


def test_training_plans_have_walls_from_thin_partitions_to_thick_exteriors_and_fixtures_in_every_layout():
    for name, spec in ENVIRONMENTS.items():
        variants = [training_variant(spec.config, "train", i, 1_000_000 + i) for i in range(4)]
        assert variants[0] == spec.config and training_variant(spec.config, "val", 3, 7) == spec.config
        for config in variants[1::2]:
            assert TRAINING_WALLS[0] == config.wall_thickness[0] < config.wall_thickness[1] <= TRAINING_WALLS[1]
            assert TRAINING_WALLS[0] <= config.exterior_thickness <= TRAINING_WALLS[1]
        for config in variants[2:]:
            assert all(getattr(config, k) >= v for k, v in TRAINING_FIXTURES.items())
        for i, config in enumerate(variants[1:], 1):
            derive_scene(generate_floorplan(name, seed=1_000_000 + i, config=config))  # the generator takes it


def test_each_environment_draws_its_own_corruption_for_one_seed():
    scene = derive_scene(generate_floorplan("rect", seed=5))
    a, b = (_front_end_view(scene, "train", "frontend", 1_000_005, source) for source in ("rect", "mixed"))
    assert a != b and a == _front_end_view(scene, "train", "frontend", 1_000_005, "rect")
    assert _front_end_view(scene, "val", "frontend", 7, "rect") == _front_end_view(scene, "val", "frontend", 7, "mixed")


def test_another_front_end_draw_corrupts_the_same_plans_anew(monkeypatch):
    """``draw``: each test plan, synthetic and R2V, under other corruption seeds (the ground truth's rooms the
    same); draw 0 is the plain view, and a draw that is no non-negative integer is refused."""
    from pathlib import Path

    from f3dsg.floorplan.r2v import R2V_ENV_VAR

    monkeypatch.setenv(R2V_ENV_VAR, str(Path(__file__).parent / "fixtures" / "r2v"))
    plain = scene_sets("test", 1, 2, False, ["rect", "mixed"], thick_r2v=True)
    assert scene_sets("test", 1, 2, False, ["rect", "mixed"], thick_r2v=True, draw=0) == plain
    other = scene_sets("test", 1, 2, False, ["rect", "mixed"], thick_r2v=True, draw=1)
    assert list(other) == list(plain) == ["rect", "mixed", "r2v", "r2v-thick", "r2v-scaled"]
    for name in plain:
        for a, b in zip(plain[name], other[name], strict=True):
            assert a.planes != b.planes
            assert [r.polygon for r in a.ground_truth.rooms] == [r.polygon for r in b.ground_truth.rooms]
    for draw in (-1, 1.5, True):
        with pytest.raises(InvalidInputError, match="a front-end draw must be a non-negative integer"):
            scene_sets("test", 1, 0, False, ["rect"], draw=draw)


def test_a_robot_run_becomes_labelled_snapshots_and_is_read_back_from_its_cache(tmp_path, monkeypatch, two_room_plan):
    monkeypatch.chdir(tmp_path)  # the run's stream follows the plan's path: a relative one keeps it fixed
    write_floorplan(two_room_plan, tmp_path / "plan.geojson")
    source = PlanSource("two rooms", path="plan.geojson")
    cache = tmp_path / "cache"
    scenes = _robot_run((source, 3, "val", (0.5, 1.0), str(cache)))
    # the file is named for the versions of the ground truth and the front end: a run cached under an older one of
    # either is not read back
    versions = f"-gt{GROUND_TRUTH_VERSION}-fe{FRONT_END_VERSION}.json"
    assert len(scenes) == 2 and [f.name[-len(versions) :] for f in cache.glob("val/*.json")] == [versions]
    first, last = (Scene.from_dict(s) for s in scenes)
    assert len(first.planes) <= len(last.planes) and min(len(r.planes) for r in last.ground_truth.rooms) >= 4
    assert last.ground_truth.walls  # the partition's two faces
    assert _robot_run((source, 3, "val", (0.5, 1.0), str(cache))) == json.loads(json.dumps(scenes))
    # a training snapshot of the same run is turned as a whole about the start, by an angle far from none (the map's
    # own orientation error, a degree or two, is the same in both and cancels)
    turned = Scene.from_dict(_robot_run((source, 3, "train", (1.0,), None))[0])
    unturned = {p.id: p.normal_2d for p in last.planes}
    pairs = [(unturned[p.id], p.normal_2d) for p in turned.planes if p.id in unturned]
    turns = np.degrees([math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1]) for a, b in pairs])
    assert len(turns) >= 4 and np.ptp(turns) < 1.0 and np.abs(turns).min() > 10.0


def test_r2v_plans_with_thick_walls_draw_each_plan_its_own_thickness(monkeypatch):
    """The ``r2v-thick`` view: the same plans at walls of a drawn thickness; a range of one value gives R2V's own
    view of a validation plan when that value is R2V's thickness, and two faces of a wall that far apart."""
    from pathlib import Path

    from f3dsg.datasets import r2v_scenes
    from f3dsg.floorplan.r2v import R2V_ENV_VAR, WALL_THICKNESS

    monkeypatch.setenv(R2V_ENV_VAR, str(Path(__file__).parent / "fixtures" / "r2v"))
    standard = r2v_scenes("val", limit=3, progress=False)
    same = r2v_scenes("val", 3, False, (WALL_THICKNESS, WALL_THICKNESS))
    assert [s.source for s in same] == ["r2v-thick"] * 3 and [s.scene for s in same] == [s.scene for s in standard]
    gaps = []  # between the faces' centroids across the wall, the front end's noise on them
    for item in r2v_scenes("val", 3, False, (0.4, 0.4)):
        planes = {p.id: p for p in item.scene.planes}
        for wall in item.scene.ground_truth.walls:
            a, b = (planes[i] for i in wall.planes)
            gaps.append(abs(np.dot(np.subtract(b.centroid[:2], a.centroid[:2]), a.normal[:2])))
    assert len(gaps) > 10 and 0.38 < np.median(gaps) < 0.42
    drawn = r2v_scenes("train", 6, False, (0.05, 0.6))
    assert len(drawn) == 6 and drawn == r2v_scenes("train", 6, False, (0.05, 0.6))


def test_scaled_r2v_plans_are_the_thick_walled_plans_drawn_larger(monkeypatch):
    """The ``r2v-scaled`` view: each thick-walled plan at its estimated scale times a drawn factor, its walls as
    thick as in ``r2v-thick``: a factor of one gives that view's planes, 1.5 a plan half as large again with doors
    as wide as before."""
    from pathlib import Path

    from f3dsg.datasets import r2v_scenes
    from f3dsg.floorplan import r2v

    monkeypatch.setenv(r2v.R2V_ENV_VAR, str(Path(__file__).parent / "fixtures" / "r2v"))
    thick = r2v_scenes("val", 3, False, (0.05, 0.6))
    same = r2v_scenes("val", 3, False, (0.05, 0.6), (1.0, 1.0))
    assert [s.source for s in same] == ["r2v-scaled"] * 3
    assert [s.scene.planes for s in same] == [s.scene.planes for s in thick]

    def extent(scene) -> float:
        return float(np.ptp([p.centroid[:2] for p in scene.planes], axis=0).sum())

    read = r2v.read_r2v
    enlarged = []

    def reading(*args, **options):
        enlarged.append(options.get("enlarge"))
        return read(*args, **options)

    monkeypatch.setattr(r2v, "read_r2v", reading)
    # the first two plans import at both scales (a plan whose walls leave a room open may close when larger),
    # their doors as wide as at the estimated scale (test_r2v: enlarge)
    for large, plain in zip(r2v_scenes("val", 2, False, (0.05, 0.6), (1.5, 1.5)), thick):
        assert 1.45 < extent(large.scene) / extent(plain.scene) < 1.55
    assert enlarged and all(e == 1.5 for e in enlarged)
    drawn = r2v_scenes("train", 4, False, (0.05, 0.6), (0.8, 1.6))
    assert drawn == r2v_scenes("train", 4, False, (0.05, 0.6), (0.8, 1.6))
    with pytest.raises(InvalidInputError, match="needs a wall range"):
        r2v_scenes("val", 3, False, None, (0.8, 1.6))

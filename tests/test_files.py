"""Output files are written whole or not at all, and a failure names the file."""

import json
import sys

import pytest

from conftest import run_cli
from f3dsg.errors import InvalidInputError
from f3dsg.files import staged, write_atomically, write_text


def test_a_write_that_fails_half_way_leaves_the_file_that_was_there(tmp_path):
    target = tmp_path / "graph.json"
    target.write_text("before")

    def half(path):
        path.write_text("half of it")
        raise OSError(28, "No space left on device")

    with pytest.raises(InvalidInputError, match=f"cannot write {target}: No space left on device"):
        write_atomically(target, half)
    assert target.read_text() == "before" and sorted(p.name for p in tmp_path.iterdir()) == ["graph.json"]
    write_text(target, "after")
    assert target.read_text() == "after" and oct(target.stat().st_mode & 0o777) != "0o600"


def test_staged_outputs_land_together_or_not_at_all(tmp_path):
    first, second = tmp_path / "a.json", tmp_path / "b.json"
    first.write_text("old a")
    with pytest.raises(RuntimeError):
        with staged() as output:
            output(first).write_text("new a")
            raise RuntimeError("the picture failed")
    assert first.read_text() == "old a" and not second.exists() and len(list(tmp_path.iterdir())) == 1
    with staged() as output:
        output(first).write_text("new a")
        output(second).write_text("new b")
    assert first.read_text() == "new a" and second.read_text() == "new b"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs /dev/full and /proc")
def test_detect_names_the_file_it_cannot_write_and_leaves_nothing_behind(tmp_path):
    scene = {
        "format": "f3dsg.scene/1",
        "planes": [
            {"id": i, "centroid": [x, y, 1], "normal": n, "length": 4}
            for i, (x, y, n) in enumerate(
                [(0, 2, [1, 0, 0]), (2, 0, [0, 1, 0]), (4, 2, [-1, 0, 0]), (2, 4, [0, -1, 0])]
            )
        ],
    }
    (tmp_path / "scene.json").write_text(json.dumps(scene))
    full = run_cli("detect", str(tmp_path / "scene.json"), "-o", "/dev/full")
    assert full.returncode == 2 and "cannot write /dev/full: No space left on device" in full.stderr
    (tmp_path / "g.json").write_text("earlier")
    refused = run_cli("detect", str(tmp_path / "scene.json"), "-o", str(tmp_path / "g.json"), "--png", "/proc/x.png")
    assert (
        refused.returncode == 2 and "cannot write /proc/x.png" in refused.stderr and "Traceback" not in refused.stderr
    )
    assert (tmp_path / "g.json").read_text() == "earlier" and len(list(tmp_path.iterdir())) == 2
    into_file = run_cli("detect", str(tmp_path / "scene.json"), "-o", str(tmp_path / "scene.json" / "x.json"))
    assert into_file.returncode == 2 and "scene.json is a file" in into_file.stderr


def test_a_command_may_overwrite_its_earlier_output(tmp_path, two_room_plan):
    from f3dsg.floorplan import derive_scene
    from f3dsg.scene import write_scene

    write_scene(derive_scene(two_room_plan), tmp_path / "scene.json")
    for _ in range(2):
        result = run_cli("plot", str(tmp_path / "scene.json"), "-o", str(tmp_path / "scene.png"))
        assert result.returncode == 0, result.stderr
    assert (tmp_path / "scene.png").read_bytes()[:4] == b"\x89PNG" and len(list(tmp_path.iterdir())) == 2

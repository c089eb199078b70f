"""Shared helpers: hand-built floor plans whose ground truth is worked out by hand."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import pytest
from shapely.geometry import LineString

from f3dsg.floorplan import Floorplan, Opening, Wall
from f3dsg.floorplan.model import wall_footprint

THICKNESS = 0.2


def centreline_plan(lines, doors=(), thickness: float = THICKNESS) -> Floorplan:
    """A floor plan from wall centrelines and door segments, all of one thickness."""
    walls = tuple(Wall(wall_footprint(LineString(line), thickness), LineString(line), thickness) for line in lines)
    openings = tuple(Opening.on_centreline(LineString(d), thickness) for d in doors)
    return Floorplan(walls, openings)


def storey_above(planes, first_id: int, height: float = 3.0) -> tuple:
    """The planes ``height`` higher, their ids from ``first_id`` on: the same plan one storey up."""
    return tuple(
        replace(p, id=first_id + p.id, centroid=(p.centroid[0], p.centroid[1], p.centroid[2] + height)) for p in planes
    )


def run_cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    """Run the real ``f3dsg`` command in a subprocess."""
    return subprocess.run(
        [sys.executable, "-m", "f3dsg.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


@pytest.fixture
def two_room_plan() -> Floorplan:
    """Two 4 m x 4 m rooms (centrelines) side by side, one 0.9 m door in the wall between them."""
    outline = [((0, 0), (8, 0)), ((8, 0), (8, 4)), ((8, 4), (0, 4)), ((0, 4), (0, 0))]
    return centreline_plan(outline + [((4, 0), (4, 4))], doors=[((4, 1.5), (4, 2.4))])

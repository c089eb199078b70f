"""Floor plans: the model, ground truth derivation, synthetic layouts and real-plan importers."""

from f3dsg.floorplan.ground_truth import derive_scene, door_graph
from f3dsg.floorplan.model import Floorplan, Opening, Room, Wall, read_floorplan, write_floorplan

__all__ = ["Floorplan", "Opening", "Room", "Wall", "derive_scene", "door_graph", "read_floorplan", "write_floorplan"]

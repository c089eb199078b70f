"""Floor plans: the model, ground truth derivation, synthetic layouts and real-plan importers."""

from f3dsg.floorplan.ground_truth import derive_scene, door_graph
from f3dsg.floorplan.model import (
    Floorplan,
    FloorplanWarning,
    Opening,
    Room,
    Wall,
    read_floorplan,
    write_floorplan,
)
from f3dsg.floorplan.r2v import (
    R2V_ENV_VAR,
    R2VImportReport,
    R2VPlanError,
    find_r2v_root,
    import_r2v_dataset,
    import_r2v_plan,
    r2v_plan_ids,
    r2v_plan_path,
    r2v_split,
    read_r2v,
)
from f3dsg.floorplan.synthetic import ENVIRONMENTS, EnvironmentSpec, GeneratorConfig, generate_floorplan
from f3dsg.scene import UNITS

__all__ = [
    "ENVIRONMENTS",
    "EnvironmentSpec",
    "Floorplan",
    "FloorplanWarning",
    "GeneratorConfig",
    "Opening",
    "R2VImportReport",
    "R2VPlanError",
    "R2V_ENV_VAR",
    "Room",
    "UNITS",
    "Wall",
    "derive_scene",
    "door_graph",
    "find_r2v_root",
    "generate_floorplan",
    "import_r2v_dataset",
    "import_r2v_plan",
    "r2v_plan_ids",
    "r2v_plan_path",
    "r2v_split",
    "read_r2v",
    "read_floorplan",
    "write_floorplan",
]

"""f3dsg: learned rooms and walls with uncertainty for factorized 3D scene graphs."""

from f3dsg.errors import InvalidInputError
from f3dsg.scene import Concept, ConceptGraph, GroundTruth, Plane, Scene

__version__ = "0.1.0"
__all__ = ["Concept", "ConceptGraph", "GroundTruth", "InvalidInputError", "Plane", "Scene", "__version__"]

"""Concepts: confident pair classes, room communities, validated walls, tracking, locations, the online detector."""

from f3dsg.concepts.detector import ConceptDetector, ConceptDiff, DetectionSettings, Found, detect, located, observe
from f3dsg.concepts.location import Location, Locator
from f3dsg.concepts.tracker import CommunityTracker, TrackerSettings

__all__ = [
    "CommunityTracker",
    "ConceptDetector",
    "ConceptDiff",
    "DetectionSettings",
    "Found",
    "Location",
    "Locator",
    "TrackerSettings",
    "detect",
    "located",
    "observe",
]

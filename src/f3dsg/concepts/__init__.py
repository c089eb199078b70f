"""Concepts: confident pair classes, room communities, validated walls, tracking, locations, the online detector."""

from f3dsg.concepts.detector import ConceptDetector, ConceptDiff, DetectionSettings, detect, located, observe
from f3dsg.concepts.location import Location, Locator
from f3dsg.concepts.tracker import CommunityTracker, TrackerSettings

__all__ = ["CommunityTracker", "ConceptDetector", "ConceptDiff", "DetectionSettings", "Location", "Locator",
           "TrackerSettings", "detect", "located", "observe"]

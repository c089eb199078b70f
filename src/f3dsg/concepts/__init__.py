"""Concepts: confident pair classes, room communities, validated walls, tracking, the online detector."""

from f3dsg.concepts.detector import ConceptDetector, ConceptDiff, DetectionSettings, detect, observe
from f3dsg.concepts.tracker import CommunityTracker, TrackerSettings

__all__ = ["CommunityTracker", "ConceptDetector", "ConceptDiff", "DetectionSettings", "TrackerSettings", "detect", "observe"]

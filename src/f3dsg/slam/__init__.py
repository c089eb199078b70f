"""Robot runs: a simulator in any floor plan (route, 2-D LiDAR, odometry), the plane front end, the iSAM2
backend with concept factors, and the methods that map one run (``slam.run``)."""

METHODS = ("odometry", "planes", "learned", "semantic-only", "classic", "oracle")
"""The ways to map a run: dead reckoning, planes only, planes with the concept factors of each mode, and the
ground-truth concepts (``oracle``)."""

"""Robot runs: a simulator in any floor plan (route, 2-D LiDAR, odometry), the plane front end, the iSAM2
backend with concept factors, and the methods that map one run (``slam.run``)."""

BASELINE_METHODS = ("sgraphs", "hydra", "sghsgnn")
"""The baselines' rooms and walls as factors: S-Graphs+, Hydra and SghsGnn (``slam.baseline_layer``)."""
FREE_SPACE_METHODS = ("sgraphs", "hydra")
"""The baselines that read the free space of the scans."""
F3DSG_METHODS = ("odometry", "planes", "learned", "semantic-only", "classic", "oracle")
"""Dead reckoning, planes only, planes with the concept factors of each mode, and the ground-truth concepts
(``oracle``)."""
METHODS = (*F3DSG_METHODS[:-1], *BASELINE_METHODS, F3DSG_METHODS[-1])
"""Every way to map a run."""

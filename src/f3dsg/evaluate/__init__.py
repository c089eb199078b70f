"""Evaluation: metrics, timing and benchmark runners."""

TEST_PLANS = 30
"""Test plans per environment of the detection and model reports (`f3dsg report detection|sem-gat|met-gnn|sghsgnn`,
and `f3dsg train`'s), with the whole R2V test split: with 5–10, a set's F1 or IoU moved by 0.01–0.03 from one set of
plans to the next. The robot-run report keeps 3 (`f3dsg report slam`: minutes a run)."""

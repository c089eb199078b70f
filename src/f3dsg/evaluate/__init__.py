"""Evaluation: metrics, timing and benchmark runners."""

TEST_PLANS = 30
"""Test plans per environment of the test reports (`f3dsg report`, and `f3dsg train`'s), with the whole R2V test
split: with 5–10, a set's F1 or IoU moved by 0.01–0.02 from one set of plans to the next."""

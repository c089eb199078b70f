"""Evaluation: metrics, timing and benchmark runners."""

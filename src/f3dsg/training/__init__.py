"""Training: ``f3dsg train sem-gat`` and ``f3dsg train met-gnn`` reproduce the shipped weights from a seed
(``training.reproduce``)."""

from __future__ import annotations

from f3dsg.errors import checked_count


def check_schedule(settings) -> None:
    """Refuse a schedule that cannot train: no epoch (and so no best weights), no patience, empty batches, no thread."""
    for name in ("epochs", "patience", "batch_size", "threads"):
        checked_count(getattr(settings, name), name)

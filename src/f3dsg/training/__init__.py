"""Training: ``f3dsg train sem-gat`` and ``f3dsg train met-gnn`` reproduce the shipped weights from a seed
(``training.reproduce``)."""

from __future__ import annotations

from f3dsg.errors import checked_count


def training_scenes(settings, progress: bool = True):
    """The training and validation scenes a recipe names (``datasets.train_and_val_scenes``): its
    ``synthetic_train_per_environment``, ``synthetic_val_per_environment``, ``r2v_train``, ``r2v_val``, ``robot_runs``
    and, where it has them, ``synthetic_train_extra``, ``thick_r2v_train`` / ``thick_r2v_val`` and
    ``r2v_scale_range``."""
    from f3dsg.datasets import train_and_val_scenes

    return train_and_val_scenes(
        settings.synthetic_train_per_environment,
        settings.synthetic_val_per_environment,
        settings.r2v_train,
        settings.r2v_val,
        getattr(settings, "synthetic_train_extra", None),
        progress,
        settings.robot_runs,
        (getattr(settings, "thick_r2v_train", 0), getattr(settings, "thick_r2v_val", 0)),
        getattr(settings, "r2v_scale_range", None),
    )


def check_schedule(settings) -> None:
    """Refuse a schedule that cannot train: no epoch (and so no best weights), no patience, empty batches, no thread."""
    for name in ("epochs", "patience", "batch_size", "threads"):
        checked_count(getattr(settings, name), name)

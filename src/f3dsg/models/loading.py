"""Loading the weights that ship inside the package (``models/weights/*.pt``)."""

from __future__ import annotations

from pathlib import Path

import torch

from f3dsg.errors import InvalidInputError
from f3dsg.models.sem_gat import SemGAT

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
SEM_GAT_WEIGHTS = WEIGHTS_DIR / "sem_gat.pt"


def load_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"{path}: no such weights file (train one with `f3dsg train`)")
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a corrupt file
        raise InvalidInputError(f"{path}: not a weights file ({type(err).__name__})") from None
    if not isinstance(checkpoint, dict) or "config" not in checkpoint or "state_dict" not in checkpoint:
        raise InvalidInputError(f"{path}: not an f3dsg weights file (no config / state_dict)")
    return checkpoint


def load_sem_gat(path: str | Path | None = None) -> SemGAT:
    """The shipped Sem-GAT (or the one at ``path``), in eval mode."""
    path = SEM_GAT_WEIGHTS if path is None else path
    checkpoint = load_checkpoint(path)
    try:
        model = SemGAT(**checkpoint["config"])
        model.load_state_dict(checkpoint["state_dict"])
    except (TypeError, RuntimeError) as err:
        raise InvalidInputError(f"{path}: weights do not fit Sem-GAT ({str(err).splitlines()[0]})") from None
    return model.eval()

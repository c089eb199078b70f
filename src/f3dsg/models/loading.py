"""Loading the weights that ship inside the package (``models/weights/*.pt``)."""

from __future__ import annotations

from pathlib import Path

import torch

from f3dsg.errors import InvalidInputError
from f3dsg.floorplan.ground_truth import GROUND_TRUTH_VERSION
from f3dsg.models.met_gnn import MetGNN
from f3dsg.models.sem_gat import SemGAT
from f3dsg.models.sghsgnn import SghsGnn
from f3dsg.scene import checked_kind

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
SEM_GAT_WEIGHTS = WEIGHTS_DIR / "sem_gat.pt"


def met_gnn_weights(kind: str) -> Path:
    """Where the shipped Met-GNN of a concept type lives."""
    checked_kind(kind)
    return WEIGHTS_DIR / f"met_gnn_{kind}.pt"


def sghsgnn_weights(kind: str) -> Path:
    """Where the shipped SghsGnn pair classifier of a concept type lives."""
    checked_kind(kind)
    return WEIGHTS_DIR / f"sghsgnn_{kind}.pt"


def save_checkpoint(model, path: str | Path, training: dict, history: dict, **extra) -> Path:
    """A model's weights and configuration with the settings and history of the training that made them, the
    ground-truth version its labels came from (and ``extra`` entries, such as a Met-GNN's concept kind), as
    ``load_checkpoint`` reads them."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    checkpoint = {"config": model.config, "state_dict": model.state_dict(), "training": training, "history": history}
    torch.save({**checkpoint, "ground_truth": GROUND_TRUTH_VERSION, **extra}, path)
    return path


def load_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if path.is_dir():
        raise InvalidInputError(f"{path}: a folder, not a weights file (.pt)")
    if not path.is_file():
        raise InvalidInputError(f"{path}: no such weights file (train one with `f3dsg train`)")
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a corrupt file
        raise InvalidInputError(f"{path}: not a weights file ({type(err).__name__})") from None
    if (
        not isinstance(checkpoint, dict)
        or not isinstance(checkpoint.get("config"), dict)
        or "state_dict" not in checkpoint
    ):
        raise InvalidInputError(f"{path}: not an f3dsg weights file (no config / state_dict)")
    return checkpoint


def _built(model_class, checkpoint: dict, path: str | Path):
    """The model that ``checkpoint`` describes, with its weights, in eval mode."""
    try:
        model = model_class(**checkpoint["config"])
        model.load_state_dict(checkpoint["state_dict"])
    except (
        TypeError,
        ValueError,
        RuntimeError,
        AttributeError,
    ) as err:  # a config the class refuses, weights that differ
        raise InvalidInputError(
            f"{path}: weights do not fit {model_class.__name__} ({str(err).splitlines()[0]})"
        ) from None
    return model.eval()


def load_sem_gat(path: str | Path | None = None, bfloat16: bool = False) -> SemGAT:
    """The shipped Sem-GAT (or the one at ``path``), in eval mode; in bfloat16 if asked, which is faster
    where the CPU has bfloat16 units (``native_bfloat16``) and finds nearly the same rooms and walls."""
    path = SEM_GAT_WEIGHTS if path is None else path
    checkpoint = load_checkpoint(path)
    # weights saved before the pooling and the input dropout became settings: the sum, inputs dropped
    config = checkpoint["config"]
    checkpoint["config"] = {"aggregation": "add", "input_dropout": config.get("dropout", 0.1), **config}
    model = _built(SemGAT, checkpoint, path)
    return model.bfloat16() if bfloat16 else model


def native_bfloat16() -> bool:
    """Whether this CPU multiplies bfloat16 matrices natively (AVX512-BF16 or AMX); elsewhere it is emulated,
    and slower."""
    return torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported()


def load_met_gnn(kind: str, path: str | Path | None = None) -> MetGNN:
    """The shipped Met-GNN of ``kind`` (``room`` or ``wall``), or the one at ``path``, in eval mode (weights saved
    before the hull reference or the frame was a setting: relative to the mean of the planes, in the map's frame, as
    trained)."""
    older = {"reference": "mean", "frame": "map"}
    return _built_of_kind(MetGNN, kind, met_gnn_weights(kind) if path is None else path, older)


def load_sghsgnn(kind: str, path: str | Path | None = None) -> SghsGnn:
    """The shipped SghsGnn classifier of ``kind`` (same-``room`` or same-``wall``), or the one at ``path``, in eval
    mode; loaded once per process (the baseline runs it at every concept step of a robot run)."""
    if path is None:
        if kind not in _SHIPPED_SGHSGNN:
            _SHIPPED_SGHSGNN[kind] = _built_of_kind(SghsGnn, kind, sghsgnn_weights(kind))
        return _SHIPPED_SGHSGNN[kind]
    return _built_of_kind(SghsGnn, kind, path)


_SHIPPED_SGHSGNN: dict[str, SghsGnn] = {}


def _built_of_kind(model_class, kind: str, path: str | Path, older: dict | None = None):
    """A per-concept model (Met-GNN, SghsGnn) whose checkpoint must say it is for ``kind``; ``older``: the
    settings that a checkpoint saved before they existed was trained with."""
    checkpoint = load_checkpoint(path)
    if checkpoint.get("kind") != kind:
        raise InvalidInputError(
            f"{path}: holds a {model_class.__name__} for {checkpoint.get('kind')!r}, not for {kind!r}"
        )
    checkpoint["config"] = {**(older or {}), **checkpoint["config"]}
    return _built(model_class, checkpoint, path)

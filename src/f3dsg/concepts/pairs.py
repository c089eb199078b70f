"""From Monte-Carlo class probabilities to confident undirected pair classes.

Sem-GAT already scores each unordered pair once from both directions, so the two directions are one
edge by construction. Edge confidence ``q_e`` is the MC-averaged probability of the winning class:
it is what the calibration report measures (ECE), it lies in [0, 1] with a meaning (how often that
class is right), and unlike the vote share over passes it does not jump in steps of 1/M. A pair whose
confidence is below ``tau_e`` becomes ``none``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from f3dsg.graph import NONE


@dataclass(frozen=True)
class PairClasses:
    """Per unordered pair: node indices ``pairs (P, 2)``, class ``(P,)``, confidence ``(P,)``, and the
    MC mean and standard deviation (over the passes) of every class probability, ``mean`` and ``spread``
    ``(P, 3)``."""

    pairs: np.ndarray
    classes: np.ndarray
    confidence: np.ndarray
    mean: np.ndarray
    spread: np.ndarray

    def of_class(self, cls: int) -> tuple[np.ndarray, np.ndarray]:
        keep = self.classes == cls
        return self.pairs[keep], self.confidence[keep]


def pass_statistics(passes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mean and the population standard deviation over the passes of probabilities ``(M, P, 3)``, each
    ``(P, 3)``; each pair's numbers are its own, whichever other pairs come with it."""
    mean = passes.mean(axis=0)
    return mean, np.sqrt(np.square(passes - mean).mean(axis=0))  # the population std, 8x faster than torch's here


def pair_classes(pairs: np.ndarray, mean: np.ndarray, spread: np.ndarray, tau_e: float) -> PairClasses:
    """Classes of the pairs ``(P, 2)`` from their MC ``mean`` and ``spread`` ``(P, 3)``: argmax of the mean,
    ``none`` below ``tau_e``."""
    classes = mean.argmax(axis=1) if len(mean) else np.zeros(0, dtype=np.int64)
    confidence = mean[np.arange(len(mean)), classes] if len(mean) else np.zeros(0)
    return PairClasses(pairs, np.where(confidence >= tau_e, classes, NONE), confidence, mean, spread)


def confident_classes(probabilities: torch.Tensor, pair_index: torch.Tensor, tau_e: float) -> PairClasses:
    """Classes from MC probabilities ``(M, P, 3)`` of the pairs ``pair_index (2, P)`` (``pair_classes``)."""
    mean, spread = pass_statistics(probabilities.numpy().reshape(len(probabilities), -1, 3))
    return pair_classes(pair_index.numpy().T.reshape(-1, 2), mean, spread, tau_e)

"""Monte-Carlo dropout that runs M stochastic passes as one batched forward.

The M passes are M copies of the input stacked along the first dimension (copy-major). Each pass
samples one thinned network: a layer drops the same input units for every row (node, edge or pair)
of that pass, which is the weight-space reading of dropout (Gal & Ghahramani) and costs one mask per
layer instead of one per row. Every row still sees each unit dropped with probability p, as in
training. Copy ``m`` draws its masks from its own generator seeded with ``seed + m``, so one batched
forward over M copies gives exactly the results of M separate single-copy forwards seeded
``seed, seed + 1, …``.
"""

from __future__ import annotations

import torch
from torch import nn


class MonteCarlo:
    """Shared switch of a model's ``MCDropout`` layers: off, or M copies with their generators."""

    def __init__(self) -> None:
        self.generators: list[torch.Generator] | None = None

    def start(self, copies: int, seed: int) -> None:
        self.generators = [torch.Generator().manual_seed(seed + m) for m in range(copies)]

    def stop(self) -> None:
        self.generators = None


class MCDropout(nn.Module):
    """Dropout on the input of a linear layer: ordinary in training, one seeded mask per pass under Monte Carlo."""

    def __init__(self, p: float, monte_carlo: MonteCarlo) -> None:
        super().__init__()
        self.p = p
        self.monte_carlo = monte_carlo

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        generators = self.monte_carlo.generators
        if self.p == 0.0 or (generators is None and not self.training):
            return x
        if generators is None:
            return nn.functional.dropout(x, self.p, training=True)
        copies = len(generators)
        keep = torch.stack([torch.rand(x.shape[1:], generator=g, dtype=x.dtype) >= self.p for g in generators])
        thinned = x.view(copies, -1, *x.shape[1:]) * (keep.unsqueeze(1) / (1.0 - self.p))
        return thinned.view_as(x)

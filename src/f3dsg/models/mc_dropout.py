"""Monte-Carlo dropout that runs M stochastic passes as one batched forward.

The M passes are M copies of the input stacked along the first dimension (copy-major). Each pass
samples one thinned network: a layer drops the same input units for every row (node, edge or pair)
of that pass, which is the weight-space reading of dropout (Gal & Ghahramani) and costs one mask per
layer instead of one per row. Every row still sees each unit dropped with probability p, as in
training. Copy ``m`` draws its masks from its own generator seeded with ``seed + m``, so one batched
forward over M copies gives exactly the results of M separate single-copy forwards seeded
``seed, seed + 1, …``. A run may also keep each layer's masks (``start(…, kept=…)``) so that a forward computed
in pieces over several calls (``models.sem_gat_states``) uses the masks of one whole forward.
"""

from __future__ import annotations

from functools import partial

import torch
from torch import nn

MC_PASSES = 10
"""Monte-Carlo dropout passes at inference (the paper's M), for Sem-GAT and the Met-GNNs alike."""


class MonteCarlo:
    """Shared switch of a model's dropout layers: off, or M copies with their generators."""

    def __init__(self) -> None:
        self.generators: list[torch.Generator] | None = None
        self.kept: dict | None = None

    def start(self, copies: int, seed: int, kept: dict | None = None) -> None:
        """M = ``copies`` passes from here on. ``kept``: each layer's draw is stored there the first time and
        read back after, so every later call of that layer (in this run or in a later one given the same
        dict) drops the same units."""
        self.generators = [torch.Generator().manual_seed(seed + m) for m in range(copies)]
        self.kept = kept

    def stop(self) -> None:
        self.generators = None
        self.kept = None

    @property
    def copies(self) -> int:
        return len(self.generators)

    def samples(self, p: float) -> bool:
        """Whether a layer with dropout ``p`` draws per-pass masks now (outside Monte Carlo, or at p = 0, it
        is an ordinary layer)."""
        return self.generators is not None and p > 0.0

    def scaled_masks(self, layer: nn.Module, units: int, p: float, dtype: torch.dtype) -> torch.Tensor:
        """One kept-unit mask per copy of ``layer``'s input, ``(M, units)``, scaled by ``1 / (1 − p)``, in
        ``dtype``. The draws are float32 whatever ``dtype``, so a bfloat16 model drops the same units as its
        float32 original."""
        uniform = None if self.kept is None else self.kept.get(layer)
        if uniform is None:
            uniform = torch.stack([torch.rand(units, generator=g) for g in self.generators])
            if self.kept is not None:
                self.kept[layer] = uniform
        return ((uniform >= p) / (1.0 - p)).to(dtype)


def kept_passes(kept: dict, start: int, copies: int) -> dict:
    """The masks of passes ``start … start + copies − 1`` of a run's ``kept`` masks (``MonteCarlo.start``)."""
    return {layer: masks[start : start + copies] for layer, masks in kept.items()}


class MCDropout(nn.Module):
    """Dropout on the input of a layer we do not own: ordinary in training, one seeded mask per pass under
    Monte Carlo."""

    def __init__(self, p: float, monte_carlo: MonteCarlo) -> None:
        super().__init__()
        self.p = p
        self.monte_carlo = monte_carlo

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.monte_carlo.samples(self.p):
            return nn.functional.dropout(x, self.p, training=self.training)
        masks = self.monte_carlo.scaled_masks(self, x.shape[1], self.p, x.dtype)
        return (x.view(len(masks), -1, x.shape[1]) * masks.unsqueeze(1)).view_as(x)


class MCLinear(nn.Linear):
    """A linear layer with dropout on its input.

    Under Monte Carlo, pass m's mask scales the columns of the weight instead of the input rows, so
    the M copies are one batched matrix product ``(M, rows, in) @ (M, in, out)`` and the activations,
    much larger than the weights, are never masked.
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        p: float,
        monte_carlo: MonteCarlo,
        bias: bool = True,
        device: torch.device | str | None = None,
    ) -> None:
        super().__init__(in_features, out_features, bias=bias, device=device)
        self.p = p
        self.monte_carlo = monte_carlo

    @classmethod
    def replacing(cls, linear: nn.Module, p: float, monte_carlo: MonteCarlo) -> "MCLinear":
        """An ``MCLinear`` that owns ``linear``'s parameters (a layer inside a module we do not own, such as
        PyG's), made without drawing random numbers, so seeded training is unchanged by the swap."""
        layer = nn.utils.skip_init(
            cls, linear.weight.shape[1], linear.weight.shape[0], p, monte_carlo, bias=linear.bias is not None
        )
        layer.weight, layer.bias = linear.weight, linear.bias
        return layer

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.monte_carlo.samples(self.p):
            return super().forward(nn.functional.dropout(x, self.p, training=self.training))
        masks = self.monte_carlo.scaled_masks(self, self.in_features, self.p, x.dtype)
        weights = self.weight.t().unsqueeze(0) * masks.unsqueeze(2)
        x = x.view(len(masks), -1, self.in_features)
        out = torch.bmm(x, weights) if self.bias is None else torch.baddbmm(self.bias, x, weights)
        return out.view(-1, self.out_features)

    def over_copies(self, x: torch.Tensor, product: torch.Tensor | None = None) -> torch.Tensor:
        """The layer on every Monte-Carlo copy of the same rows ``x (rows, in)``: ``(copies · rows, out)``,
        copy-major, as ``self(x.repeat(copies, 1))`` gives it, without building the repeated input. A copy keeps
        ``1 − p`` of the units, so in float32 it is the unthinned product ``x Wᵀ`` (``product``, computed here
        if not given: one product serves every batch of copies) less the share of the units it drops, scaled:
        ``(x Wᵀ − x_D W_Dᵀ) / (1 − p) + b``, a tenth of a copy's product at p = 0.1 (equal to the thinned product
        to float rounding). Sem-GAT's 10 decoder passes on one thread, against the copies' masked weights side by
        side: 3,500 pairs 39 → 16 ms, 14,724 pairs 191 → 73 ms, 72,000 pairs 914 → 363 ms. In bfloat16 the
        difference would lose the digits it keeps, so there the masked weights are multiplied side by side."""
        copies = self.monte_carlo.copies
        if not self.monte_carlo.samples(self.p):
            return self(x).repeat(copies, 1)
        masks = self.monte_carlo.scaled_masks(self, self.in_features, self.p, x.dtype)
        weight = self.weight.t()
        if x.dtype == torch.bfloat16:
            weights = (weight.unsqueeze(0) * masks.unsqueeze(2)).transpose(0, 1).reshape(self.in_features, -1)
            out = x @ weights if self.bias is None else torch.addmm(self.bias.repeat(copies), x, weights)
            return out.view(len(x), copies, self.out_features).transpose(0, 1).reshape(-1, self.out_features)
        dropped = [torch.nonzero(m == 0).view(-1) for m in masks]
        width = max(len(d) for d in dropped)
        units = torch.zeros((copies, width), dtype=torch.long)
        dropped_weights = torch.zeros((copies, width, self.out_features), dtype=x.dtype)
        for k, d in enumerate(dropped):
            units[k, : len(d)] = d
            dropped_weights[k, : len(d)] = weight[d]
        lost = torch.bmm(x.index_select(1, units.view(-1)).view(len(x), copies, width).transpose(0, 1), dropped_weights)
        out = torch.sub((x @ weight if product is None else product).unsqueeze(0), lost).mul_(1.0 / (1.0 - self.p))
        if self.bias is not None:
            out.add_(self.bias)
        return out.view(-1, self.out_features)

    def gathered(self, nodes: torch.Tensor, edges: torch.Tensor, src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
        """The layer on each edge's ``[nodes[src], edges, nodes[dst]]``, ``(E, out)``, from nodes ``(N, hv)`` and
        edges ``(E, he)``. Outside training the mask (under Monte Carlo, one per pass) is the same for every row,
        so the node columns are multiplied once per node (the bias added there too) and the products gathered,
        which equals the product with the built input to float rounding and never builds that ``(E, 2·hv + he)``
        input (129 MB on a 5,000-plane map): Sem-GAT's MC forward in float32 is 1.2–1.3× faster on 100 planes and
        1.07–1.2× on 1,000. In training, dropout is per element, so the input is built; in bfloat16 too, where
        the two extra element-wise adds cost more than the smaller product saves (5–10 % slower)."""
        sampled = self.monte_carlo.samples(self.p)
        if (self.training and self.p > 0.0 and not sampled) or edges.dtype == torch.bfloat16:
            return self(torch.cat([nodes.index_select(0, src), edges, nodes.index_select(0, dst)], dim=1))
        copies, width = self.monte_carlo.copies if sampled else 1, nodes.shape[1]
        weight = self.weight.t().unsqueeze(0)
        if sampled:
            weight = weight * self.monte_carlo.scaled_masks(self, self.in_features, self.p, edges.dtype).unsqueeze(2)
        w_src, w_edge, w_dst = weight.split([width, self.in_features - 2 * width, width], dim=1)

        def per_node(w: torch.Tensor, bias: torch.Tensor | None = None) -> torch.Tensor:
            products = torch.bmm if bias is None else partial(torch.baddbmm, bias)
            return products(nodes.view(copies, -1, width), w).view(-1, self.out_features)

        out = torch.bmm(edges.view(copies, -1, edges.shape[1]), w_edge).view(-1, self.out_features)
        return out.add_(per_node(w_src, self.bias).index_select(0, src)).add_(per_node(w_dst).index_select(0, dst))

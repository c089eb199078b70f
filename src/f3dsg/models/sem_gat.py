"""Sem-GAT: classifies each plane pair of the proximity graph as none, same-room or same-wall.

Encode-process-decode. Each hop updates nodes with an edge-aware GATv2 attention whose messages are
max-pooled over the neighbours (as in the paper) and whose heads are concatenated,
``v' = g_v([v_i, max_j GAT(v_i, e_ij, v_j)])``, and edges with ``e' = g_e([v_i, e_ij, v_j])``. The
attention is narrow (8 heads of 4 channels): it runs on every directed edge of M stacked copies, so
its width sets most of the Monte-Carlo forward's cost. The decoder reads a pair through symmetric
functions of its two ends and two directions, ``g_d([v_i + v_j, v_i ⊙ v_j, e_ij + e_ji, e_ij ⊙ e_ji])``,
so renumbering the planes cannot change a prediction. Every linear layer after the encoders has dropout
on its input (``MCLinear``, also as the attention's edge projection; ``MCDropout`` on the attention's
node input), which stays on for Monte-Carlo passes; the encoders' weights are sampled through the
masks on their outputs, which the first hop applies. The raw input features are kept whole
(``input_dropout`` 0): a dropped ``clearest_sight`` reads as two planes that see each other. Widths, hops
and dropout choices with their validation scores: ``docs/experiments.md`` (Sem-GAT).
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import torch
from torch import nn
from torch_geometric.nn import GATv2Conv

from f3dsg.errors import InvalidInputError
from f3dsg.graph import EDGE_FEATURES
from f3dsg.models.mc_dropout import MC_PASSES, MCDropout, MCLinear, MonteCarlo, kept_passes


def _mlp(sizes: list[int], dropout: float, monte_carlo: MonteCarlo, last_activation: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = []
    for k in range(len(sizes) - 1):
        layers.append(MCLinear(sizes[k], sizes[k + 1], dropout, monte_carlo))
        if k < len(sizes) - 2 or last_activation:
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


EDGE_BLOCK = 32_768
"""Edges whose new states a hop computes at once outside Monte Carlo: on a 5,000-plane map (144,000 edges) the edge
layer's input gathers and hidden states took some 110 MB next to the states in and out."""


class Hop(nn.Module):
    """One message-passing hop: nodes ``(N, hv)`` and edges ``(E, he)`` in, the same shapes out.

    ``aggregation`` pools the attention-weighted messages over a node's neighbours: ``"max"`` (the paper's
    ``max_j``; validation room IoU 0.906 against 0.902 for ``"add"``, GAT's usual sum) or any PyG ``aggr``."""

    def __init__(
        self,
        hv: int,
        he: int,
        heads: int,
        head_channels: int,
        dropout: float,
        monte_carlo: MonteCarlo,
        aggregation: str,
    ) -> None:
        super().__init__()
        self.drop_nodes = MCDropout(dropout, monte_carlo)
        self.attention = GATv2Conv(hv, head_channels, heads=heads, edge_dim=he, add_self_loops=False, aggr=aggregation)
        # the edges' dropout goes into the attention's edge projection, their only reader there, so under Monte
        # Carlo it masks that weight's columns instead of the (M·E, he) edge states
        self.attention.lin_edge = MCLinear.replacing(self.attention.lin_edge, dropout, monte_carlo)
        self.g_v = _mlp([hv + heads * head_channels, hv, hv], dropout, monte_carlo)
        self.g_e = _mlp([2 * hv + he, he, he], dropout, monte_carlo)

    def forward(self, v: torch.Tensor, e: torch.Tensor, edge_index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        dropped = self.drop_nodes(v)
        return self.new_nodes(dropped, dropped, v, e, edge_index), self.new_edges(v, e, *edge_index)

    def new_nodes(
        self, sources: torch.Tensor, dropped: torch.Tensor, targets: torch.Tensor, e: torch.Tensor, edge_index
    ) -> torch.Tensor:
        """New states ``(T, hv)`` of target nodes ``targets (T, hv)`` (``dropped``: through ``drop_nodes``) from
        the dropped source states ``(S, hv)`` along edges ``edge_index (2, E)`` (source row, target row) with
        states ``e (E, he)``: the whole graph when sources and targets are all nodes, or a part of it."""
        messages = self.attention((sources, dropped), edge_index, e)
        return self.g_v(torch.cat([targets, messages], dim=1))

    def new_edges(self, v: torch.Tensor, e: torch.Tensor, src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
        """New states ``(E, he)`` of edges ``e (E, he)`` from ``src → dst`` (rows of the nodes ``v``). Outside
        training and Monte Carlo (whose copies are stacked along the rows) in blocks of ``EDGE_BLOCK`` edges, so
        that the layers' temporaries stay small next to the states."""
        first = self.g_e[0]
        if self.training or first.monte_carlo.samples(first.p) or len(src) <= EDGE_BLOCK:
            return self.g_e[1:](first.gathered(v, e, src, dst))
        out = e.new_empty((len(src), first.out_features))
        for start in range(0, len(src), EDGE_BLOCK):
            rows = slice(start, start + EDGE_BLOCK)
            out[rows] = self.g_e[1:](first.gathered(v, e[rows], src[rows], dst[rows]))
        return out


MC_BATCH_ROWS = 24_000
"""Edge rows (copies × directed edges) per batched Monte-Carlo forward. One forward over all M copies is
fastest while they are few, but on larger graphs its per-edge states outgrow the cache. One thread,
M = 10, seconds in one batch against batches of at most 24,000 rows: float32 at k = 15, 500 planes
0.28 → 0.23 and 1,000 planes 0.58 → 0.45; at k = 25, 1,000 planes 0.93 → 0.79 (bfloat16 0.61 → 0.45).
Up to about 130 planes at k = 15 all ten passes stay one batch (100 planes: 50 ms either way)."""


def pass_batches(passes: int, edges: int, batch_rows: int = MC_BATCH_ROWS) -> tuple[torch.Tensor, ...]:
    """The pass numbers ``0 … passes − 1`` split into as few, as even batches as keep each within ``batch_rows``
    edge rows (a batch holds at least one pass)."""
    return torch.arange(passes).tensor_split(math.ceil(passes / max(1, batch_rows // max(1, edges))))


SAMPLED = ("all", "decoder")
"""Which layers a Monte-Carlo pass samples: ``"all"`` (the paper's MC dropout: every pass runs the whole network
with its own masks) or ``"decoder"`` (the encoders and hops run once, without dropout, and only the decoder is
sampled: a pass costs a decoder forward; validation numbers in ``docs/experiments.md``, Sem-GAT speed)."""


def checked_sampled(sampled: str) -> str:
    """``sampled`` if it names one of ``SAMPLED``, else an ``InvalidInputError`` that lists them."""
    if sampled not in SAMPLED:
        raise InvalidInputError(f"sampled must be one of {', '.join(SAMPLED)}, got {sampled!r}")
    return sampled


def pair_input(vi: torch.Tensor, vj: torch.Tensor, eij: torch.Tensor, eji: torch.Tensor) -> torch.Tensor:
    """The decoder's input ``(P, 2·hv + 2·he)`` from a pair's end nodes ``(P, hv)`` and its two edges ``(P, he)``:
    symmetric in the two ends and the two directions."""
    return torch.cat([vi + vj, vi * vj, eij + eji, eij * eji], dim=1)


def pass_probabilities(logits: torch.Tensor, passes: int) -> torch.Tensor:
    """Probabilities ``(passes, P, 3)`` from pass-major logits ``(passes · P, 3)``."""
    # softmax over a trailing axis of 3 is ~10x slower on a CPU than over a long middle one
    return logits.view(passes, -1, 3).transpose(1, 2).softmax(dim=1).transpose(1, 2).contiguous()


class SemGAT(nn.Module):
    """Pair classifier over a proximity graph.

    Input: ``x (N, node_in)``, ``edge_attr (E, edge_in)``, ``edge_index (2, E)`` and ``pair_edges (2, P)``,
    the forward and backward edge of each unordered pair. Output: logits ``(P, 3)``. Node and edge states
    are 64 and 96 wide: at 32 / 48 the model underfit (validation F1 0.956 against 0.966, test same-room
    F1 on large-nonrect 0.906 against 0.928, both with input dropout), for about 1.75× the time of a
    Monte-Carlo forward. Without input dropout the 64 / 96 model scores 0.979 and 0.974.
    """

    def __init__(
        self,
        node_in: int = 1,
        edge_in: int = len(EDGE_FEATURES),
        hidden_nodes: int = 64,
        hidden_edges: int = 96,
        heads: int = 8,
        head_channels: int = 4,
        hops: int = 2,
        decoder: tuple[int, ...] = (64, 64),
        dropout: float = 0.1,
        aggregation: str = "max",
        input_dropout: float = 0.0,
    ) -> None:
        super().__init__()
        self.config = dict(
            node_in=node_in,
            edge_in=edge_in,
            hidden_nodes=hidden_nodes,
            hidden_edges=hidden_edges,
            heads=heads,
            head_channels=head_channels,
            hops=hops,
            decoder=tuple(decoder),
            dropout=dropout,
            aggregation=aggregation,
            input_dropout=input_dropout,
        )
        self.monte_carlo = MonteCarlo()
        self.encode_nodes = _mlp([node_in, hidden_nodes], input_dropout, self.monte_carlo)
        self.encode_edges = _mlp([edge_in, hidden_edges], input_dropout, self.monte_carlo)
        self.hops = nn.ModuleList(
            Hop(hidden_nodes, hidden_edges, heads, head_channels, dropout, self.monte_carlo, aggregation)
            for _ in range(hops)
        )
        sizes = [2 * hidden_nodes + 2 * hidden_edges, *decoder, 3]
        self.decode = _mlp(sizes, dropout, self.monte_carlo, last_activation=False)

    def forward(
        self, x: torch.Tensor, edge_index: torch.Tensor, edge_attr: torch.Tensor, pair_edges: torch.Tensor
    ) -> torch.Tensor:
        return self.decode(self.pair_states(x, edge_index, edge_attr, pair_edges))

    def pair_states(
        self, x: torch.Tensor, edge_index: torch.Tensor, edge_attr: torch.Tensor, pair_edges: torch.Tensor
    ) -> torch.Tensor:
        """The decoder's input ``(P, 2·hv + 2·he)`` of each pair, after the encoders and the hops."""
        v, e = self.encode_nodes(x), self.encode_edges(edge_attr)
        for hop in self.hops:
            v, e = hop(v, e, edge_index)
        forward, backward = pair_edges
        # index_select: a row gather several times faster than advanced indexing on a CPU
        vi, vj = v.index_select(0, edge_index[0, forward]), v.index_select(0, edge_index[1, forward])
        return pair_input(vi, vj, e.index_select(0, forward), e.index_select(0, backward))

    @property
    def dtype(self) -> torch.dtype:
        """The parameters' dtype, in which the forward runs."""
        return self.decode[0].weight.dtype

    def monte_carlo_probabilities(
        self,
        graph,
        passes: int = MC_PASSES,
        seed: int = 0,
        batch_rows: int = MC_BATCH_ROWS,
        sampled: str = "all",
    ) -> torch.Tensor:
        """Class probabilities ``(passes, P, 3)``, float32, from ``passes`` dropout samples of the ``sampled``
        layers (``SAMPLED``) run as batched forwards of at most ``batch_rows`` rows (copies × directed edges, or
        for the decoder alone copies × pairs; one forward where all passes fit), computed in the model's dtype
        (``model.bfloat16()`` is faster on CPUs with bfloat16 units)."""
        checked_sampled(sampled)
        e, p = graph.edge_index.shape[1], graph.pair_edges.shape[1]
        if p == 0:
            return torch.zeros((passes, 0, 3))
        with self.sampling():
            if sampled == "all":
                logits = [
                    self._monte_carlo_logits(graph, len(b), seed + int(b[0]))
                    for b in pass_batches(passes, e, batch_rows)
                ]
            else:
                states = self.pair_states(
                    graph.x.to(self.dtype), graph.edge_index, graph.edge_attr.to(self.dtype), graph.pair_edges
                )
                return self.sampled_probabilities(states, passes, seed, batch_rows=batch_rows)
        return pass_probabilities(torch.cat(logits).float(), passes)

    @contextmanager
    def sampling(self):
        """The frame of Monte-Carlo forwards: evaluation mode without gradients, and afterwards the passes
        stopped and the former training mode back (a model already evaluating is left as it is: switching every
        module's mode twice cost an online step 1.3 ms)."""
        was_training = self.training
        if was_training:
            self.eval()
        try:
            with torch.no_grad():
                yield
        finally:
            self.monte_carlo.stop()
            if was_training:
                self.train()

    def sampled_probabilities(
        self, states: torch.Tensor, passes: int, seed: int, kept: dict | None = None, batch_rows: int = MC_BATCH_ROWS
    ) -> torch.Tensor:
        """Probabilities ``(passes, P, 3)`` of decoder passes ``seed … seed + passes − 1`` over the pairs'
        ``states (P, F)`` (``pair_states``), in batches of at most ``batch_rows`` copies × pairs that share the
        first layer's unthinned product (``MCLinear.over_copies``). ``kept``: ``MonteCarlo.start``'s, holding (or
        to hold) the masks of all the passes."""
        first, out = self.decode[0], torch.empty((passes, len(states), 3))
        product = None if states.dtype == torch.bfloat16 else states @ first.weight.t()
        recording, drawn = kept is not None and not kept, {}
        for batch in pass_batches(passes, len(states), batch_rows):
            start, copies = int(batch[0]), len(batch)
            masks = None if kept is None else kept_passes(kept, start, copies)
            self.monte_carlo.start(copies, seed + start, masks)
            out[batch] = pass_probabilities(self.decode[1:](first.over_copies(states, product)).float(), copies)
            for layer, m in masks.items() if recording else ():
                drawn.setdefault(layer, []).append(m)
        if recording:
            kept.update({layer: torch.cat(m) for layer, m in drawn.items()})
        return out

    def _monte_carlo_logits(self, graph, copies: int, seed: int, kept: dict | None = None) -> torch.Tensor:
        """Logits ``(copies · P, 3)`` of passes ``seed, seed + 1, …`` from one forward over stacked copies of
        the graph (``kept``: ``MonteCarlo.start``'s)."""
        n, e = graph.num_nodes, graph.edge_index.shape[1]
        offsets = torch.arange(copies)
        edge_index = (graph.edge_index[:, None, :] + (offsets * n)[None, :, None]).reshape(2, -1)
        pair_edges = (graph.pair_edges[:, None, :] + (offsets * e)[None, :, None]).reshape(2, -1)
        self.monte_carlo.start(copies, seed, kept)
        return self(
            graph.x.to(self.dtype).repeat(copies, 1),
            edge_index,
            graph.edge_attr.to(self.dtype).repeat(copies, 1),
            pair_edges,
        )

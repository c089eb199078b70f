"""Sem-GAT's Monte-Carlo states kept across updates of the proximity graph: a step redoes only what a change reaches.

A pass drops the same units for every node and edge (``models.mc_dropout``), so its dropout masks do not depend on
the graph: recorded once, they let a forward run in pieces give the numbers of a whole one. Hop ``l`` renews the
state of node i when the state of i or of a neighbour changed at hop ``l − 1`` or an edge into i is new, gone or
has new features; so with ``D_1`` the changed lengths, their neighbours and the touched nodes, and ``D_l`` the
nodes within one hop of ``D_{l−1}``, only the pairs with an end in ``D_L`` get new probabilities. Node states of
every hop are kept (``(M, N, hv)`` each, or ``(1, N, hv)`` when only the decoder is sampled). The edges of those
pairs hold every edge that the renewed nodes read. Where the hops run once (only the decoder sampled), every hop's
edge states are kept too, in slots that a pair holds for as long as it lasts (so that carrying them to the next
graph moves no state), and hop ``l`` renews only the edges whose inputs changed: the new ones and those at a new
length for ``l = 1``, and those with an end in ``D_{l−1}`` after. With M sampled copies they would take M times the
memory (1.1 GB for a 5,000-plane map's two hops), so there they are recomputed along the renewed pairs.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from f3dsg.graph import PlaneGraph
from f3dsg.graph_update import GraphChange
from f3dsg.models.mc_dropout import MC_PASSES, kept_passes
from f3dsg.models.sem_gat import EDGE_BLOCK, SemGAT, pair_input, pass_batches, pass_probabilities


class SemGATStates:
    """The Monte-Carlo probabilities ``(M, P, 3)`` of a proximity graph that changes step by step, with the masks
    of passes ``seed … seed + M − 1`` over the ``sampled`` layers (``models.sem_gat.SAMPLED``): each step equals
    ``model.monte_carlo_probabilities(graph, M, seed, sampled=sampled)``."""

    def __init__(self, model: SemGAT, passes: int = MC_PASSES, seed: int = 0, sampled: str = "all") -> None:
        self.model, self.passes, self.seed, self.sampled = model, passes, seed, sampled
        self.masks: dict = {}
        self.nodes: list[torch.Tensor] = []
        self.edges: list[torch.Tensor] = []
        """Each hop's edge states ``(2S, he)`` by slot rows (kept only where the hops run once)."""
        self.edge_rows = np.zeros(0, dtype=np.int64)
        """Each directed edge's row in ``edges`` ``(2P,)``: a pair's two edges hold the two rows of one slot."""
        self.renewed = np.zeros(0, dtype=bool)
        """Which pairs ``(P,)`` the last update recomputed (the others' probabilities were carried as they were)."""
        self.probabilities = torch.zeros((0, passes, 3))
        """Pair-major ``(P, M, 3)``, so that carrying them to the next graph's pairs gathers whole rows."""
        self._record_masks()

    @property
    def copies(self) -> int:
        """Copies of the node and edge states: one per pass, or one for all when only the decoder is sampled."""
        return self.passes if self.sampled == "all" else 1

    def _record_masks(self) -> None:
        """Every sampled layer's masks, drawn in the order of a whole forward (on a graph of two planes)."""
        config = self.model.config
        graph = PlaneGraph(
            x=torch.ones(2, config["node_in"]),
            edge_index=torch.tensor([[0, 1], [1, 0]]),
            edge_attr=torch.zeros(2, config["edge_in"]),
            pair_edges=torch.tensor([[0], [1]]),
            num_nodes=2,
        )
        with self.model.sampling():
            if self.sampled == "all":
                self.model._monte_carlo_logits(graph, self.passes, self.seed, kept=self.masks)
            else:
                states = torch.zeros(1, 2 * config["hidden_nodes"] + 2 * config["hidden_edges"])
                self.model.sampled_probabilities(states, self.passes, self.seed, kept=self.masks)

    def update(self, change: GraphChange) -> torch.Tensor:
        """The probabilities ``(M, P, 3)`` of ``change.graph`` (a view of the pair-major ``probabilities``),
        recomputing the pairs that the change reaches."""
        graph, hops = change.graph, len(self.model.hops)
        n, p = graph.num_nodes, graph.pair_edges.shape[1]
        reached = self._reached(graph, change, hops)
        self.renewed = (reached[-1][graph.pair_index[0]] | reached[-1][graph.pair_index[1]]).numpy()
        pairs = torch.as_tensor(np.flatnonzero(self.renewed))
        # a new node, or a new pair or one with new features, is in the reach: what it carries here is redone below
        node_from = torch.as_tensor(np.maximum(change.node_from, 0))
        if self.nodes and len(self.nodes[0][0]):
            self.nodes = [states.index_select(1, node_from) for states in self.nodes]
        else:
            width = self.model.config["hidden_nodes"]
            self.nodes = [torch.zeros((self.copies, n, width), dtype=self.model.dtype) for _ in range(hops)]
        if self.probabilities.shape[0]:
            probabilities = self.probabilities.index_select(0, torch.as_tensor(np.maximum(change.pair_from, 0)))
        else:
            probabilities = torch.zeros((p, self.passes, 3))
        if self.copies == 1:
            self._carry_edges(change.edge_from)
        if len(pairs):
            probabilities[pairs] = self._recomputed(graph, change, reached, pairs).transpose(0, 1)
        self.probabilities = probabilities
        return probabilities.transpose(0, 1)

    def _carry_edges(self, edge_from: np.ndarray) -> None:
        """Each edge's slot row: a carried edge keeps its row, a new pair takes the two rows of a free slot (the
        state tensors grown where none is free)."""
        half, capacity = len(edge_from) // 2, len(self.edges[0]) // 2 if self.edges else 0
        rows, carried = np.full(len(edge_from), -1), edge_from >= 0
        rows[carried] = self.edge_rows[edge_from[carried]]
        used = np.zeros(capacity, dtype=bool)
        used[rows[carried] // 2] = True
        fresh, free = np.flatnonzero(~carried[:half]), np.flatnonzero(~used)
        extra = max(0, len(fresh) - len(free))
        slots = np.concatenate([free[: len(fresh)], capacity + np.arange(extra)])
        rows[fresh], rows[fresh + half] = 2 * slots, 2 * slots + 1
        if extra or not self.edges:  # an eighth more than needed, so that a few new pairs seldom grow them
            grown = 2 * (capacity + extra + (capacity + extra) // 8)
            width = self.model.config["hidden_edges"]
            if not self.edges:
                self.edges = [torch.zeros((0, width), dtype=self.model.dtype) for _ in self.model.hops]
            for hop, states in enumerate(self.edges):  # one hop's at a time: the old states go as the new come
                self.edges[hop] = torch.cat([states, states.new_zeros((grown - len(states), width))])
                del states
        self.edge_rows = rows

    @staticmethod
    def _reached(graph: PlaneGraph, change: GraphChange, hops: int) -> list[torch.Tensor]:
        """``D_1 … D_L``: per hop, the nodes ``(N,)`` whose state changes."""
        src, dst = graph.edge_index
        changed = torch.as_tensor(change.new_lengths)
        reached = changed.clone()
        reached[dst[changed[src]]] = True
        reached |= torch.as_tensor(change.touched)
        out = [reached]
        for _ in range(hops - 1):
            grown = out[-1].clone()
            grown[dst[out[-1][src]]] = True
            out.append(grown)
        return out

    def _recomputed(
        self, graph: PlaneGraph, change: GraphChange, reached: list[torch.Tensor], pairs: torch.Tensor
    ) -> torch.Tensor:
        """Probabilities ``(M, len(pairs), 3)`` of ``pairs``, renewing the node (and kept edge) states of
        ``reached`` on the way."""
        model, count = self.model, len(pairs)
        edges = torch.cat([graph.pair_edges[0, pairs], graph.pair_edges[1, pairs]])
        rows = [torch.nonzero(r).view(-1) for r in reached]
        edge_ends = graph.edge_index[:, edges]
        local, ends = torch.unique(torch.cat([edge_ends.reshape(-1), *rows]), return_inverse=True)
        slot_rows, renewed_edges = None, []
        if self.copies == 1:  # edge states kept (``_carry_edges``)
            slot_rows = torch.as_tensor(self.edge_rows).index_select(0, edges)
            fresh = torch.as_tensor(change.edge_from).index_select(0, edges) < 0
            changed = [fresh | torch.as_tensor(change.new_lengths)[edge_ends].any(dim=0)]
            for hop_reach in reached[:-1]:
                changed.append(changed[-1] | hop_reach[edge_ends].any(dim=0))
            renewed_edges = [torch.nonzero(c).view(-1) for c in changed]
        part = _Part(
            local,
            ends[: len(edges)],
            ends[len(edges) : 2 * len(edges)],
            graph.x[local].to(model.dtype),
            graph.edge_attr[edges].to(model.dtype),
            [torch.searchsorted(local, r) for r in rows],
            count,
            slot_rows,
            renewed_edges,
        )
        out = torch.empty((self.passes, count, 3))
        with model.sampling():
            if self.sampled == "all":
                for batch in pass_batches(self.passes, len(edges)):
                    start, copies = int(batch[0]), len(batch)
                    model.monte_carlo.start(copies, self.seed + start, kept_passes(self.masks, start, copies))
                    v, e = self._final_states(part, batch)
                    for block in _blocks(count):
                        logits = model.decode(_pair_input(v, e, part, block))
                        out[start : start + copies, block] = pass_probabilities(logits.float(), copies)
            else:
                v, e = self._final_states(part, torch.arange(1))
                for block in _blocks(count):
                    states = _pair_input(v, e, part, block)
                    out[:, block] = model.sampled_probabilities(states, self.passes, self.seed, self.masks)
        return out

    def _final_states(self, part: "_Part", copies_of: torch.Tensor) -> tuple[torch.Tensor, "_EdgeStates"]:
        """The last hop's states of the part's nodes ``(copies, local, hv)`` and edges for the state copies
        ``copies_of`` (the passes of a batch, or the one copy of unsampled hops); the node states of each hop's
        targets, and the kept edge states, are renewed on the way."""
        model, copies, width = self.model, len(copies_of), len(part.local)
        offsets = torch.arange(copies)[:, None]

        def stacked(rows: torch.Tensor, size: int) -> torch.Tensor:
            return (rows[None, :] + offsets * size).reshape(-1)

        v = model.encode_nodes(part.x.repeat(copies, 1))
        e = _EdgeStates(model.encode_edges(part.edge_attr.repeat(copies, 1)).view(copies, 2 * part.count, -1))
        for hop_number, (hop, states, targets) in enumerate(zip(model.hops, self.nodes, part.targets)):
            dropped = hop.drop_nodes(v)
            for target in targets.split(NODE_BLOCK):
                incoming = torch.nonzero(torch.isin(part.dst, target)).view(-1)
                rows = stacked(target, width)
                position = torch.searchsorted(target, part.dst[incoming])
                edge_index = torch.stack([stacked(part.src[incoming], width), stacked(position, len(target))])
                renewed = hop.new_nodes(
                    dropped, dropped.index_select(0, rows), v.index_select(0, rows), e.of(incoming), edge_index
                )
                states[copies_of[:, None], part.local[target][None, :]] = renewed.view(copies, len(target), -1)
            if part.slot_rows is None:
                every = e.states.reshape(-1, e.states.shape[2])
                every = hop.new_edges(v, every, stacked(part.src, width), stacked(part.dst, width))
                e = _EdgeStates(every.view(copies, 2 * part.count, -1))
            else:  # one copy: the kept states, the edges whose inputs changed renewed, a block at a time
                kept = self.edges[hop_number]
                for block in part.renewed_edges[hop_number].split(EDGE_BLOCK):
                    src, dst = part.src[block], part.dst[block]
                    kept[part.slot_rows[block]] = hop.new_edges(v, e.of(block), src, dst)
                e = _EdgeStates(kept[None], part.slot_rows)
            v = states.index_select(0, copies_of).index_select(1, part.local).reshape(-1, states.shape[2])
        return v.view(copies, width, -1), e


class _EdgeStates(NamedTuple):
    """A hop's states of the part's edges: ``states (copies, E, he)``, the part's edge k at row k, or at row
    ``rows[k]`` of the kept states (one copy)."""

    states: torch.Tensor
    rows: torch.Tensor | None = None

    def of(self, edges: torch.Tensor) -> torch.Tensor:
        """The states ``(copies · len(edges), he)`` of the part's ``edges``, copy-major."""
        at = edges if self.rows is None else self.rows.index_select(0, edges)
        return self.states.index_select(1, at).reshape(-1, self.states.shape[2])


NODE_BLOCK = 1_024
"""Nodes whose new states a hop computes at once (with their incoming edges, some 25 each at k = 25): a whole
5,000-plane map's attention over its 144,000 edges took some 150 MB of temporaries at once."""
PAIR_BLOCK = 16_384
"""Pairs decoded at once: the decoder's input of a whole 5,000-plane map (72,000 pairs, 320 wide, with the four
gathers it is built from) took 180 MB at once."""


def _blocks(count: int) -> list[torch.Tensor]:
    """The pair numbers ``0 … count − 1`` in runs of at most ``PAIR_BLOCK``."""
    return list(torch.arange(count).split(PAIR_BLOCK))


def _pair_input(v: torch.Tensor, e: _EdgeStates, part: "_Part", block: torch.Tensor) -> torch.Tensor:
    """The decoder's input ``(copies · len(block), F)`` of the part's pairs ``block``, copy-major, from the last
    hop's states (``SemGATStates._final_states``)."""
    hv = v.shape[2]
    return pair_input(
        v.index_select(1, part.src[block]).reshape(-1, hv),
        v.index_select(1, part.dst[block]).reshape(-1, hv),
        e.of(block),
        e.of(block + part.count),
    )


class _Part(NamedTuple):
    """The part of a graph that a step recomputes: the nodes it reads (``local``, graph rows), the forward and then
    the backward edges of its ``count`` pairs as rows of ``local`` (``src``, ``dst``), their inputs, and each
    hop's renewed nodes (``targets``, rows of ``local``); where edge states are kept, the edges' slot rows and per
    hop the edges whose states change (rows of ``src``)."""

    local: torch.Tensor
    src: torch.Tensor
    dst: torch.Tensor
    x: torch.Tensor
    edge_attr: torch.Tensor
    targets: list[torch.Tensor]
    count: int
    slot_rows: torch.Tensor | None
    renewed_edges: list[torch.Tensor]

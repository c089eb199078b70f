"""Met-GNN: the centroid of a room or a wall from its planes, with a Monte-Carlo dropout variance.

A star graph per concept, read out at the concept: a per-plane MLP ``f_n`` on
``[(p_j − m) / S, n_j, ℓ_j / S, …]`` (``PLANE_FEATURES``), mean pooling over the planes, and an MLP ``f_e``
to a 2-D offset, so ``ρ = m + S · f_e(mean_j f_n(·))`` where ``S`` is the length scale ``POSITION_SCALE``
and ``m`` the reference point: the area centroid of the convex hull of the planes' end points
(``reference="hull"``, ``f3dsg.convex_hull``), or the mean of the plane centroids (``"mean"``, weights
trained before the hull). From the hull the network learns a residual, so a model that has learned nothing
is as good as the best geometric rule (docs/method.md §7). Working relative to ``m`` makes the model
translation invariant. In the ``longest`` frame (``frame``) every set is first turned so that the normal of its
longest plane points along +x, and the offset turned back, so the model is rotation invariant by construction
(validation room RMSE 0.278 → 0.260 m on one schedule); weights of the ``map`` frame learned rotations from
randomly turned training sets. Activations are SiLU so
that ``ρ`` is smooth in the planes (the factors differentiate it). Dropout sits on the input of every linear
layer but the first (the output layer's too) — not on the raw geometry, where dropping the x coordinate of
every plane in a pass is not a thinned network but a different question — and stays on for M Monte-Carlo
passes run as one batched forward. ``variance_scale`` (fitted on the validation split) scales the MC variance
so that its 95 % ellipse holds 95 % of the true centroids.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn
from torch_geometric.nn import global_mean_pool

from f3dsg.convex_hull import hull_centroids
from f3dsg.errors import InvalidInputError
from f3dsg.models.mc_dropout import MC_PASSES, MCLinear, MonteCarlo

POSITION_SCALE = 5.0
"""Length scale S (m) of positions and plane lengths in the features and of the predicted offset."""
PLANE_FEATURES = ("ux", "uy", "nx", "ny", "length", "start_x", "start_y", "end_x", "end_y", "offset")
"""Per plane, with ``u = (p − m) / S``: ``u``, the normal, ``ℓ / S``, the segment's ends ``u ∓ ℓ/(2S) · t``
(``t = (−n_y, n_x)``) and the line's signed offset ``n · u`` — all functions of (centroid, normal,
length) that make corners and the room's extent one linear layer away."""
REFERENCES = ("hull", "mean")
FRAMES = ("longest", "map")


def frame_turns(normals: torch.Tensor, lengths: torch.Tensor, batch: torch.Tensor, sets: int) -> torch.Tensor:
    """The angle ``(B,)`` of the normal of each set's longest plane (its first such row on a tie): the turn from a
    set's own frame to the map's. Lengths are fixed extents in a factor, so the plane that sets the frame does not
    change while the optimiser moves the normals."""
    order = np.lexsort((-lengths.detach().numpy(), batch.numpy()))
    longest = torch.from_numpy(order[np.searchsorted(batch.numpy()[order], np.arange(sets))])
    return torch.atan2(normals[longest, 1], normals[longest, 0])


def turned(vectors: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
    """Vectors ``(K, 2)`` turned counter-clockwise by ``angles (K,)``."""
    cos, sin = torch.cos(angles).to(vectors.dtype), torch.sin(angles).to(vectors.dtype)
    return torch.stack([cos * vectors[:, 0] - sin * vectors[:, 1], sin * vectors[:, 0] + cos * vectors[:, 1]], 1)


def plane_features(
    centroids: torch.Tensor,
    normals: torch.Tensor,
    lengths: torch.Tensor,
    batch: torch.Tensor,
    sets: int,
    reference: torch.Tensor | None = None,
    turns: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Features ``(N, 10)`` of planes ``(N, 2)``, ``(N, 2)``, ``(N,)`` grouped by ``batch``, relative to each set's
    ``reference`` point ``(B, 2)`` (default: its mean centroid) and in each set's frame (``turns (B,)`` from the
    set's frame to the map's, ``frame_turns``; default: the map's), and that reference."""
    if reference is None:
        reference = global_mean_pool(centroids, batch, sets)
    u = (centroids - reference[batch]) / POSITION_SCALE
    if turns is not None:
        u, normals = turned(u, -turns[batch]), turned(normals, -turns[batch])
    half = 0.5 * lengths[:, None] / POSITION_SCALE * torch.stack([-normals[:, 1], normals[:, 0]], 1)
    offset = (normals * u).sum(1, keepdim=True)
    return torch.cat([u, normals, lengths[:, None] / POSITION_SCALE, u - half, u + half, offset], 1), reference


class MetGNN(nn.Module):
    """Offset of a concept's centroid from its reference point (``reference``: ``hull`` or ``mean``).

    Input: plane features ``x (N, 10)`` (``plane_features`` relative to the reference, in the set's ``frame``) and
    ``batch (N,)`` naming each plane's set. Output: offsets ``(B, 2)`` in units of ``POSITION_SCALE``, in the set's
    frame.
    """

    def __init__(
        self,
        plane_hidden: tuple[int, ...] = (64, 64),
        head_hidden: tuple[int, ...] = (128,),
        dropout: float = 0.1,
        reference: str = "hull",
        frame: str = "longest",
    ) -> None:
        super().__init__()
        if reference not in REFERENCES:
            raise ValueError(f"reference must be one of {', '.join(REFERENCES)}, got {reference!r}")
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {', '.join(FRAMES)}, got {frame!r}")
        self.reference, self.frame = reference, frame
        self.config = {
            "plane_hidden": list(plane_hidden),
            "head_hidden": list(head_hidden),
            "dropout": dropout,
            "reference": reference,
            "frame": frame,
        }
        self.monte_carlo = MonteCarlo()
        self.f_n = self._mlp([len(PLANE_FEATURES), *plane_hidden], dropout, first_dropout=False, last_activation=True)
        self.f_e = self._mlp([plane_hidden[-1], *head_hidden, 2], dropout, first_dropout=True, last_activation=False)
        self.register_buffer("variance_scale", torch.tensor(1.0, dtype=torch.float64))

    def _mlp(self, sizes: list[int], dropout: float, first_dropout: bool, last_activation: bool) -> nn.Sequential:
        layers: list[nn.Module] = []
        for k in range(len(sizes) - 1):
            if k > 0 or first_dropout:
                layers.append(MCLinear(sizes[k], sizes[k + 1], dropout, self.monte_carlo))
            else:
                layers.append(nn.Linear(sizes[k], sizes[k + 1]))
            if k < len(sizes) - 2 or last_activation:
                layers.append(nn.SiLU())
        return nn.Sequential(*layers)

    def forward(self, x: torch.Tensor, batch: torch.Tensor, sets: int) -> torch.Tensor:
        return self.f_e(global_mean_pool(self.f_n(x), batch, sets))

    def references(self, centroids, normals, lengths, batch, sets: int) -> torch.Tensor | None:
        """Each set's reference point ``(B, 2)`` of plane tensors as ``plane_features`` takes them, or None for
        the mean (which ``plane_features`` takes itself)."""
        if self.reference == "mean":
            return None
        arrays = (t.detach().double().numpy() for t in (centroids, normals, lengths))
        return torch.from_numpy(hull_centroids(*arrays, batch.numpy(), sets)).to(centroids.dtype)

    def turns(self, normals, lengths, batch, sets: int) -> torch.Tensor | None:
        """Each set's turn ``(B,)`` from its frame to the map's (``frame_turns``), or None in the map frame."""
        return frame_turns(normals, lengths, batch, sets) if self.frame == "longest" else None

    def linear_layers(self) -> tuple[list[nn.Linear], list[nn.Linear]]:
        """The linear layers of ``f_n`` and of ``f_e`` in order (every hidden one is followed by SiLU)."""
        return ([m for m in self.f_n if isinstance(m, nn.Linear)], [m for m in self.f_e if isinstance(m, nn.Linear)])

    @torch.no_grad()
    def predict(
        self, centroids, normals, lengths, batch, sets: int, passes: int = MC_PASSES, seed: int = 0
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean centroid ``ρ (B, 2)`` (m) and calibrated per-axis variance ``σ² (B, 2)`` (m²) over M passes.

        One batched forward over M copies of every set; pass ``m`` uses the dropout masks seeded ``seed + m``.
        The features are made in float64 (each set centred on its mean) and only then cast to the model's
        float32, so a map far from its origin gives the same centroids and variances as one near it.
        """
        if passes < 2:
            raise InvalidInputError(f"a Monte-Carlo variance needs at least 2 passes, got {passes}")
        centroids, normals, lengths = (torch.as_tensor(a, dtype=torch.float64) for a in (centroids, normals, lengths))
        batch = torch.as_tensor(batch, dtype=torch.long)
        reference = self.references(centroids, normals, lengths, batch, sets)
        turns = self.turns(normals, lengths, batch, sets)
        x, reference = plane_features(centroids, normals, lengths, batch, sets, reference, turns)
        x = x.float()
        copies = torch.arange(passes).repeat_interleave(len(batch)) * sets
        self.monte_carlo.start(passes, seed)
        try:
            offsets = self(x.repeat(passes, 1), batch.repeat(passes) + copies, passes * sets).double()
        finally:
            self.monte_carlo.stop()
        if turns is not None:
            offsets = turned(offsets, turns.repeat(passes))
        samples = reference + POSITION_SCALE * offsets.view(passes, sets, 2)
        return samples.mean(0), self.variance_scale * samples.var(0, unbiased=True)

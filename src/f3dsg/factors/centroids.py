"""A concept's centroid as a function of its planes, with exact Jacobians, fast enough to linearise often.

``ρ = m + S·g(x)``: m is the mean of the plane centroids, g the Met-GNN without dropout (the usual
deterministic stand-in for the MC mean, differentiable and repeatable) on the plane features x, and
S its length scale. With no network, g = 0 and ρ is the mean of the plane centroids: the classic
factor's centroid (the paper's Ours-CF). The network runs in float64 NumPy with a hand-written
reverse pass: a torch forward and autograd would cost milliseconds per linearisation, this costs tens
of microseconds. The features are those of ``models.met_gnn.plane_features`` (a test keeps the two equal).
"""

from __future__ import annotations

import numpy as np
from scipy.special import expit

from f3dsg.models.met_gnn import PLANE_FEATURES, POSITION_SCALE, MetGNN

ROTATE_LEFT = np.array([[0.0, -1.0], [1.0, 0.0]])
"""The tangent t = (−n_y, n_x) of a normal n, as a matrix."""


class CentroidFunction:
    """``ρ, ∂ρ/∂p_k, ∂ρ/∂n_k`` of planes given as centroids ``(N, 2)``, normals ``(N, 2)`` and lengths ``(N,)``."""

    def __init__(self, model: MetGNN | None = None) -> None:
        self.learned = model is not None
        if model is not None:
            if model.f_n[0].in_features != len(PLANE_FEATURES):
                raise ValueError(f"Met-GNN takes {model.f_n[0].in_features} features, the factor computes {len(PLANE_FEATURES)}")
            plane, head = model.linear_layers()
            self.plane_layers = [(m.weight.detach().double().numpy().T.copy(), m.bias.detach().double().numpy()) for m in plane]
            self.head_layers = [(m.weight.detach().double().numpy().T.copy(), m.bias.detach().double().numpy()) for m in head]

    def __call__(self, centroids: np.ndarray, normals: np.ndarray, lengths: np.ndarray, jacobians: bool = True):
        """Centroid ``(2,)`` and its Jacobians ``(N, 2, 2)`` with respect to each plane's centroid and normal
        (None without ``jacobians``: an optimiser's trial steps need the error only)."""
        count = len(centroids)
        mean = centroids.sum(0) / count
        if not jacobians:
            return (self._network(self._features(centroids - mean, normals, lengths))[0] * POSITION_SCALE + mean
                    if self.learned else mean), None, None
        if not self.learned:
            return mean, np.broadcast_to(np.eye(2) / count, (count, 2, 2)), np.zeros((count, 2, 2))
        x = self._features(centroids - mean, normals, lengths)
        u, half_length = x[:, 0:2], (0.5 / POSITION_SCALE) * lengths
        offset, d_x = self._network(x, jacobians=True)
        # chain rule through the features, in PLANE_FEATURES order
        d_u = d_x[:, :, 0:2] + d_x[:, :, 5:7] + d_x[:, :, 7:9] + d_x[:, :, 9:10] * normals[:, None, :]
        d_ends = (d_x[:, :, 7:9] - d_x[:, :, 5:7]) @ ROTATE_LEFT
        d_n = d_x[:, :, 2:4] + half_length[:, None, None] * d_ends + d_x[:, :, 9:10] * u[:, None, :]
        d_centroids = d_u - (d_u.sum(0) - np.eye(2)) / count  # ∂m/∂p_k = I/N, and u = (p − m)/S
        return mean + POSITION_SCALE * offset, d_centroids, POSITION_SCALE * d_n

    @staticmethod
    def _features(relative: np.ndarray, normals: np.ndarray, lengths: np.ndarray) -> np.ndarray:
        """``models.met_gnn.plane_features`` of planes given relative to their mean centroid."""
        u = relative / POSITION_SCALE
        half = ((0.5 / POSITION_SCALE) * lengths)[:, None] * (normals @ ROTATE_LEFT.T)
        x = np.empty((len(u), len(PLANE_FEATURES)))
        x[:, 0:2], x[:, 2:4], x[:, 4] = u, normals, lengths / POSITION_SCALE
        x[:, 5:7], x[:, 7:9], x[:, 9] = u - half, u + half, (normals * u).sum(1)
        return x

    def _network(self, x: np.ndarray, jacobians: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """g(x) ``(2,)`` and, with ``jacobians``, ``∂g/∂x_j (N, 2, F)`` from a reverse pass for the two outputs."""
        count = len(x)
        slopes, h = [], x
        for weight, bias in self.plane_layers:
            h, slope = _silu(h @ weight + bias)
            slopes.append(slope)
        head_slopes, g = [], h.sum(0) / count
        for weight, bias in self.head_layers[:-1]:
            g, slope = _silu(g @ weight + bias)
            head_slopes.append(slope)
        weight, bias = self.head_layers[-1]
        out = g @ weight + bias
        if not jacobians:
            return out, None
        grad = weight.T
        for (weight, _), slope in zip(reversed(self.head_layers[:-1]), reversed(head_slopes)):
            grad = (grad * slope) @ weight.T
        grad = grad[None] / count  # the mean pools every plane alike; broadcasting spreads it over the planes
        for (weight, _), slope in zip(reversed(self.plane_layers), reversed(slopes)):
            grad = ((grad * slope[:, None, :]).reshape(2 * count, -1) @ weight.T).reshape(count, 2, -1)
        return out, grad


def _silu(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SiLU ``h = a·s(a)`` and its slope ``s + h·(1 − s)``, s the logistic function."""
    s = expit(a)
    h = a * s
    return h, s + h - h * s

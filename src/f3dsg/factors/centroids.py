"""A concept's centroid as a function of its planes, with exact Jacobians, fast enough to linearise often.

``ρ = m + S·R(θ)·g(x)``: m is the Met-GNN's reference point (the convex hull's area centroid,
``f3dsg.convex_hull``, or for older weights the mean of the plane centroids), g the Met-GNN without dropout
(the usual deterministic stand-in for the MC mean, differentiable and repeatable) on the plane features x
relative to m and turned by −θ into the set's frame, θ the angle of its longest plane's normal (0 for weights of
the map's frame), and S its length scale. With no network, g = 0 and ρ is the mean of the plane centroids: the
classic factor's centroid (the paper's Ours-CF). The learned function is one compiled kernel (numba, float64):
the hull and its Jacobians, the frame, the features, the forward pass, a reverse pass for the two outputs and the
chain rule back to every plane's centroid and normal (θ moves with its plane's normal, which so carries ∂ρ/∂θ).
NumPy costs about 70 µs for this on 8 planes (some 90 calls on tiny arrays), torch with autograd milliseconds,
the kernel about 20 µs. Its features are those of ``models.met_gnn.plane_features`` and its layers those of the
Met-GNN (tests keep them equal).
"""

from __future__ import annotations

import numba
import numpy as np

from f3dsg.convex_hull import hull_centroid
from f3dsg.errors import InvalidInputError
from f3dsg.models.met_gnn import PLANE_FEATURES, POSITION_SCALE, MetGNN


class CentroidFunction:
    """``ρ, ∂ρ/∂p_k, ∂ρ/∂n_k`` of planes given as centroids ``(N, 2)``, normals ``(N, 2)`` and lengths ``(N,)``."""

    def __init__(self, model: MetGNN | None = None) -> None:
        self.learned = model is not None
        if model is not None:
            if model.f_n[0].in_features != len(PLANE_FEATURES):
                raise InvalidInputError(
                    f"Met-GNN takes {model.f_n[0].in_features} features, the factor computes {len(PLANE_FEATURES)}"
                )
            self.hull = model.reference == "hull"
            self.longest_frame = model.frame == "longest"
            plane, head = model.linear_layers()
            as_array = lambda t: np.ascontiguousarray(t.detach().double().numpy())  # noqa: E731
            self.layers = (
                tuple(as_array(m.weight.T) for m in plane),
                tuple(as_array(m.bias) for m in plane),
                tuple(as_array(m.weight.T) for m in head),
                tuple(as_array(m.bias) for m in head),
            )

    def __call__(self, centroids: np.ndarray, normals: np.ndarray, lengths: np.ndarray, jacobians: bool = True):
        """Centroid ``(2,)`` and its Jacobians ``(N, 2, 2)`` with respect to each plane's centroid and normal
        (None without ``jacobians``: an optimiser's trial steps need the error only)."""
        if self.learned:
            lengths = np.ascontiguousarray(lengths, dtype=float)
            rho, d_centroids, d_normals = _learned_centroid(
                np.ascontiguousarray(centroids, dtype=float),
                np.ascontiguousarray(normals, dtype=float),
                lengths,
                *self.layers,
                self.hull,
                int(np.argmax(lengths)) if self.longest_frame else -1,
                jacobians,
            )
            return (rho, d_centroids, d_normals) if jacobians else (rho, None, None)
        count = len(centroids)
        mean = centroids.sum(0) / count
        if not jacobians:
            return mean, None, None
        return mean, np.broadcast_to(np.eye(2) / count, (count, 2, 2)), np.zeros((count, 2, 2))


@numba.njit(cache=True)
def _silu(a):
    """SiLU ``h = a·s(a)`` and its slope ``s + h·(1 − s)``, s the logistic function."""
    s = 1.0 / (1.0 + np.exp(-a))
    h = a * s
    return h, s + h - h * s


@numba.njit(cache=True)
def _turned(x, y, cos, sin):
    """The vector ``(x, y)`` turned by the angle whose cosine and sine are ``cos`` and ``sin``."""
    return cos * x - sin * y, sin * x + cos * y


@numba.njit(cache=True)
def _to_map_frame(jacobian, cos, sin, out):
    """``out = R(θ)·jacobian·R(−θ)`` for 2 × 2 matrices: a Jacobian in the set's frame, in the map's."""
    left = np.empty((2, 2))
    for c in range(2):
        left[0, c], left[1, c] = _turned(jacobian[0, c], jacobian[1, c], cos, sin)
    for r in range(2):
        out[r, 0], out[r, 1] = _turned(left[r, 0], left[r, 1], cos, sin)


@numba.njit(cache=True)
def _learned_centroid(
    centroids, normals, lengths, plane_weights, plane_biases, head_weights, head_biases, hull, frame_plane, jacobians
):
    """``frame_plane``: the row whose normal sets the set's frame, −1 for the map's frame."""
    count = centroids.shape[0]
    scale = POSITION_SCALE
    if hull:
        reference, reference_d_centroids, reference_d_normals = hull_centroid(centroids, normals, lengths)
    else:
        reference = np.zeros(2)
        for j in range(count):
            reference += centroids[j]
        reference /= count
        reference_d_centroids = np.zeros((count, 2, 2))
        reference_d_normals = np.zeros((count, 2, 2))
        for j in range(count):
            reference_d_centroids[j, 0, 0] = reference_d_centroids[j, 1, 1] = 1.0 / count
    # the set's frame: u and n turned by −θ, Q = R(−θ)
    cos, sin = 1.0, 0.0
    if frame_plane >= 0:
        theta = np.arctan2(normals[frame_plane, 1], normals[frame_plane, 0])
        cos, sin = np.cos(theta), np.sin(theta)
    u = np.empty((count, 2))
    frame_normals = np.empty((count, 2))
    for j in range(count):
        dx, dy = (centroids[j, 0] - reference[0]) / scale, (centroids[j, 1] - reference[1]) / scale
        u[j, 0], u[j, 1] = _turned(dx, dy, cos, -sin)
        frame_normals[j, 0], frame_normals[j, 1] = _turned(normals[j, 0], normals[j, 1], cos, -sin)
    # features in PLANE_FEATURES order: u, n, ℓ/S, the segment's ends u ∓ ℓ/(2S)·t with t = (−n_y, n_x), n·u
    half = 0.5 * lengths / scale
    x = np.empty((count, 10))
    for j in range(count):
        nx, ny = frame_normals[j, 0], frame_normals[j, 1]
        x[j, 0], x[j, 1], x[j, 2], x[j, 3], x[j, 4] = u[j, 0], u[j, 1], nx, ny, lengths[j] / scale
        x[j, 5], x[j, 6] = u[j, 0] + half[j] * ny, u[j, 1] - half[j] * nx
        x[j, 7], x[j, 8] = u[j, 0] - half[j] * ny, u[j, 1] + half[j] * nx
        x[j, 9] = nx * u[j, 0] + ny * u[j, 1]
    plane_slopes = []
    h = x
    for k in range(len(plane_weights)):
        h, slope = _silu(h @ plane_weights[k] + plane_biases[k])
        plane_slopes.append(slope)
    pooled = h.sum(axis=0) / count
    head_slopes = []
    last = len(head_weights) - 1
    for k in range(last):
        pooled, slope = _silu(pooled @ head_weights[k] + head_biases[k])
        head_slopes.append(slope)
    offset = pooled @ head_weights[last] + head_biases[last]
    turned_x, turned_y = _turned(offset[0], offset[1], cos, sin)
    rho = reference.copy()
    rho[0] += scale * turned_x
    rho[1] += scale * turned_y
    d_centroids = np.zeros((count, 2, 2))
    d_normals = np.zeros((count, 2, 2))
    if not jacobians:
        return rho, d_centroids, d_normals
    # reverse pass for the two outputs, down to the pooled features, then through each plane
    grad = np.ascontiguousarray(head_weights[last].T)
    for k in range(last - 1, -1, -1):
        grad = (grad * head_slopes[k]) @ head_weights[k].T
    grad /= count
    # ∂(S·R(θ)·g)/∂θ: the output turned (S·J·R(θ)·g, J the quarter turn), and every u', n' turned by −θ
    d_theta = np.empty(2)
    d_theta[0], d_theta[1] = -scale * turned_y, scale * turned_x
    frame_d_theta = np.zeros(2)  # in the set's frame, before R(θ)
    total_d_u = np.zeros((2, 2))
    for j in range(count):
        d_x = grad
        for k in range(len(plane_weights) - 1, -1, -1):
            d_x = (d_x * plane_slopes[k][j]) @ plane_weights[k].T
        # chain rule from the features to u'_j and n'_j in the set's frame, holding the reference m and θ
        d_u = np.empty((2, 2))
        d_n = np.empty((2, 2))
        for r in range(2):
            d_start_x, d_start_y, d_end_x, d_end_y = d_x[r, 5], d_x[r, 6], d_x[r, 7], d_x[r, 8]
            d_u[r, 0] = d_x[r, 0] + d_start_x + d_end_x + d_x[r, 9] * frame_normals[j, 0]
            d_u[r, 1] = d_x[r, 1] + d_start_y + d_end_y + d_x[r, 9] * frame_normals[j, 1]
            d_n[r, 0] = scale * (d_x[r, 2] + half[j] * (d_end_y - d_start_y) + d_x[r, 9] * u[j, 0])
            d_n[r, 1] = scale * (d_x[r, 3] - half[j] * (d_end_x - d_start_x) + d_x[r, 9] * u[j, 1])
            # u' and n' turn by −J·u' and −J·n' as θ grows: −J·(a, b) = (b, −a)
            frame_d_theta[r] += scale * (d_u[r, 0] * u[j, 1] - d_u[r, 1] * u[j, 0])
            frame_d_theta[r] += d_n[r, 0] * frame_normals[j, 1] - d_n[r, 1] * frame_normals[j, 0]
        _to_map_frame(d_u, cos, sin, d_centroids[j])
        _to_map_frame(d_n, cos, sin, d_normals[j])
        total_d_u += d_centroids[j]
    # ρ = m + S·R(θ)·g(R(−θ)(p − m)/S, R(−θ)n): ∂ρ/∂m = I − Σ_j ∂ρ/∂p_j, through m's own Jacobians
    through_reference = np.eye(2) - total_d_u
    for j in range(count):
        d_centroids[j] += through_reference @ reference_d_centroids[j]
        d_normals[j] += through_reference @ reference_d_normals[j]
    if frame_plane >= 0:
        map_d_theta = _turned(frame_d_theta[0], frame_d_theta[1], cos, sin)
        d_theta[0] += map_d_theta[0]
        d_theta[1] += map_d_theta[1]
        nx, ny = normals[frame_plane, 0], normals[frame_plane, 1]
        squared = nx * nx + ny * ny  # θ = atan2(n_y, n_x): ∂θ/∂n = (−n_y, n_x)/|n|²
        for r in range(2):
            d_normals[frame_plane, r, 0] += d_theta[r] * -ny / squared
            d_normals[frame_plane, r, 1] += d_theta[r] * nx / squared
    return rho, d_centroids, d_normals

"""The convex hull's area centroid of plane end points: shapely's value, exact Jacobians, the degenerate hull."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from f3dsg.convex_hull import hull_centroid
from f3dsg.geometry import segment_endpoints


def _planes(rng, count):
    angles = rng.uniform(0, 2 * np.pi, count)
    return rng.normal(0, 3, (count, 2)), np.stack([np.cos(angles), np.sin(angles)], 1), rng.uniform(0.1, 4, count)


@pytest.mark.parametrize("count", [1, 2, 3, 5, 11])
def test_the_hull_centroid_is_shapelys_and_its_jacobians_are_exact(count):
    rng = np.random.default_rng(count)
    for _ in range(20):
        centroids, normals, lengths = _planes(rng, count)
        centre, d_centroids, d_normals = hull_centroid(centroids, normals, lengths)
        hull = shapely.convex_hull(shapely.multipoints(segment_endpoints(centroids, normals, lengths).reshape(-1, 2)))
        np.testing.assert_allclose(centre, shapely.get_coordinates(shapely.centroid(hull))[0], atol=1e-9)
        step = 1e-6
        for j in range(count):
            for axis in range(2):
                for values, analytic in ((centroids, d_centroids), (normals, d_normals)):
                    moved = [values.copy(), values.copy()]
                    moved[0][j, axis] += step
                    moved[1][j, axis] -= step
                    ends = [
                        hull_centroid(m, normals, lengths)[0]
                        if values is centroids
                        else hull_centroid(centroids, m, lengths)[0]
                        for m in moved
                    ]
                    np.testing.assert_allclose((ends[0] - ends[1]) / (2 * step), analytic[j][:, axis], atol=1e-6)


def test_collinear_planes_have_the_middle_of_their_extreme_ends():
    normals = np.tile([0.0, 1.0], (3, 1))
    centroids = np.array([[0.0, 2.0], [3.0, 2.0], [7.0, 2.0]])
    centre, d_centroids, _ = hull_centroid(centroids, normals, np.array([2.0, 1.0, 2.0]))
    np.testing.assert_allclose(centre, [3.5, 2.0])  # ends at x = -1 and x = 8
    np.testing.assert_allclose(d_centroids.sum(0), np.eye(2))  # the centre moves with the planes

"""Concept factors in GTSAM: exact Jacobians, a real optimisation, covariances and bad input."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.utils.numerical_derivative import numericalDerivative11

from f3dsg.concepts.covariance import CLASSIC_VARIANCE, factor_covariance
from f3dsg.concepts.location import Location
from f3dsg.errors import InvalidInputError
from f3dsg.factors import (
    CentroidFunction,
    PlaneExtents,
    centroid_factor,
    concept_factors,
    plane_key,
    plane_variable,
    project_extents,
    room_key,
)
from f3dsg.floorplan import derive_scene, generate_floorplan
from f3dsg.floorplan.ground_truth import room_shape
from f3dsg.models.loading import load_met_gnn
from f3dsg.scene import Concept, ConceptGraph, Plane, Scene

ROOM = room_key(0)


@pytest.fixture(scope="module")
def models():
    """The shipped Met-GNNs (their reference is the hull), an untrained one on the mean of the planes in the map's
    frame, as weights from before the hull and the frame were, and an untrained one on the hull in the longest
    plane's frame."""
    import torch

    from f3dsg.models.met_gnn import MetGNN

    torch.manual_seed(0)
    return {
        "room": load_met_gnn("room"),
        "wall": load_met_gnn("wall"),
        "mean-reference": MetGNN(reference="mean", frame="map"),
        "longest-frame": MetGNN(),
    }


@pytest.fixture(scope="module")
def functions(models):
    return {name: CentroidFunction(model.eval()) for name, model in models.items()} | {"classic": CentroidFunction()}


def test_the_shipped_met_gnns_learn_their_offset_from_the_hull(models):
    assert models["room"].reference == models["wall"].reference == "hull"


def _random_room(rng, count, tilt=0.02):
    """Planes around an irregular room, their (perturbed) estimates, and their observed extents."""
    angles = np.sort(rng.uniform(0, 2 * np.pi, count))
    normals = -np.stack([np.cos(angles), np.sin(angles), rng.normal(0, tilt, count)], 1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    centroids = np.concatenate(
        [
            np.stack([4 * np.cos(angles), 3 * np.sin(angles)], 1) + rng.normal(0, 0.3, (count, 2)),
            np.full((count, 1), 1.2),
        ],
        1,
    )
    extents = PlaneExtents(centroids + rng.normal(0, 0.1, (count, 3)), rng.uniform(0.5, 5, count))
    estimates = [
        gtsam.OrientedPlane3(gtsam.Unit3(n), -float(n @ c) + rng.normal(0, 0.05)) for n, c in zip(normals, centroids)
    ]
    return estimates, extents


def _values(room, planes):
    values = gtsam.Values()
    values.insert(ROOM, np.asarray(room, dtype=float))
    for k, plane in enumerate(planes):
        values.insert(plane_key(k), plane)
    return values


def _max_relative_jacobian_error(factor, values, planes):
    """Analytic Jacobians (from ``linearize`` with a unit noise model) against central differences."""
    jacobian, _ = factor.linearize(values).jacobian()
    worst = np.linalg.norm(
        jacobian[:, :2]
        - numericalDerivative11(lambda r: factor.unwhitenedError(_values(r, planes)), values.atPoint2(ROOM), 1e-6)
    ) / np.sqrt(2)
    for k, plane in enumerate(planes):

        def error(p, k=k):
            moved = gtsam.Values(values)
            moved.update(plane_key(k), p)
            return factor.unwhitenedError(moved)

        numeric = numericalDerivative11(error, plane, 1e-6)  # the hull bends the error sharply: 1e-5 leaves 3e-6
        analytic = jacobian[:, 2 + 3 * k : 5 + 3 * k]
        worst = max(worst, np.linalg.norm(analytic - numeric) / np.linalg.norm(numeric))
    return worst


@pytest.mark.parametrize("count", [3, 4, 5, 6, 7, 8])
@pytest.mark.parametrize("which", ["room", "classic", "mean-reference", "longest-frame"])
def test_room_factor_jacobians_match_numerical_derivatives(functions, count, which):
    rng = np.random.default_rng(count)
    planes, extents = _random_room(rng, count)
    keys = [plane_key(k) for k in range(count)]
    factor = centroid_factor(ROOM, keys, extents, functions[which], np.eye(2))
    assert _max_relative_jacobian_error(factor, _values([0.4, -0.3], planes), planes) <= 1e-6


def test_tilted_planes_keep_their_footprint_in_the_factor(functions):
    """The Met-GNN reads a plane's horizontal unit normal, as the detector does (``Scene.arrays``): at the
    plane variables of tilted planes the factor's centroid is f of the detector's arrays, and the Jacobians
    of the renormalisation match central differences."""
    rng = np.random.default_rng(4)
    angles, tilts = np.sort(rng.uniform(0, 2 * np.pi, 6)), rng.uniform(-0.2, 0.2, 6)
    planes = [
        Plane(
            k,
            (4 * np.cos(a), 3 * np.sin(a), 1.2),
            (-np.cos(a) * np.cos(t), -np.sin(a) * np.cos(t), np.sin(t)),
            rng.uniform(1, 4),
        )
        for k, (a, t) in enumerate(zip(angles, tilts))
    ]
    arrays = Scene(planes).arrays()
    detected, _, _ = functions["room"](arrays["centroids"][:, :2], arrays["normals"], arrays["lengths"], False)
    keys = [plane_key(k) for k in range(len(planes))]
    factor = centroid_factor(ROOM, keys, PlaneExtents.of(planes), functions["room"], np.eye(2))
    np.testing.assert_allclose(
        factor.unwhitenedError(_values(detected, [plane_variable(p) for p in planes])), 0.0, atol=1e-12
    )
    estimates, extents = _random_room(rng, 6, tilt=0.2)
    factor = centroid_factor(ROOM, keys, extents, functions["room"], np.eye(2))
    assert _max_relative_jacobian_error(factor, _values([0.4, -0.3], estimates), estimates) <= 1e-6


def test_wall_factor_jacobians_match_numerical_derivatives(functions):
    rng = np.random.default_rng(7)
    for _ in range(5):
        angle = rng.uniform(0, 2 * np.pi)
        n = np.array([np.cos(angle), np.sin(angle), 0.0])
        t = np.array([-n[1], n[0], 0.0])
        base = np.array([*rng.uniform(-5, 5, 2), 1.0])
        thickness = rng.uniform(0.08, 0.3)
        extents = PlaneExtents(
            np.stack([base + rng.uniform(-1, 1) * t, base - thickness * n + rng.uniform(-1, 1) * t]),
            rng.uniform(1, 6, 2),
        )
        planes = [
            gtsam.OrientedPlane3(gtsam.Unit3(v), -float(v @ c) + rng.normal(0, 0.02))
            for v, c in zip([-n + rng.normal(0, 0.02, 3), n + rng.normal(0, 0.02, 3)], extents.centroids)
        ]
        factor = centroid_factor(ROOM, [plane_key(0), plane_key(1)], extents, functions["wall"], np.eye(2))
        assert _max_relative_jacobian_error(factor, _values(base[:2], planes), planes) <= 1e-6


@pytest.mark.parametrize("kind", ["room", "wall", "mean-reference", "longest-frame"])
def test_the_factor_centroid_is_the_met_gnn_without_dropout(models, functions, kind):
    import torch

    from f3dsg.models.met_gnn import POSITION_SCALE, plane_features, turned

    model = models[kind]
    rng = np.random.default_rng(3)
    for count in (2, 3, 8):
        c, n, length = rng.normal(0, 3, (count, 2)), rng.normal(size=(count, 2)), rng.uniform(0.5, 6, count)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        batch = torch.zeros(count, dtype=torch.long)
        planes = [torch.tensor(a, dtype=torch.float32) for a in (c, n, length)]
        turns = model.turns(planes[1], planes[2], batch, 1)
        x, reference = plane_features(*planes, batch, 1, model.references(*planes, batch, 1), turns)
        with torch.no_grad():
            offset = model(x, batch, 1)
            expected = (reference + POSITION_SCALE * (offset if turns is None else turned(offset, turns)))[0].numpy()
        rho, d_centroids, d_normals = functions[kind](c, n, length)
        np.testing.assert_allclose(rho, expected, atol=1e-5)
        alone, none_c, none_n = functions[kind](c, n, length, jacobians=False)
        np.testing.assert_array_equal(alone, rho)
        assert none_c is None and none_n is None and d_centroids.shape == d_normals.shape == (count, 2, 2)


def test_the_projection_of_a_centroid_onto_a_known_plane():
    """Worked by hand: the plane x = 2 (normal +x) takes the observed centroid (5, 3, 1) to (2, 3); the plane
    x + y = 2 (normal (1, 1)/√2) takes (2, 2, 1) to (1, 1), with the offset n·c + d = √2 between them."""
    planes = [
        gtsam.OrientedPlane3(1.0, 0.0, 0.0, -2.0),
        gtsam.OrientedPlane3(*(np.array([1.0, 1.0, 0.0]) / np.sqrt(2)), -np.sqrt(2)),
    ]
    extents = PlaneExtents(np.array([[5.0, 3.0, 1.0], [2.0, 2.0, 1.0]]), np.array([4.0, 4.0]))
    projection = project_extents(planes, extents)
    np.testing.assert_allclose(projection.centroids, [[2.0, 3.0], [1.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(projection.offsets, [3.0, np.sqrt(2)], atol=1e-12)
    np.testing.assert_allclose(projection.normals, [[1.0, 0.0], [np.sqrt(0.5), np.sqrt(0.5)]], atol=1e-12)


def test_projected_centroids_lie_on_the_current_plane_estimate():
    rng = np.random.default_rng(0)
    planes, extents = _random_room(rng, 5)
    projection = project_extents(planes, extents)
    for plane, observed, c, n in zip(planes, extents.centroids, projection.centroids, projection.normals):
        unit, d = plane.planeCoefficients()[:3], plane.planeCoefficients()[3]
        projected = observed - (unit @ observed + d) * unit
        assert abs(unit @ projected + d) < 1e-12
        np.testing.assert_allclose(c, projected[:2])
        np.testing.assert_allclose(n, unit[:2] / np.linalg.norm(unit[:2]))


@pytest.mark.parametrize("scale", [1 - 9e-4, 1 + 9e-4])
def test_a_plane_variable_passes_through_its_centroid(scale):
    """Scenes accept normals within 1e-3 of unit length: 100 m out, d from the raw normal would miss by 9 cm."""
    centroid = np.array([-60.0, 80.0, 1.3])
    for unit in (np.array([0.6, -0.8, 0.0]), np.array([0.59, -0.79, 0.18]) / np.linalg.norm([0.59, -0.79, 0.18])):
        coefficients = plane_variable(Plane(0, tuple(centroid), tuple(scale * unit), 2.0)).planeCoefficients()
        np.testing.assert_allclose(coefficients[:3], unit)
        assert abs(coefficients[:3] @ centroid + coefficients[3]) < 1e-6


def _l_shaped_room():
    scene = derive_scene(generate_floorplan("l-shaped", seed=5))
    room = next(r for r in scene.ground_truth.rooms if room_shape(r.polygon) == "l-shaped")
    return scene, room


@pytest.mark.parametrize("which", ["room", "classic"])
def test_optimising_noisy_planes_with_one_room_factor_finds_the_centroid(functions, which):
    scene, room = _l_shaped_room()
    planes = [scene.plane(p) for p in room.planes]
    rng = np.random.default_rng(1)
    plane_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.02, 0.02, 0.05]))
    graph, initial = gtsam.NonlinearFactorGraph(), gtsam.Values()
    keyframe = gtsam.symbol("x", 0)  # one keyframe at the origin sees every plane
    graph.add(gtsam.PriorFactorPose3(keyframe, gtsam.Pose3(), gtsam.noiseModel.Isotropic.Sigma(6, 1e-4)))
    initial.insert(keyframe, gtsam.Pose3())
    for k, plane in enumerate(planes):
        noisy = plane_variable(plane).retract(rng.normal(0, [0.02, 0.02, 0.05]))
        graph.add(gtsam.OrientedPlane3Factor(noisy.planeCoefficients(), plane_noise, keyframe, plane_key(k)))
        initial.insert(plane_key(k), noisy)
    graph.add(
        centroid_factor(
            ROOM,
            [plane_key(k) for k in range(len(planes))],
            PlaneExtents.of(planes),
            functions[which],
            1e-3 * np.eye(2),
        )
    )
    initial.insert(ROOM, np.array(room.centroid) + [2.0, -1.5])
    result = gtsam.LevenbergMarquardtOptimizer(graph, initial, gtsam.LevenbergMarquardtParams()).optimize()
    error = np.linalg.norm(result.atPoint2(ROOM) - room.centroid)
    mean_of_planes = np.mean([p.centroid[:2] for p in planes], axis=0)
    assert np.linalg.norm(mean_of_planes - room.centroid) > 0.3  # an L's mean of planes is not its centroid
    if which == "room":
        assert error < 0.15
    else:  # the classic factor lands on the mean of the (noisy) planes
        assert np.linalg.norm(result.atPoint2(ROOM) - mean_of_planes) < 0.1 and error > 0.3
    assert graph.error(result) < graph.error(initial)


def test_covariance_grows_as_confidence_falls():
    variance = np.array([0.01, 0.04])
    covariances = [factor_covariance(variance, q) for q in (1.0, 0.8, 0.5, 0.2, 0.05, 0.01)]
    traces = [np.trace(c) for c in covariances]
    assert all(a < b for a, b in zip(traces, traces[1:-1]))
    assert traces[-1] == traces[-2]  # below ε the weakening stops
    np.testing.assert_allclose(covariances[0], np.diag(variance))
    assert np.all(np.diag(factor_covariance(np.zeros(2), 1.0)) > 0)
    learned = Location(np.zeros(2), variance, True)
    assert np.trace(learned.covariance(0.3)) > np.trace(learned.covariance(0.9))
    classic = Location.classic(np.zeros(2))
    np.testing.assert_allclose(classic.covariance(0.3), CLASSIC_VARIANCE * np.eye(2))
    for bad in ([np.nan, 1.0], [-1.0, 1.0], [1.0]):
        with pytest.raises(InvalidInputError, match="variance"):
            factor_covariance(bad, 0.5)
        with pytest.raises(InvalidInputError, match="variance"):  # a location checks its variance once, when read
            Location(np.zeros(2), np.array(bad), True).variances(0.5)
    with pytest.raises(InvalidInputError, match="confidence"):
        factor_covariance(variance, 1.5)
    with pytest.raises(InvalidInputError, match="confidence"):
        learned.variances(-0.1)
    for q in (1.0, 0.37, 0.01):  # the location's floored variance, kept, gives the factor's numbers exactly
        assert np.array_equal(learned.covariance(q), factor_covariance(variance, q))


def test_factor_refuses_bad_plane_sets(functions):
    with pytest.raises(InvalidInputError, match="at least one plane; got an empty plane set"):
        centroid_factor(ROOM, [], PlaneExtents.of([]), functions["room"], np.eye(2))
    extents = PlaneExtents(np.zeros((2, 3)), np.ones(2))
    with pytest.raises(InvalidInputError, match="3 plane keys but 2 plane extents"):
        centroid_factor(ROOM, [plane_key(k) for k in range(3)], extents, functions["room"], np.eye(2))
    with pytest.raises(InvalidInputError, match="distinct"):
        centroid_factor(ROOM, [plane_key(1), plane_key(1)], extents, functions["room"], np.eye(2))
    with pytest.raises(InvalidInputError, match="plane id -4 cannot name a GTSAM variable"):
        plane_key(-4)
    for covariance in (np.zeros((2, 2)), [[1.0, 2.0], [2.0, 1.0]], [[np.nan, 0.0], [0.0, 1.0]], np.eye(3)):
        with pytest.raises(InvalidInputError, match="positive definite 2x2"):
            centroid_factor(ROOM, [plane_key(0), plane_key(1)], extents, functions["room"], covariance)


def test_concept_factors_for_a_graph_in_every_mode():
    square = [((0, 2), (-1, 0)), ((4, 2), (1, 0)), ((2, 0), (0, -1)), ((2, 4), (0, 1))]
    planes = tuple(Plane(k, (x, y, 1.0), (-nx, -ny, 0.0), 4.0) for k, ((x, y), (nx, ny)) in enumerate(square))
    planes += (Plane(4, (-0.2, 2, 1.0), (-1, 0, 0.0), 4.0),)
    scene = Scene(planes)
    room = Concept(0, (0, 1, 2, 3), (2.0, 2.0), ((0.01, 0.004), (0.004, 0.02)), 0.9)
    wall = Concept(0, (0, 4), (-0.1, 2.0), ((0.01, 0.0), (0.0, 0.01)), 0.6)
    graph = ConceptGraph((room,), (wall,))
    for mode in ("learned", "semantic-only", "classic"):
        factors = concept_factors(graph, scene, mode)
        assert len(factors) == 2 and [f.size() for f in factors] == [5, 3]
    learned = [f.noiseModel().covariance() for f in concept_factors(graph, scene, "learned")]
    np.testing.assert_allclose(learned, [room.covariance, wall.covariance])
    values = gtsam.Values()
    values.insert(room_key(0), np.array([2.0, 2.0]))
    values.insert(gtsam.symbol("w", 0), np.array([-0.1, 2.0]))
    for p in planes:
        values.insert(plane_key(p.id), plane_variable(p))
    classic_room = concept_factors(graph, scene, "classic")[0]
    assert classic_room.error(values) == pytest.approx(0.0, abs=1e-12)  # the square's centre is the mean of its planes
    semantic = concept_factors(graph, scene, "semantic-only")[0].noiseModel().covariance()
    np.testing.assert_allclose(semantic, np.eye(2) / 0.9)
    with pytest.raises(InvalidInputError, match="unknown factor mode 'fancy'"):
        concept_factors(graph, scene, "fancy")
    with pytest.raises(InvalidInputError, match="unknown plane"):
        concept_factors(ConceptGraph((Concept(1, (0, 9), (0, 0), ((1, 0), (0, 1)), 1.0),)), scene)

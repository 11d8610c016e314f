"""Bearing measurement, two-sensor intersection and N-sensor triangulation."""

import numpy as np
import pytest

from planner.core import bearings, gdop
from planner.core.frames import layer_basis
from planner.errors import GeometryError

BASIS = layer_basis("up")
TARGET = np.array([10_000.0, 10_000.0, 10_000.0])


def test_direction_inverts_measure():
    rng = np.random.default_rng(1)
    s = rng.uniform(-3e4, 3e4, (20, 3))
    for basis in (BASIS, layer_basis("east"), layer_basis((0.2, 0.5, 1.0))):
        az, el = bearings.measure(s, TARGET, basis)
        u = bearings.direction(az, el, basis)
        d = TARGET - s
        np.testing.assert_allclose(u, d / np.linalg.norm(d, axis=1, keepdims=True), atol=1e-14)


def test_two_sensor_noise_free_intersection_is_exact():
    rng = np.random.default_rng(2)
    for _ in range(100):
        s_i, s_j = rng.uniform(-2e4, 2e4, (2, 3))
        az, el = bearings.measure(np.stack([s_i, s_j]), TARGET, BASIS)
        d = bearings.direction(az, el, BASIS)
        est = bearings.intersect_two(s_i, d[0], s_j, d[1])
        np.testing.assert_allclose(est, TARGET, rtol=0, atol=1e-6)


def test_two_sensor_skew_lines_give_midpoint_of_common_perpendicular():
    s_i, d_i = np.zeros(3), np.array([1.0, 0.0, 0.0])
    s_j, d_j = np.array([0.0, 0.0, 2.0]), np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(bearings.intersect_two(s_i, d_i, s_j, d_j), [0.0, 0.0, 1.0])


@pytest.mark.parametrize(
    ("s_j", "d_j"),
    [
        (np.array([0.0, 100.0, 0.0]), np.array([1.0, 0.0, 0.0])),  # same bearing, parallel
        (np.array([-500.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])),  # collinear with the target
        (np.array([0.0, 100.0, 0.0]), np.array([-2.0, 0.0, 0.0])),  # antiparallel
    ],
)
def test_parallel_lines_are_rejected(s_j, d_j):
    with pytest.raises(GeometryError, match="parallel"):
        bearings.intersect_two(np.zeros(3), np.array([1.0, 0.0, 0.0]), s_j, d_j)


def test_n_sensor_noise_free_triangulation_exact():
    rng = np.random.default_rng(3)
    s = rng.uniform(-2e4, 2e4, (7, 3))
    sigma = rng.uniform(0.005, 0.05, 7)
    for model in bearings.ERROR_MODELS:
        az, el = bearings.measure(s, TARGET, BASIS)
        est = bearings.triangulate(s, bearings.direction(az, el, BASIS), sigma, BASIS, model)
        np.testing.assert_allclose(est, TARGET, atol=1e-6)


def test_n_sensor_all_parallel_rejected():
    s = np.array([[0.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 20.0, 0.0]])
    d = np.tile([1.0, 0.0, 0.0], (3, 1))
    with pytest.raises(GeometryError):
        bearings.triangulate(s, d, 0.01, BASIS)


@pytest.mark.parametrize("model", bearings.ERROR_MODELS)
def test_monte_carlo_rmse_matches_network_gdop(model):
    """The ML triangulation's RMSE reproduces the CRLB (network GDOP) at small σ."""
    rng = np.random.default_rng(20261214)
    s = np.array(
        [
            [0.0, 0.0, 2000.0],
            [8000.0, -2000.0, 3000.0],
            [16000.0, 1000.0, 2500.0],
            [4000.0, 9000.0, 4000.0],
            [14000.0, 12000.0, 3500.0],
        ]
    )
    sigma = np.array([0.002, 0.003, 0.002, 0.004, 0.0025])
    expected = gdop.network_gdop(s, TARGET, sigma, model, BASIS[:, 2])
    samples = 4000
    err2 = np.empty(samples)
    for k in range(samples):
        d = bearings.noisy_directions(s, TARGET, sigma, BASIS, model, rng)
        est = bearings.triangulate(s, d, sigma, BASIS, model)
        err2[k] = np.sum((est - TARGET) ** 2)
    rmse = float(np.sqrt(err2.mean()))
    assert rmse == pytest.approx(expected, rel=0.05)

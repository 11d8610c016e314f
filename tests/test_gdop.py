"""GDOP: network GDOP in both error models, the unit formula, the physical bound."""

import numpy as np
import pytest

from planner.core import gdop
from planner.core.frames import layer_basis

AXIS = layer_basis("up")[:, 2]


def test_unit_formula_equals_two_sensor_network_gdop_in_the_plane():
    rng = np.random.default_rng(11)
    for _ in range(200):
        t = rng.uniform(-1e4, 1e4, 2)
        s_i, s_j = rng.uniform(-1e4, 1e4, (2, 2))
        sig_i, sig_j = rng.uniform(0.001, 0.05, 2)
        network = gdop.network_gdop(np.stack([s_i, s_j]), t, np.array([sig_i, sig_j]))
        unit = gdop.unit_gdop(s_i, s_j, t, sig_i, sig_j)
        assert unit == pytest.approx(network, rel=1e-9)


def test_unit_formula_law_of_sines_form():
    """sqrt(σ²R_i² + σ²R_j²)/|sin γ_ij| = σ R_ij sqrt(sin²γ_i + sin²γ_j)/sin²γ_ij (equal σ)."""
    rng = np.random.default_rng(12)
    for _ in range(100):
        t, s_i, s_j = rng.uniform(-1e4, 1e4, (3, 3))
        sigma = 0.01
        g_i, g_j, g_ij = gdop.triangle_angles(s_i, s_j, t)
        assert g_i + g_j + g_ij == pytest.approx(np.pi)
        r_ij = np.linalg.norm(s_i - s_j)
        lhs = gdop.unit_gdop(s_i, s_j, t, sigma, sigma)
        assert lhs == pytest.approx(sigma * r_ij * gdop.unit_cost_exact(g_i, g_j, g_ij), rel=1e-9)


def test_simplified_unit_cost_close_when_far_and_symmetric():
    """J* = √2/Δφ² approximates J when R ≫ l and the unit faces the target (Δδ ≈ 0)."""
    l_m = 1000.0
    for r in (5e3, 2e4, 1e5):
        half = np.arcsin(l_m / (2 * r))
        t = np.zeros(3)
        s_i = np.array([r * np.cos(half), r * np.sin(half), 0.0])
        s_j = np.array([r * np.cos(half), -r * np.sin(half), 0.0])
        exact = gdop.unit_cost_exact(*gdop.triangle_angles(s_i, s_j, t))
        simple = gdop.unit_cost_simplified(2 * half)
        # relative error of order δ² (cos²δ ≈ 1, sin 2δ ≈ 2δ)
        assert abs(simple - exact) / exact < 2.0 * (2 * half) ** 2


def test_isotropic_information_closed_form():
    s = np.array([[0.0, 0.0, 0.0]])
    t = np.array([100.0, 0.0, 0.0])
    f = gdop.fisher_information(s, t, 0.01)
    np.testing.assert_allclose(f, np.diag([0.0, 1.0, 1.0]) / (0.01 * 100.0) ** 2)


def test_azel_information_matches_finite_difference_jacobian():
    rng = np.random.default_rng(13)
    from planner.core.bearings import measure

    basis = layer_basis((0.1, 0.2, 1.0))
    s = rng.uniform(-5e3, 5e3, (4, 3))
    t = np.array([1000.0, 2000.0, 6000.0])
    sigma = np.array([0.01, 0.02, 0.015, 0.01])
    h = 1e-3
    jac = np.zeros((8, 3))
    for k in range(3):
        dp = np.zeros(3)
        dp[k] = h
        az_p, el_p = measure(s, t + dp, basis)
        az_m, el_m = measure(s, t - dp, basis)
        jac[:4, k] = np.angle(np.exp(1j * (az_p - az_m))) / (2 * h)
        jac[4:, k] = (el_p - el_m) / (2 * h)
    w = np.concatenate([1 / sigma**2, 1 / sigma**2])
    expected = jac.T @ (w[:, None] * jac)
    np.testing.assert_allclose(
        gdop.fisher_information(s, t, sigma, "azel", basis[:, 2]), expected, rtol=1e-6
    )


def test_collinear_formation_is_unobservable():
    s = np.array([[0.0, 0.0, 0.0], [50.0, 0.0, 0.0]])
    assert gdop.network_gdop(s, np.array([100.0, 0.0, 0.0]), 0.01) == float("inf")


@pytest.mark.parametrize("model", gdop.ERROR_MODELS)
def test_bound_never_exceeds_gdop_and_is_tight_for_a_tight_frame(model):
    rng = np.random.default_rng(14)
    t = np.array([0.0, 0.0, 5000.0])
    for _ in range(100):
        s = t + rng.normal(size=(6, 3)) * 3000.0
        sigma = rng.uniform(0.005, 0.02, 6)
        g = gdop.network_gdop(s, t, sigma, model, AXIS)
        b = gdop.gdop_bound(s, t, sigma, model, AXIS)
        assert b <= g * (1 + 1e-12)
    # six sensors on the ± axes at equal range form a tight frame: the bound is reached
    r = 1000.0
    s = t + r * np.vstack([np.eye(3), -np.eye(3)])
    g = gdop.network_gdop(s, t, 0.01)
    assert g == pytest.approx(gdop.gdop_bound(s, t, 0.01), rel=1e-12)
    assert g == pytest.approx(3 * 0.01 * r / np.sqrt(2 * 6), rel=1e-12)

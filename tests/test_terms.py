"""Each node's own terms (O(1) work) and the model at the start: they add up to the network."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from planner.assemble import build_problem
from planner.core import kernels, surrogate, terms
from planner.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
CASES = [("crlb", 0.0), ("crlb", 2e-6), ("paper", 0.0), ("paper", 2e-6)]


def _problem(name, objective, mu=0.0, error_model="isotropic"):
    sc = dataclasses.replace(load_scenario(SCENARIOS / f"{name}.toml"), error_model=error_model)
    return build_problem(sc, objective=objective, transit_weight=mu)


def _x(problem, seed):
    rng = np.random.default_rng(seed)
    x = np.array(problem.x_init)
    c = problem.constraints
    x[0::2] = np.clip(
        x[0::2] + rng.uniform(-300, 300, len(x) // 2), c.rho_lo * 1.05, c.rho_hi * 0.95
    )
    x[1::2] += rng.uniform(-1, 1, len(x) // 2)
    return x


def _all_terms(problem, x, target):
    """Every node's terms at one copy x, each with the exact total F(x) as its estimate."""
    ids = problem.uav_ids
    rows = terms.rows_of(problem, ids)
    xs, ts = np.tile(x, (len(ids), 1)), np.tile(target, (len(ids), 1))
    total = np.zeros(6)
    if problem.objective == "crlb":
        p = problem.geometry.rows_batch(xs, rows[:, None], problem.formation.baseline_m)[0][:, 0]
        own = kernels.sensor_information(
            target - p, problem.geometry.sigma[rows], "isotropic", problem.axis
        )
        total = kernels.sym_pack(own.sum(axis=0)) if problem.error_model == "isotropic" else total
    if problem.error_model != "isotropic" and problem.objective == "crlb":
        total = terms.own_information(problem, rows, xs, ts).sum(axis=0)
    return terms.node_terms(
        problem, rows, xs, ts, np.tile(total, (len(ids), 1)), np.zeros(len(ids))
    )


@pytest.mark.parametrize("error_model", ["isotropic", "azel"])
@pytest.mark.parametrize(("objective", "mu"), CASES)
@pytest.mark.parametrize("name", ["paper-exp3", "altitude-exp2"])
def test_node_gradients_through_the_total_sum_to_the_global_gradient(
    name, objective, mu, error_model
):
    """Σ_i g_i(x; F) = ∇Φ(x) and Σ_i cost_i = Φ(x) to rounding; g_i lives in its own layer."""
    problem = _problem(name, objective, mu, error_model)
    x = _x(problem, 1)
    target = problem.formation.target_enu_m + np.array([30.0, -20.0, 40.0])
    t = _all_terms(problem, x, target)
    g = problem.global_gradient(x, target)
    assert np.allclose(t.grad.sum(axis=0), g, rtol=1e-10, atol=1e-12 * np.max(np.abs(g)))
    assert t.cost.sum() == pytest.approx(problem.global_cost(x, target), rel=1e-12)
    layer = problem.geometry.layer[terms.rows_of(problem, problem.uav_ids)]
    for k, q in enumerate(layer):
        others = np.delete(t.grad[k], [2 * q, 2 * q + 1])
        assert np.all(others == 0.0)
        assert np.any(t.grad[k][2 * q : 2 * q + 2] != 0.0)


@pytest.mark.parametrize(("objective", "mu"), CASES)
def test_one_node_alone_gets_the_same_terms_as_in_a_stack(objective, mu):
    problem = _problem("paper-exp3", objective, mu)
    ids = problem.uav_ids
    rows = terms.rows_of(problem, ids)
    rng = np.random.default_rng(4)
    xs = np.array([_x(problem, int(s)) for s in rng.integers(0, 99, len(ids))])
    ts = problem.formation.target_enu_m + rng.normal(0.0, 50.0, (len(ids), 3))
    offset = rng.uniform(1e-7, 2e-7, (len(ids), 6)) * np.array([1, 1, 1, 0, 0, 0])
    scale = rng.uniform(5.0, 20.0, len(ids))
    stack = terms.node_terms(problem, rows, xs, ts, offset, scale)
    for k in range(len(ids)):
        one = terms.node_terms(
            problem,
            rows[k : k + 1],
            xs[k : k + 1],
            ts[k : k + 1],
            offset[k : k + 1],
            scale[k : k + 1],
        )
        assert np.array_equal(one.grad[0], stack.grad[k]) and one.cost[0] == stack.cost[k]
        assert np.array_equal(one.fisher[0], stack.fisher[k])


def test_the_crlb_node_gradient_is_the_derivative_of_the_gdop_through_its_own_term():
    """g_i = ∂G/∂x with F = F_rest + F_i(x) (the others held): its own layer's coupling
    through the ring step Δ(ρ) included, checked by central differences of N · cost."""
    problem = _problem("altitude-exp3", "crlb")
    ids = problem.uav_ids
    rows = terms.rows_of(problem, ids)
    x = _x(problem, 2)
    t = problem.formation.target_enu_m
    own = terms.own_information(problem, rows, np.tile(x, (len(ids), 1)), np.tile(t, (len(ids), 1)))
    total = own.sum(axis=0)
    n = problem.n_uavs
    for k in (0, 5, 12):
        r, rest = rows[k : k + 1], (total - own[k])[None]

        def cost(v, r=r, rest=rest):
            return n * terms.node_terms(problem, r, v[None], t[None], rest, np.ones(1)).cost[0]

        base = terms.node_terms(problem, r, x[None], t[None], rest, np.ones(1))
        for col in range(problem.dim):
            h = 1e-3 * x[col] if col % 2 == 0 else 1e-6
            e = np.zeros(problem.dim)
            e[col] = h
            fd = (cost(x + e) - cost(x - e)) / (2 * h)
            assert base.grad[0, col] == pytest.approx(fd, rel=1e-5, abs=1e-9 * cost(x))


@pytest.mark.parametrize("objective", ["crlb", "paper"])
def test_the_network_model_is_the_sum_of_the_node_models(objective):
    problem = _problem("paper-exp3", objective, 1e-6)
    x = _x(problem, 3)
    net = surrogate.network_model(problem, x)
    rows = terms.rows_of(problem, problem.uav_ids)
    nodes = surrogate.node_model(problem, rows, x, net.fisher, net.fisher_jac)
    assert np.allclose(nodes.fisher.sum(axis=0), net.fisher, rtol=1e-13, atol=0)
    assert np.allclose(nodes.grad.sum(axis=0), net.gradient, rtol=1e-12, atol=1e-14)
    assert np.allclose(net.gradient, problem.global_gradient(x), rtol=1e-10, atol=1e-12)
    # H is the Hessian of the global cost (central differences of its gradient)
    fd = np.empty((problem.dim, problem.dim))
    for k in range(problem.dim):
        h = 1e-4 * (x[k] if k % 2 == 0 else 1.0)
        e = np.zeros(problem.dim)
        e[k] = h
        fd[:, k] = (problem.global_gradient(x + e) - problem.global_gradient(x - e)) / (2 * h)
    assert np.allclose(net.hessian, fd, rtol=1e-4, atol=1e-6 * np.max(np.abs(fd)))

"""The centralised reference against brute force, the closed form and the symmetry it uses."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from planner.assemble import build_problem
from planner.core import formation as fm
from planner.core.baselines.reference import SUCCESS, brute_force, solve_reference
from planner.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"


def problem(name: str, **kw):
    return build_problem(load_scenario(SCENARIOS / f"{name}.toml"), **kw)


def box_of(p):
    cs = p.formation.constraint_set()
    lo = np.empty(p.dim)
    hi = np.empty(p.dim)
    lo[0::2], hi[0::2] = cs.rho_lo, cs.rho_hi
    lo[1::2], hi[1::2] = -math.pi, math.pi
    return lo, hi


@pytest.mark.parametrize("sigma", [0.01, 0.05])
def test_exp1_crlb_matches_a_dense_radius_scan(sigma):
    """One ring and no transit term: the cost depends on ρ only; scan 20 001 radii."""
    p = problem("paper-exp1", objective="crlb", sigma_rad=sigma)
    res = solve_reference(p)
    assert res.status == SUCCESS
    lo, hi = box_of(p)
    grid = np.linspace(lo[0], hi[0], 20001)
    costs = np.array([p.global_cost(np.array([r, 0.3])) for r in grid])
    assert res.cost <= costs.min() * (1.0 + 1e-12)
    assert res.gdop_m == pytest.approx(res.cost, rel=1e-12)  # crlb: F = network GDOP
    assert res.x[0] == pytest.approx(grid[int(np.argmin(costs))], abs=(hi[0] - lo[0]) / 20000)


@pytest.mark.parametrize(("objective", "sigma"), [("crlb", 0.01), ("crlb", 0.05), ("paper", 0.02)])
def test_exp2_is_no_worse_than_random_search_polished_locally(objective, sigma):
    """4-D problem: 6 000 uniform points, the best 5 polished by Nelder–Mead; none beats it."""
    p = problem("paper-exp2", objective=objective, sigma_rad=sigma)
    res = solve_reference(p, seed=1)
    assert res.status == SUCCESS
    lo, hi = box_of(p)
    rng = np.random.default_rng(11)
    pts = lo + (hi - lo) * rng.random((6000, p.dim))
    costs = np.array([p.global_cost(x) for x in pts])
    assert res.cost <= costs.min()
    cs = p.formation.constraint_set()
    for k in np.argsort(costs)[:5]:
        nm = minimize(
            lambda x: p.global_cost(cs.project(x)),
            pts[k],
            method="Nelder-Mead",
            options={"xatol": 1e-8, "fatol": 1e-10, "maxiter": 4000},
        )
        assert res.cost <= nm.fun * (1.0 + 1e-9)
    assert cs.contains(res.x)


def test_exp2_with_transit_term_searches_the_common_rotation_too():
    """μ > 0 breaks the rotation symmetry: all four coordinates are searched."""
    p = problem("paper-exp2", objective="crlb", transit_weight=1e-4)
    res = solve_reference(p, x0=p.x_init)
    assert not res.symmetric
    lo, hi = box_of(p)
    _, best = brute_force(p.global_cost, lo, hi, samples=6000, seed=5)
    assert res.cost <= best
    # under μ > 0 the μ = 0 optimum is just one feasible point, no better than the result
    free = solve_reference(problem("paper-exp2", objective="crlb"), x0=p.x_init)
    assert p.global_cost(res.x) <= p.global_cost(free.x)


@pytest.mark.parametrize("name", ["paper-exp1", "paper-exp2", "paper-exp3"])
def test_paper_objective_reaches_the_closed_form_radii(name):
    p = problem(name, objective="paper")
    res = solve_reference(p)
    closed = fm.paper_optimum(p.formation, p.current_by_id)
    np.testing.assert_allclose(res.x[0::2], closed[0::2], rtol=1e-9)
    assert res.cost == pytest.approx(p.global_cost(closed), rel=1e-12)


def test_exp3_crlb_starts_agree_and_beat_the_paper_formation():
    p = problem("paper-exp3", objective="crlb")
    res = solve_reference(p, seed=0)
    assert res.status == SUCCESS
    # the best cost is found from several independent starts
    assert sum(c <= res.cost * (1.0 + 1e-9) for c in res.start_costs) >= 3
    paper = fm.paper_optimum(p.formation, p.current_by_id)
    assert res.gdop_m < 0.5 * p.gdop_m(paper)
    assert res.gdop_m >= p.gdop_bound_m(res.x)
    # a different seed of the Sobol starts gives the same optimum
    other = solve_reference(p, seed=4, starts=8)
    assert other.cost == pytest.approx(res.cost, rel=1e-9)


def test_common_rotation_is_a_symmetry_and_the_result_is_anchored():
    p = problem("paper-exp3", objective="crlb")
    rng = np.random.default_rng(2)
    lo, hi = box_of(p)
    for _ in range(5):
        x = lo + (hi - lo) * rng.random(p.dim)
        y = x.copy()
        y[1::2] += rng.uniform(-math.pi, math.pi)
        assert p.global_cost(y) == pytest.approx(p.global_cost(x), rel=1e-10)
    res = solve_reference(p, anchor_rad=0.75, starts=4)
    assert res.symmetric
    assert res.x[1] == pytest.approx(0.75)
    assert np.all(np.abs(res.x[1::2]) <= math.pi)

"""Objectives: exact gradients, Σ f_i = F, the paper optimum, symmetry, overrides."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from planner.assemble import build_problem
from planner.core import formation as fm
from planner.core import gdop
from planner.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"

CASES = [
    ("paper", "exact", 0.0),
    ("paper", "exact", 2e-6),
    ("paper", "simplified", 0.0),
    ("paper", "simplified", 2e-6),
    ("crlb", "exact", 0.0),
    ("crlb", "exact", 2e-6),
]


def _scenario(name, error_model="isotropic"):
    s = load_scenario(SCENARIOS / f"{name}.toml")
    return dataclasses.replace(s, error_model=error_model)


def _perturbed(problem, seed=0):
    rng = np.random.default_rng(seed)
    x = np.array(problem.x_init)
    x[0::2] = np.clip(
        x[0::2] + rng.uniform(-300, 300, len(x) // 2),
        problem.constraints.rho_lo * 1.05,
        problem.constraints.rho_hi * 0.95,
    )
    x[1::2] += rng.uniform(-1, 1, len(x) // 2)
    return x


def _fd(fun, x):
    g = np.empty_like(x)
    for k in range(len(x)):
        h = 1e-4 if k % 2 else 1e-3 * x[k]
        e = np.zeros_like(x)
        e[k] = h
        g[k] = (fun(x + e) - fun(x - e)) / (2 * h)
    return g


@pytest.mark.parametrize("error_model", ["isotropic", "azel"])
@pytest.mark.parametrize(("objective", "form", "mu"), CASES)
@pytest.mark.parametrize("name", ["paper-exp3", "altitude-exp2"])
def test_gradients_match_finite_differences(name, objective, form, mu, error_model):
    problem = build_problem(
        _scenario(name, error_model), objective=objective, form=form, transit_weight=mu
    )
    x = _perturbed(problem)
    rng = np.random.default_rng(1)
    target = problem.formation.target_enu_m + rng.normal(0, 150.0, 3)
    for uid in problem.uav_ids[:: max(1, len(problem.uav_ids) // 4)]:
        g = problem.local_gradient(uid, x, target)
        fd = _fd(lambda v, uid=uid: problem.local_cost(uid, v, target), x)
        assert np.allclose(g, fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(fd))), (uid, g, fd)
    g = problem.global_gradient(x)
    fd = _fd(problem.global_cost, x)
    assert np.allclose(g, fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(fd)))


@pytest.mark.parametrize(("objective", "form", "mu"), CASES)
def test_local_costs_sum_to_the_global_cost(objective, form, mu):
    problem = build_problem(
        _scenario("paper-exp3"), objective=objective, form=form, transit_weight=mu
    )
    x = _perturbed(problem, 2)
    t = problem.formation.target_enu_m + np.array([40.0, -30.0, 25.0])
    total = sum(problem.local_cost(i, x, t) for i in problem.uav_ids)
    assert total == pytest.approx(problem.global_cost(x, t), rel=1e-12)
    gsum = sum(problem.local_gradient(i, x, t) for i in problem.uav_ids)
    assert np.allclose(gsum, problem.global_gradient(x, t), rtol=1e-10, atol=1e-14)


def test_crlb_global_cost_is_the_network_gdop():
    problem = build_problem(_scenario("paper-exp3"), objective="crlb")
    x = _perturbed(problem, 3)
    pos = problem.positions(x)
    ids = sorted(pos)
    expected = gdop.network_gdop(
        np.array([pos[i] for i in ids]),
        problem.formation.target_enu_m,
        np.array([problem.sigma_by_id[i] for i in ids]),
    )
    assert problem.global_cost(x) == pytest.approx(expected, rel=1e-12)
    assert problem.gdop_m(x) == pytest.approx(expected, rel=1e-12)


def test_paper_cost_is_the_sum_of_unit_gdops():
    problem = build_problem(_scenario("paper-exp2"), objective="paper", form="exact")
    x = _perturbed(problem, 4)
    p = fm.slot_positions(x, problem.formation)
    sig = 0.01
    t = problem.formation.target_enu_m
    expected = sum(
        gdop.unit_gdop(p[i], p[j], t, sig, sig) for i, j in fm.unit_pairs(problem.formation)
    )
    assert problem.global_cost(x) == pytest.approx(expected, rel=1e-12)


def test_simplified_form_is_close_to_exact_at_long_range():
    exact = build_problem(_scenario("paper-exp3"), objective="paper", form="exact")
    simple = build_problem(_scenario("paper-exp3"), objective="paper", form="simplified")
    x = _perturbed(exact, 5)
    # R ≈ 27 km ≫ l = 1 km: the small-angle form is within a fraction of a percent
    assert simple.global_cost(x) == pytest.approx(exact.global_cost(x), rel=5e-3)


@pytest.mark.parametrize("name", ["paper-exp1", "paper-exp2", "paper-exp3", "altitude-exp3"])
@pytest.mark.parametrize("form", ["exact", "simplified"])
def test_paper_optimum_is_every_ring_at_its_lower_bound(name, form):
    problem = build_problem(_scenario(name), objective="paper", form=form)
    x_star = fm.paper_optimum(problem.formation, problem.current_by_id)
    best = problem.global_cost(x_star)
    g = problem.global_gradient(x_star)
    assert np.all(g[0::2] > 0.0)  # pushing any radius out costs: the bound is active
    rng = np.random.default_rng(6)
    c = problem.constraints
    for _ in range(20):
        x = np.array(x_star)
        x[0::2] = rng.uniform(c.rho_lo, c.rho_hi)
        x[1::2] = rng.uniform(-np.pi, np.pi, len(x) // 2)
        assert problem.global_cost(x) >= best * (1 - 1e-12)


@pytest.mark.parametrize("objective", ["paper", "crlb"])
@pytest.mark.parametrize("error_model", ["isotropic", "azel"])
def test_common_rotation_has_no_gradient(objective, error_model):
    """Target on the axis: rotating every ring together changes nothing (MODEL §6)."""
    problem = build_problem(_scenario("paper-exp3", error_model), objective=objective)
    x = _perturbed(problem, 7)
    g = problem.global_gradient(x)
    assert abs(g[1::2].sum()) < 1e-9 * np.max(np.abs(g)) + 1e-12
    turned = np.array(x)
    turned[1::2] += 0.7
    assert problem.global_cost(turned) == pytest.approx(problem.global_cost(x), rel=1e-10)


def test_transit_term_pins_the_rotation():
    problem = build_problem(_scenario("paper-exp3"), objective="crlb", transit_weight=1e-6)
    x = _perturbed(problem, 8)
    g = problem.global_gradient(x)
    assert abs(g[1::2].sum()) > 1e-6 * np.max(np.abs(g))


def test_sigma_override_scales_the_cost():
    base = build_problem(_scenario("paper-exp2"), objective="crlb")
    wide = build_problem(_scenario("paper-exp2"), objective="crlb", sigma_rad=0.05)
    assert set(wide.sigma_by_id.values()) == {0.05}
    x = base.x_init
    assert wide.global_cost(x) == pytest.approx(5.0 * base.global_cost(x), rel=1e-12)


def test_positions_are_the_slots_of_x():
    problem = build_problem(_scenario("paper-exp3"))
    x = _perturbed(problem, 9)
    pos = problem.positions(x)
    owned = problem.owned_positions(x)
    slots = fm.slot_positions(x, problem.formation)
    key = {tuple(np.round(p, 6)) for p in slots}
    assert {tuple(np.round(p, 6)) for p in pos.values()} == key
    assert {tuple(np.round(p, 6)) for p in owned.values()} == key


def test_bad_arguments_are_rejected():
    sc = _scenario("paper-exp1")
    for kw in (
        {"objective": "nope"},
        {"form": "nope"},
        {"transit_weight": -1.0},
        {"sigma_rad": 0.0},
    ):
        with pytest.raises(ValueError):
            build_problem(sc, **kw)

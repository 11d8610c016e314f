"""PSO and mayfly baselines: known optima of analytic functions, and the paper objective."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from planner.assemble import build_problem
from planner.core import formation as fm
from planner.core.baselines.mayfly import minimize_mayfly, solve_mayfly
from planner.core.baselines.pso import (
    CONVERGED,
    MAX_EVALUATIONS,
    MAX_ITERATIONS,
    TARGET_REACHED,
    Box,
    minimize_pso,
    solve_pso,
)
from planner.core.baselines.reference import solve_reference
from planner.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
ALGORITHMS = [minimize_pso, minimize_mayfly]


def shifted_sphere(x: np.ndarray) -> float:
    return float(np.sum((x - np.array([1.5, -0.5, 2.0, 0.25])) ** 2))


def rosenbrock(x: np.ndarray) -> float:
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def rastrigin(x: np.ndarray) -> float:
    return float(10.0 * len(x) + np.sum(x**2 - 10.0 * np.cos(2.0 * math.pi * x)))


def wrapped(x: np.ndarray) -> float:
    """Minimum at (2, 3.0): the angle optimum sits near +π, reachable across the wrap."""
    return float((x[0] - 2.0) ** 2 + (1.0 - math.cos(x[1] - 3.0)))


@pytest.mark.parametrize("algorithm", ALGORITHMS, ids=lambda a: a.__name__)
@pytest.mark.parametrize(
    ("fun", "box", "x_star", "tol"),
    [
        (shifted_sphere, Box.of([-5] * 4, [5] * 4), [1.5, -0.5, 2.0, 0.25], 1e-4),
        (rosenbrock, Box.of([-2] * 3, [2] * 3), [1.0, 1.0, 1.0], 1e-3),
        (wrapped, Box.of([0, -math.pi], [5, math.pi], [False, True]), [2.0, 3.0], 1e-4),
    ],
    ids=["sphere", "rosenbrock", "wrapped"],
)
def test_finds_known_optimum(algorithm, fun, box, x_star, tol):
    f_star = fun(np.asarray(x_star, float))
    res = algorithm(fun, box, seed=3, max_iterations=3000, target_cost=f_star + 1e-10)
    assert res.status == TARGET_REACHED, res.message
    np.testing.assert_allclose(res.x, x_star, atol=tol)
    assert res.cost == fun(res.x)


@pytest.mark.parametrize("algorithm", ALGORITHMS, ids=lambda a: a.__name__)
def test_escapes_local_minima_of_rastrigin_on_most_seeds(algorithm):
    """Rastrigin has ~10³ local minima in the box; the global one is at 0 (cost 0)."""
    box = Box.of([-5.12] * 3, [5.12] * 3)
    found = 0
    for seed in range(5):
        res = algorithm(rastrigin, box, seed=seed, max_iterations=1000)
        found += bool(res.cost < 1e-8 and np.max(np.abs(res.x)) < 1e-4)
    assert found >= 4


@pytest.mark.parametrize("algorithm", ALGORITHMS, ids=lambda a: a.__name__)
def test_trace_is_monotone_and_accounts_for_evaluations(algorithm):
    res = algorithm(rastrigin, Box.of([-5.12] * 3, [5.12] * 3), seed=1, max_iterations=40)
    assert len(res.trace) == res.iterations + 1 == len(res.evaluations_trace)
    assert np.all(np.diff(res.trace) <= 0.0)
    assert np.all(np.diff(res.evaluations_trace) > 0)
    assert res.evaluations_trace[-1] == res.evaluations
    assert res.trace[-1] == res.cost == rastrigin(res.x)
    reach = res.evaluations_to_reach(res.trace[5])
    assert reach is not None
    assert reach <= res.evaluations_trace[5]
    assert res.evaluations_to_reach(-1.0) is None


@pytest.mark.parametrize("algorithm", ALGORITHMS, ids=lambda a: a.__name__)
def test_seeded_runs_repeat_and_differ_across_seeds(algorithm):
    box = Box.of([-5.12] * 3, [5.12] * 3)
    a = algorithm(rastrigin, box, seed=7, max_iterations=30)
    b = algorithm(rastrigin, box, seed=7, max_iterations=30)
    c = algorithm(rastrigin, box, seed=8, max_iterations=30)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.trace, b.trace)
    assert not np.array_equal(a.trace, c.trace)


@pytest.mark.parametrize("algorithm", ALGORITHMS, ids=lambda a: a.__name__)
def test_stopping_rules(algorithm):
    box = Box.of([-5] * 4, [5] * 4)
    res = algorithm(shifted_sphere, box, seed=0, max_iterations=5, patience=100)
    assert res.status == MAX_ITERATIONS
    assert res.iterations == 5
    res = algorithm(shifted_sphere, box, seed=0, max_evaluations=150, patience=100)
    assert res.status == MAX_EVALUATIONS
    assert res.evaluations <= 150 + 60  # at most one population sweep past the budget
    res = algorithm(shifted_sphere, box, seed=0, target_cost=1e-2)
    assert res.status == TARGET_REACHED
    assert res.cost <= 1e-2
    res = algorithm(shifted_sphere, box, seed=0, max_iterations=5000)
    assert res.status == CONVERGED


@pytest.mark.parametrize("algorithm", ALGORITHMS, ids=lambda a: a.__name__)
def test_projection_keeps_every_evaluated_point_feasible(algorithm):
    cs = fm.ConstraintSet(np.array([577.35, 1000.0]), np.array([3000.0, 3000.0]))
    box = Box.of([577.35, -math.pi, 1000.0, -math.pi], [3000.0, math.pi, 3000.0, math.pi])
    box = Box(box.lower, box.upper, np.array([False, True, False, True]))
    seen: list[np.ndarray] = []

    def fun(x: np.ndarray) -> float:
        seen.append(np.array(x))
        return float(-x[0] - x[2] + math.sin(x[1] - x[3]))

    res = algorithm(fun, box, project=cs.project, seed=2, max_iterations=60)
    assert all(cs.contains(p) for p in seen)
    assert res.x[0] == pytest.approx(3000.0) and res.x[2] == pytest.approx(3000.0)


def test_box_difference_wraps_periodic_coordinates_only():
    box = Box.of([0.0, -math.pi], [10.0, math.pi], [False, True])
    d = box.diff(np.array([9.0, 3.0]), np.array([1.0, -3.0]))
    assert d[0] == pytest.approx(8.0)
    assert d[1] == pytest.approx(6.0 - 2.0 * math.pi)
    np.testing.assert_allclose(box.clip(np.array([12.0, 3.5])), [10.0, 3.5 - 2.0 * math.pi])
    with pytest.raises(ValueError, match="lower"):
        Box.of([1.0], [0.0])


@pytest.mark.parametrize("solver", [solve_pso, solve_mayfly], ids=lambda a: a.__name__)
@pytest.mark.parametrize("name", ["paper-exp2", "paper-exp3"])
def test_planning_paper_objective_reaches_the_closed_form_optimum(solver, name):
    p = build_problem(load_scenario(SCENARIOS / f"{name}.toml"), objective="paper")
    closed = fm.paper_optimum(p.formation, p.current_by_id)
    res = solver(p, seed=0, max_iterations=400)
    np.testing.assert_allclose(res.x[0::2], closed[0::2], rtol=1e-6)
    assert res.cost == pytest.approx(p.global_cost(closed), rel=1e-9)
    assert p.formation.constraint_set().contains(res.x)


@pytest.mark.parametrize("solver", [solve_pso, solve_mayfly], ids=lambda a: a.__name__)
def test_planning_crlb_reaches_the_reference_within_a_tenth_of_a_percent(solver):
    p = build_problem(
        load_scenario(SCENARIOS / "paper-exp3.toml"), objective="crlb", sigma_rad=0.02
    )
    ref = solve_reference(p)
    res = solver(p, seed=1, max_iterations=400)
    assert ref.cost * (1.0 - 1e-9) <= res.cost <= ref.cost * 1.001
    assert p.gdop_m(res.x) == pytest.approx(ref.gdop_m, rel=1e-3)

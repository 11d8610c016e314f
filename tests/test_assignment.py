"""The core's ports of scipy's assignment and bounded minimisation give scipy's answers,
bit for bit, ties included (the shipped scenarios' plans depend on it)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment as scipy_lsa
from scipy.optimize import minimize_scalar

from planner.core import assignment
from planner.core.assignment import PORTED_CELLS, batch_assignment, linear_sum_assignment
from planner.core.brent import bounded_minimum


@pytest.fixture(autouse=True)
def port_only(monkeypatch):
    """Every problem here within the port's size is solved by the port, not handed to
    scipy by the process's budget (other tests spend it), and the test fails if not."""
    monkeypatch.setattr(assignment, "PORT_BUDGET_CELLS", 10**12)
    monkeypatch.setattr(assignment, "_ported_cells", 0)
    handed = []
    real = assignment._with_scipy
    monkeypatch.setattr(assignment, "_with_scipy", lambda c: handed.append(c.shape) or real(c))
    return handed


def _matrices(rng: np.random.Generator):
    for _ in range(150):
        n, m = rng.integers(1, 12, size=2)
        yield rng.random((n, m)) * 1e4
        yield rng.integers(0, 3, size=(n, m)).astype(float)  # many ties
        yield np.full((n, m), 7.0)
    yield np.abs(rng.normal(size=(19, 19)))
    yield np.repeat(rng.random((19, 1)), 19, axis=1)  # identical columns, as in assign_layers


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_assignment_is_scipys_ties_included(seed, port_only):
    for cost in _matrices(np.random.default_rng(seed)):
        rows, cols = linear_sum_assignment(cost)
        want_rows, want_cols = scipy_lsa(cost)
        assert rows.tolist() == want_rows.tolist(), cost
        assert cols.tolist() == want_cols.tolist(), cost
    assert not port_only  # the port answered every one


def test_a_stack_is_solved_as_each_of_its_matrices(port_only):
    rng = np.random.default_rng(5)
    for shape in ((50, 6, 6), (30, 4, 9), (30, 9, 4), (40, 10, 10)):
        costs = rng.integers(0, 4, size=shape).astype(float) + rng.random(shape) * (
            rng.random() < 0.5
        )
        rows, cols = batch_assignment(costs)
        for g, c in enumerate(costs):
            want_rows, want_cols = scipy_lsa(c)
            assert rows[g].tolist() == want_rows.tolist()
            assert cols[g].tolist() == want_cols.tolist()
    assert not port_only


def test_large_problems_and_a_spent_budget_go_to_scipy(port_only, monkeypatch):
    rng = np.random.default_rng(9)
    n = math.isqrt(PORTED_CELLS) + 3
    cost = rng.random((n, n))
    assert linear_sum_assignment(cost)[1].tolist() == scipy_lsa(cost)[1].tolist()
    assert port_only == [(1, n, n)]
    monkeypatch.setattr(assignment, "PORT_BUDGET_CELLS", 100)
    linear_sum_assignment(rng.random((8, 8)))  # 64 cells: the port
    linear_sum_assignment(rng.random((8, 8)))  # 128 > 100: scipy
    assert port_only == [(1, n, n), (1, 8, 8)]


def test_bad_entries():
    assert [a.shape for a in linear_sum_assignment(np.zeros((0, 3)))] == [(0,), (0,)]
    with pytest.raises(ValueError, match="invalid"):
        linear_sum_assignment(np.array([[1.0, np.nan], [0.0, 1.0]]))
    with pytest.raises(ValueError, match="infeasible"):
        linear_sum_assignment(np.array([[np.inf, np.inf], [0.0, 1.0]]))


def _functions(rng: np.random.Generator):
    yield (lambda x: (x - 2) * x * (x + 2) ** 2), (-3.0, -1.0)
    yield (lambda x: abs(x - 0.3)), (-1.0, 1.0)
    yield (lambda x: math.cos(3 * x) + 0.1 * x), (-4.0, 4.0)
    yield (lambda x: 5.0), (0.0, 1.0)
    for _ in range(40):
        a, b, c = rng.normal(size=3)
        lo = float(rng.normal())
        hi = lo + float(rng.random()) * 3
        yield (lambda x, a=a, b=b, c=c: a * math.sin(b * x) + c * x * x + abs(x - a)), (lo, hi)
    # a minimum-transit cost: a sum of distances under an assignment, piecewise smooth
    pts = rng.normal(size=(7, 2)) * 3

    def transit(phi):
        a = phi + np.arange(7) * 0.7
        slots = 2.5 * np.stack([np.cos(a), np.sin(a)], axis=1)
        dist = np.linalg.norm(pts[:, None] - slots[None], axis=2)
        r, c = scipy_lsa(dist)
        return float(dist[r, c].sum())

    yield transit, (-0.2, 0.3)


@pytest.mark.parametrize("xatol", [1e-5, 1e-10])
def test_bounded_minimum_is_scipys(xatol):
    for func, (lo, hi) in _functions(np.random.default_rng(3)):
        want = minimize_scalar(func, bounds=(lo, hi), method="bounded", options={"xatol": xatol})
        x, fx = bounded_minimum(func, lo, hi, xatol=xatol)
        assert (x, fx) == (float(want.x), float(want.fun))


def test_bounded_minimum_refuses_bad_bounds():
    with pytest.raises(ValueError, match="lower bound"):
        bounded_minimum(abs, 1.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        bounded_minimum(abs, 0.0, math.inf)

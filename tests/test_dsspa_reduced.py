"""The re-plan after members are lost (issue 9's follow-up): the reduced formation commits,
without a RuntimeWarning, within 1 % of the reduced problem's centralised optimum.

Losing one UAV of a layer of three leaves a ring of two, whose lower bound ρ = l/2 puts
its UAVs antipodal, where Δ'(ρ) is infinite: on main the slot Jacobian's 0·∞ gave a
gradient of 1e134, the trust region (a wrapped, saturating distance) let the step through,
the rotation diverged to 1e124 and ``eigvalsh`` raised ``LinAlgError`` in the re-linearisation
(altitude-exp2 without UAV 8 or 7, both objectives).

The whole family (every shipped scenario × every single lost UAV and two lost pairs × both
objectives × link loss 0 and 0.3: 320 re-plans, several minutes) is the ``reduced`` section
of ``benchmarks/dsspa.py``; here: the cases that leave a ring of two (the class of the bug)
and a seeded sample of the others. ``crlb`` is held to the reference's network GDOP;
``paper`` to its cost (the ``paper`` cost does not fix the relative rotations of the layers,
so two optimal ``paper`` plans can differ in network GDOP: paper-exp2 by 8.5 %).
"""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest
from lostmembers import SCENARIOS, Case, all_cases, run_case

from planner.core import pushsum, surrogate
from planner.core.formation import ConstraintSet, wrap_angle

TOLERANCE = 1.01
SAMPLE = 4
"""(scenario, lost UAVs, objective) drawn (seeded) from the rest of the family, two of them
pairs, each at both link losses (the reference is solved once for both)."""

_TWO_LEFT = {  # a layer of three loses one: a ring of two at ρ_lo = l/2 (the bug)
    ("altitude-exp2", (8,)),
    ("altitude-exp2", (7,)),
    ("paper-exp2", (9,)),
}


def _selected() -> list[Case]:
    family = all_cases()
    must = [c for c in family if (c.scenario, c.lost) in _TWO_LEFT]
    rest = sorted(
        {(c.scenario, c.lost, c.objective) for c in family}
        - {(c.scenario, c.lost, c.objective) for c in must}
    )
    rng = random.Random(20261215)
    pairs = rng.sample([k for k in rest if len(k[1]) == 2], 2)
    singles = rng.sample([k for k in rest if len(k[1]) == 1], SAMPLE - 2)
    drawn = {*pairs, *singles}
    return must + [c for c in family if (c.scenario, c.lost, c.objective) in drawn]


CASES = _selected()


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_a_reduced_formation_commits_the_optimum_without_warnings(case):
    out = run_case(case)  # warnings are errors inside
    assert out.committed, out.message
    if case.objective == "crlb":
        assert out.gdop_ratio <= TOLERANCE, out
    else:
        assert out.cost_ratio <= TOLERANCE, out


def test_the_sample_covers_both_objectives_losses_and_pairs():
    assert {c.objective for c in CASES} == {"paper", "crlb"}
    assert {c.loss for c in CASES} == {0.0, 0.3}
    assert any(len(c.lost) == 2 for c in CASES)
    assert len({c.scenario for c in CASES}) >= 3


# --- the guards, one by one ---------------------------------------------------------------


def _two_left():
    from planner.assemble import build_problem, without_uavs
    from planner.scenario import load_scenario

    sc = load_scenario(SCENARIOS / "altitude-exp2.toml")
    return build_problem(without_uavs(sc, [8]), objective="paper")


def test_the_gradient_at_a_ring_of_two_is_the_limit_from_inside():
    """At ρ_lo of a two-UAV ring (l/2 on main: antipodal, Δ' infinite) the analytic
    gradient is finite and equals the one just inside the box (on main: 3.9e134)."""
    problem = _two_left()
    lo = problem.constraints.rho_lo[0]
    assert lo == pytest.approx(500.0, rel=1e-8) and lo > 500.0
    x = np.array([lo, -2.36, 1000.0, 1.75])
    inside = x + np.array([1e-3, 0.0, 0.0, 0.0])
    g, g_in = problem.global_gradient(x), problem.global_gradient(inside)
    assert np.isfinite(g).all()
    assert g[0] == pytest.approx(g_in[0], rel=1e-4)


def test_the_trust_region_bounds_every_coordinate_in_metres():
    """A step of 1e124 rad (or of 2π + ε, which a wrapped distance calls short) moves the
    ring by at most trust · ρ metres; a radius step outwards by at most trust · ρ."""
    c = ConstraintSet(np.array([500.0, 1000.0]), np.array([3000.0, 3000.0]))
    z = np.array([1000.0, 0.5, 2000.0, 1.0])
    for step in ([-1.1e5, 1e124, 0.0, 0.0], [0.0, 2 * math.pi + 1e-3, 0.0, 0.0]):
        _, ratio = pushsum.descend(z, 1.0, np.array(step), c, 0.05)
        moved = np.abs(ratio - z)
        assert moved[0] <= 0.05 * 1000.0 + 1e-9 and moved[2] <= 0.05 * 2000.0 + 1e-9
        assert 1000.0 * moved[1] <= 0.05 * 1000.0 + 1e-9
        assert moved[3] <= 0.05 + 1e-12


def test_a_step_that_is_not_finite_is_not_taken():
    c = ConstraintSet(np.array([500.0]), np.array([3000.0]))
    z = np.array([[1000.0, 0.5], [1000.0, 0.5]])
    _, ratio = pushsum.descend(z, np.ones(2), np.array([[np.nan, 1.0], [10.0, 0.0]]), c, 0.05)
    assert np.array_equal(ratio[0], z[0])
    assert ratio[1, 0] == pytest.approx(990.0)


def test_a_degenerate_model_gives_the_safe_step_not_a_linalg_error():
    problem = _two_left()
    x = np.array(problem.x_init)
    net = surrogate.network_model(problem, x)
    bad = dataclasses.replace(net, hessian=np.where(np.eye(problem.dim) > 0, np.nan, net.hessian))
    p, alpha, step = surrogate.descent_matrix(problem, x, bad)
    assert np.array_equal(step, np.zeros((problem.dim, problem.dim)))
    assert np.isfinite(p).all() and alpha == 1.0
    model = surrogate.LocalModel.at(problem, problem.uav_ids[0], x, scale=1.0)
    assert model.usable
    assert not dataclasses.replace(model, step=np.full_like(model.step, np.inf)).usable


def test_huge_angles_wrap_into_the_circle():
    a = np.array([1.17e108, -9.81863e123, 3.0, -math.pi, math.pi])  # main: -1.17e108
    w = wrap_angle(a)
    assert np.all(np.abs(w) <= math.pi)
    assert np.array_equal(w[2:], a[2:])

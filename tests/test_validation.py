"""The checks of a proposal (planner.core.validation) and the agreement that uses them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.assemble import build_epoch
from planner.core import agreement as ag
from planner.core import validation
from planner.runtime.simulate import run_scenario
from planner.scenario import load_scenario

SCENARIO = load_scenario(
    Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios" / "altitude-exp2.toml"
)


@pytest.fixture(scope="module")
def setting():
    epoch = build_epoch(SCENARIO)
    x = run_scenario(SCENARIO, record=False).result.x
    assert x is not None
    return epoch.problem, epoch.config.min_separation_m, np.asarray(x)


def _proposal(x, proposer: int = 1) -> ag.Proposal:
    return ag.Proposal(proposer, ag.quantise(np.asarray(x, float)))


def test_the_clean_plan_passes_every_check_on_every_node(setting):
    problem, sep, x = setting
    assert validation.check(problem, _proposal(x), x, sep) is None


def test_each_check_names_what_fails(setting):
    problem, sep, x = setting
    c = problem.constraints
    assert validation.check(problem, _proposal(x, proposer=-1), x, sep) == "proposer"
    assert validation.check(problem, _proposal(x, proposer=77), x, sep) == "proposer"
    tiny = x.copy()
    tiny[0::2] = 1.0
    assert validation.check(problem, _proposal(tiny), x, sep) == "constraints"
    beyond = x.copy()
    beyond[0::2] = c.rho_hi + 1.0
    assert validation.check(problem, _proposal(beyond), x, sep) == "constraints"
    assert validation.check(problem, ag.Proposal(1, (1, 2)), x, sep) == "constraints"
    assert validation.check(problem, _proposal(x), x, 1e7) == "separation"
    worse = x.copy()
    worse[0::2] = c.rho_hi
    assert problem.global_cost(worse) > 1.3 * problem.global_cost(x)
    assert validation.check(problem, _proposal(worse), x, sep) == "objective"
    # before the node itself converged, its iterate says nothing about the objective
    assert validation.check(problem, _proposal(worse), x, sep, converged=False) is None
    # within the tolerance of the node's own iterate: kept
    slightly = x.copy()
    slightly[0] *= 1.0001
    assert validation.check(problem, _proposal(slightly), x, sep) is None


def test_the_agreement_keeps_only_proposals_that_pass_and_counts_the_others():
    good, bad = ag.Proposal(2, (1, 2)), ag.Proposal(0, (3, 4))

    def check(p: ag.Proposal) -> str | None:
        return "proposer" if p.proposer == 0 else None

    s = ag.update(ag.AgreementState(), [bad, bad, good], None, 1, hold=2, check=check)
    assert s.best == good and s.rejected == {"proposer": 1}  # each distinct one, once a round
    s = ag.update(s, [bad], None, 2, hold=2, check=check)
    assert s.best == good and s.rejected == {"proposer": 2}
    # a kept best that fails later (the node knows better now) is dropped
    s = ag.update(s, [], None, 3, hold=5, check=lambda p: "objective")
    assert s.best is None and s.committed is None and s.rejected["objective"] == 1
    # a node that heard only refused proposals still proposes its own
    own = ag.Proposal(5, (9, 9))
    s = ag.update(ag.AgreementState(), [bad], own, 1, hold=2, check=check)
    assert s.proposal == own and s.best == own


def _near(problem, spread: float, hold: int = 6, trust: float = 0.05) -> float:
    return validation.near_tolerance(problem, tolerance=1e-7, hold=hold, trust=trust, spread=spread)


def test_a_plan_far_from_the_nodes_own_iterate_is_refused_by_distance(setting):
    problem, sep, x = setting
    near = _near(problem, spread=1e-9)
    rotated = x.copy()
    rotated[1::2] += 0.6  # every ring turned: the objective does not see it here
    assert abs(problem.global_cost(rotated) / problem.global_cost(x) - 1) < 1e-6
    assert validation.check(problem, _proposal(rotated), x, sep, near=near) == "distance"
    # also before the node has converged, and whatever its spread: at most one round's move
    assert validation.check(problem, _proposal(rotated), x, sep, False, _near(problem, 1.0)) == (
        "distance"
    )
    assert validation.check(problem, _proposal(x), x, sep, near=near) is None
    # within the spread of a node that still moves: kept
    moved = x.copy()
    moved[1::2] += 1e-4
    assert validation.check(problem, _proposal(moved), x, sep, near=near) == "distance"
    assert validation.check(problem, _proposal(moved), x, sep, near=_near(problem, 1e-4)) is None


def test_the_distance_wraps_rotations_on_the_circle(setting):
    problem, sep, x = setting
    mine = x.copy()
    mine[1] = np.pi - 2e-10
    theirs = x.copy()
    theirs[1] = -np.pi + 2e-10  # 4e-10 rad away across ±π, not 2π
    assert validation.check(problem, _proposal(theirs), mine, sep, near=_near(problem, 0.0)) is None


def test_the_tolerance_is_the_quantum_plus_hold_rounds_of_spread_at_most_trust(setting):
    problem, _, _ = setting
    floor = _near(problem, 0.0)
    assert 1e-7 < floor < 1e-7 + 1e-6  # the quantum at the box's smallest radius
    assert _near(problem, float("nan")) == floor  # nothing heard yet
    assert _near(problem, 1e-5) == pytest.approx(floor + 6e-5)
    assert _near(problem, 1.0) == pytest.approx(floor + 0.05)
    # a node settled by the tolerance: its step or disagreement; one not settled: all of trust
    assert validation.spread(2e-8, 3e-8, settled=True) == 3e-8
    assert validation.spread(2e-8, float("nan"), settled=True) == 2e-8
    assert _near(problem, validation.spread(2e-8, 3e-8, settled=False)) == pytest.approx(
        floor + 0.05
    )


def test_the_leaders_proposal_waits_for_the_nodes_own_convergence():
    """Committed at once only by a converged node: one that has not converged judges it
    (the distance to its own iterate) once it has, or commits after 3·hold rounds."""
    lead = ag.Proposal(1, (1, 2))
    s = ag.update(ag.AgreementState(), [lead], None, 5, hold=4, converged=False, leader=1)
    assert s.best == lead and s.committed is None
    s = ag.update(s, [lead], None, 6, hold=4, converged=True, leader=1)
    assert s.committed == lead and s.commit_round == 6
    s = ag.update(ag.AgreementState(), [lead], None, 5, hold=4, converged=False, leader=1)
    for t in range(6, 17):
        s = ag.update(s, [lead], None, t, hold=4, converged=False, leader=1)
        assert s.committed is None, t
    s = ag.update(s, [lead], None, 17, hold=4, converged=False, leader=1)
    assert s.committed == lead and s.commit_round == 17  # 3·hold after it arrived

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

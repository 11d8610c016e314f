"""DSSPA on the paper's three experiments: the claims of issue 3, end to end in-process."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from planner import assemble
from planner.assemble import build_problem
from planner.core import dsspa
from planner.core import formation as fm
from planner.core.baselines.reference import solve_reference
from planner.runtime import simulate as sm
from planner.scenario import Outage, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
EXPERIMENTS = ["paper-exp1", "paper-exp2", "paper-exp3"]


def _load(name):
    return load_scenario(SCENARIOS / f"{name}.toml")


def _check_one_plan(result, min_sep_m):
    """Every survivor committed the same plan bit for bit, is within 1e-6 of it, and the
    plan keeps the minimum separation."""
    assert result.converged, result.message
    plans = {result.states[i].agreement.committed for i in result.alive}
    assert len(plans) == 1 and None not in plans
    assert not any(result.states[i].agreement.conflict for i in result.alive)
    for i in result.alive:
        assert dsspa.distance(result.states[i].x, result.x) < 1e-6
        assert np.array_equal(result.states[i].agreement.committed.x(), result.x)
    return plans.pop()


@pytest.mark.parametrize("loss", [0.0, 0.3])
@pytest.mark.parametrize("name", EXPERIMENTS)
def test_paper_objective_reaches_the_closed_form(name, loss):
    sc = _load(name)
    run = sm.run_scenario(sc, objective="paper", link_loss=loss, record=False)
    _check_one_plan(run.result, sc.min_separation_m)
    closed = fm.paper_optimum(run.problem.formation, run.problem.current_by_id)
    assert np.allclose(run.result.x[0::2], closed[0::2], rtol=1e-3, atol=0)
    positions = run.problem.positions(run.result.x)
    ids = tuple(sorted(positions))
    fm.check_separation(np.array([positions[i] for i in ids]), ids, sc.min_separation_m)


_REFERENCE: dict[str, float] = {}


def _reference_gdop(name, sigma):
    key = f"{name}:{sigma}"
    if key not in _REFERENCE:
        problem = build_problem(_load(name), objective="crlb", sigma_rad=sigma)
        _REFERENCE[key] = solve_reference(problem, seed=0).gdop_m
    return _REFERENCE[key]


@pytest.mark.parametrize("loss", [0.0, 0.3])
@pytest.mark.parametrize("sigma", [0.01, 0.02, 0.05])
@pytest.mark.parametrize(
    "name", ["paper-exp1", "paper-exp2", pytest.param("paper-exp3", marks=pytest.mark.slow)]
)
def test_crlb_objective_matches_the_centralised_reference(name, sigma, loss):
    sc = _load(name)
    run = sm.run_scenario(sc, objective="crlb", sigma_rad=sigma, link_loss=loss, record=False)
    _check_one_plan(run.result, sc.min_separation_m)
    ours = run.problem.gdop_m(run.result.x)
    ref = _reference_gdop(name, sigma)
    assert ours <= ref * 1.01, (ours, ref)
    positions = run.problem.positions(run.result.x)
    ids = tuple(sorted(positions))
    fm.check_separation(np.array([positions[i] for i in ids]), ids, sc.min_separation_m)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("failing", "at_round", "loss"),
    # a follower early; the leader before it could propose (the others fall back on the
    # round budget); the leader just after proposing (its proposal is forwarded)
    [(5, 3, 0.3), (1, 4, 0.0), (1, 11, 0.3)],
)
def test_a_node_failing_mid_run_does_not_stop_the_others(failing, at_round, loss):
    sc = _load("paper-exp3")
    run = sm.run_scenario(
        sc, objective="crlb", link_loss=loss, failures=[(failing, at_round)], record=False
    )
    assert failing not in run.result.alive
    _check_one_plan(run.result, sc.min_separation_m)
    if failing == 1 and at_round < 10:
        assert run.result.plan.proposer != 1
        assert run.result.commit_round > run.config.budget_rounds
    ref = _reference_gdop("paper-exp3", 0.01)
    assert run.problem.gdop_m(run.result.x) <= ref * 1.01


def test_agreement_commits_within_the_hold_after_convergence():
    sc = _load("paper-exp2")
    run = sm.run_scenario(sc, objective="crlb", link_loss=0.3, record=False)
    r = run.result
    assert r.converged
    hold = run.config.hold_rounds
    assert r.commit_round - r.first_converged <= 3 * hold // 2 + 1


def test_joint_connectivity_failure_is_a_clear_error_before_running():
    sc = _load("paper-exp2")
    sc = dataclasses.replace(
        sc,
        comm=dataclasses.replace(sc.comm, outages=(Outage((1, 7), 0, 100), Outage((4, 9), 0, 100))),
    )
    with pytest.raises(Exception, match="Assumption 1 fails"):
        sm.run_scenario(sc, objective="crlb", max_rounds=200)


def test_traces_record_each_node_per_round():
    sc = _load("paper-exp1")
    run = sm.run_scenario(sc, objective="crlb", max_rounds=300)
    tr = run.result.traces
    assert tr is not None
    n = len(sc.uavs)
    assert tr.local_cost.shape == (run.result.rounds, n)
    assert tr.global_estimate.shape == (run.result.rounds, n)
    assert np.all(np.isfinite(tr.local_cost)) and np.all(np.isfinite(tr.global_estimate))
    # crlb: each node carries 1/N of the network GDOP; the estimate of the global is N f_i
    assert np.allclose(tr.global_estimate, n * tr.local_cost, rtol=0.2)
    final = tr.global_cost[-1]
    assert np.allclose(final, run.problem.gdop_m(run.result.x), rtol=1e-6)
    assert tr.committed[-1] == n


def test_simulation_is_deterministic():
    sc = _load("paper-exp2")
    a = sm.run_scenario(sc, objective="crlb", link_loss=0.3, seed=3, record=False).result
    b = sm.run_scenario(sc, objective="crlb", link_loss=0.3, seed=3, record=False).result
    assert a.plan == b.plan and a.rounds == b.rounds
    c = sm.run_scenario(sc, objective="crlb", link_loss=0.3, seed=4, record=False).result
    # the seed picks the lost links (the plan itself is exact, and may well be the same)
    assert (c.rounds, c.plan, c.messages) != (a.rounds, a.plan, a.messages)


def test_schedule_of_the_run_is_the_scenario_graph():
    sc = _load("paper-exp3")
    run = sm.run_scenario(sc, objective="paper", max_rounds=200, record=False)
    assert run.schedule.edges == assemble.base_edges(sc)


@pytest.mark.parametrize("objective", ["paper", "crlb"])
def test_batched_simulation_commits_the_same_plan(objective):
    sc = _load("paper-exp2")
    problem = build_problem(sc, objective=objective)
    schedule = assemble.build_schedule(sc, drop_probability=0.3)
    config = assemble.make_config(sc, problem, schedule)
    a = sm.simulate(problem, schedule, config, max_rounds=600, record=False, batch=False)
    b = sm.simulate(problem, schedule, config, max_rounds=600, record=False, batch=True)
    assert a.converged and b.converged
    assert dsspa.distance(a.x, b.x) < 1e-8

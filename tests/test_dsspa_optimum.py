"""DSSPA commits the centralised optimum (issue 9): every shipped scenario under loss and
several seeds, random layered scenarios, noisy target estimates; a cut graph is named."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from randomlayers import random_scenario

from planner import assemble
from planner.core.baselines.reference import solve_reference
from planner.runtime import simulate as sm
from planner.scenario import Failure, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
SHIPPED = [
    "paper-exp1",
    "paper-exp2",
    "paper-exp3",
    "altitude-exp1",
    "altitude-exp2",
    "altitude-exp3",
]
_REFERENCE: dict[str, float] = {}


def _reference(name: str, problem) -> float:
    if name not in _REFERENCE:
        _REFERENCE[name] = solve_reference(problem, seed=0).gdop_m
    return _REFERENCE[name]


def _one_plan(result) -> None:
    assert result.converged, result.message
    plans = {result.states[i].agreement.committed for i in result.alive}
    assert len(plans) == 1 and None not in plans
    assert not any(result.states[i].agreement.conflict for i in result.alive)


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("loss", [0.0, 0.3])
@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_scenario_commits_within_one_percent_of_the_optimum(name, loss, seed):
    """crlb; today on main altitude-exp2 commits 1.22 × the optimum (a corner of the box)."""
    run = sm.run_scenario(
        load_scenario(SCENARIOS / f"{name}.toml"),
        objective="crlb",
        link_loss=loss,
        seed=seed,
        record=False,
    )
    _one_plan(run.result)
    assert run.problem.gdop_m(run.result.x) <= 1.01 * _reference(name, run.problem)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(24))
def test_random_layered_scenarios_commit_within_one_percent_of_the_optimum(seed):
    """2–6 layers, 2–12 UAVs a layer, random target, offsets, axis and starts."""
    run = sm.run_scenario(random_scenario(seed), record=False)
    _one_plan(run.result)
    problem = run.problem
    assert 2 <= len(problem.formation.layers) <= 6
    ref = solve_reference(problem, seed=0)
    assert problem.gdop_m(run.result.x) <= 1.01 * ref.gdop_m


@pytest.mark.parametrize("objective", ["crlb", "paper"])
@pytest.mark.parametrize("sigma_m", [10.0, 50.0])
@pytest.mark.parametrize("name", ["paper-exp3", "altitude-exp3"])
def test_noisy_target_estimates_commit_within_200_rounds(name, sigma_m, objective):
    """19 UAVs; the copies keep moving by their noise, so the round budget (if not the
    tolerance) ends the rounds, and the plan is still near the optimum."""
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    sc = dataclasses.replace(sc, dsspa=dataclasses.replace(sc.dsspa, estimate_sigma_m=sigma_m))
    run = sm.run_scenario(sc, objective=objective, record=False)
    _one_plan(run.result)
    assert run.result.rounds <= 200
    best = solve_reference(run.problem, seed=0)
    assert run.problem.global_cost(run.result.x) <= 1.001 * best.cost


@pytest.mark.parametrize(("objective", "loss"), [("crlb", 0.0), ("crlb", 0.3), ("paper", 0.3)])
@pytest.mark.parametrize("name", ["paper-exp2", "altitude-exp3"])
def test_the_vectorised_simulation_commits_the_per_node_plan(name, objective, loss):
    """All N nodes as arrays against node by node: the same plan in the same round."""
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    epoch = assemble.build_epoch(
        sc, overrides=assemble.Overrides(objective=objective, link_loss=loss)
    )
    runs = [
        sm.simulate(
            epoch.problem, epoch.schedule, epoch.config, max_rounds=600, record=False, batch=b
        )
        for b in (False, True)
    ]
    for r in runs:
        _one_plan(r)
    a, b = runs
    assert a.plan == b.plan and a.commit_round == b.commit_round and a.messages == b.messages
    for i in a.alive:
        assert a.states[i].agreement.commit_round == b.states[i].agreement.commit_round
        assert np.allclose(a.states[i].x, b.states[i].x, rtol=1e-12, atol=1e-12)


def test_a_cut_graph_commits_nothing_and_names_the_cut_nodes():
    """UAV 3's only links are to 2 and 4; when both fail (unchecked) 3 is cut off."""
    sc = load_scenario(SCENARIOS / "paper-exp1.toml")
    comm = dataclasses.replace(
        sc.comm,
        edges=((1, 2), (1, 4), (1, 6), (2, 3), (3, 4), (4, 5), (5, 6)),
        failures=(Failure(2, 1), Failure(4, 1)),
    )
    sc = dataclasses.replace(sc, comm=comm)
    run = sm.run_scenario(sc, objective="crlb", max_rounds=120, check_connectivity=False)
    r = run.result
    assert r.status == sm.NOT_COMMITTED
    assert r.cut == (3,)
    assert "the graph is cut: UAVs [3]" in r.message


def test_the_paper_start_is_kept_for_the_reproduction():
    sc = load_scenario(SCENARIOS / "altitude-exp2.toml")
    problem = assemble.build_problem(sc, objective="crlb")
    schedule = assemble.build_schedule(sc)
    current = assemble.make_config(sc, problem, schedule, start="current")
    scan = assemble.make_config(sc, problem, schedule)
    assert np.array_equal(np.array(current.start), problem.x_init)
    assert problem.gdop_m(np.array(scan.start)) < 0.75 * problem.gdop_m(problem.x_init)


@pytest.mark.slow
@pytest.mark.parametrize("objective", ["crlb", "paper"])
def test_a_thousand_uavs_commit_in_process(objective):
    """The benchmark's synthetic 1000-UAV formation (10 layers of 100), arrays path."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from synthetic import scenario_for  # the benchmark's own scenario

    run = sm.run_scenario(scenario_for(1000), objective=objective, record=False)
    _one_plan(run.result)
    start = np.array(run.config.start)
    assert run.problem.global_cost(run.result.x) <= run.problem.global_cost(start) * (1 + 1e-9)
    assert run.result.rounds < run.config.budget_rounds

"""Communication graphs: base ∩ link model, determinism, asymmetry, outages, failures,
and the joint-connectivity check."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from planner import assemble
from planner.core import graphs
from planner.core.linkmodel import link_up
from planner.errors import ScenarioError
from planner.runtime import simulate as sm
from planner.scenario import Failure, Outage, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
ALL = sorted(p.stem for p in SCENARIOS.glob("*.toml"))


def _load(name):
    return load_scenario(SCENARIOS / f"{name}.toml")


def _with_comm(sc, **kw):
    return dataclasses.replace(sc, comm=dataclasses.replace(sc.comm, **kw))


@pytest.mark.parametrize("name", ALL)
def test_base_graphs_are_connected_and_documented_sizes(name):
    sc = _load(name)
    edges = assemble.base_edges(sc)
    assert graphs.diameter(sc.uav_ids, edges) >= 1
    assert graphs.strongly_connected(sc.uav_ids, [e for a, b in edges for e in ((a, b), (b, a))])


def test_round_graph_is_base_intersect_link_model():
    sc = _load("paper-exp3")
    sch = assemble.build_schedule(sc, drop_probability=0.3, seed=9)
    base = {e for a, b in assemble.base_edges(sc) for e in ((a, b), (b, a))}
    asymmetric = 0
    for t in range(40):
        g = sch.round_graph(t)
        assert g <= base
        assert g == {(s, r) for s, r in base if link_up(9, 0.3, s, r, t)}
        asymmetric += sum((r, s) not in g for s, r in g)
        assert sch.round_graph(t) == g  # deterministic
    assert asymmetric > 0  # drops are independent per direction


def test_drop_rate_matches_the_probability():
    sch = assemble.build_schedule(_load("paper-exp3"), drop_probability=0.3, seed=1)
    base = 2 * len(sch.edges)
    kept = sum(len(sch.round_graph(t)) for t in range(400))
    assert kept / (400 * base) == pytest.approx(0.7, abs=0.02)


def test_outages_one_way_and_both_ways_and_failures():
    sc = _with_comm(
        _load("paper-exp1"),
        outages=(Outage((1, 2), 5, 8, True), Outage((3, 4), 0, 3)),
        failures=(Failure(6, 10),),
    )
    sch = assemble.build_schedule(sc)
    assert not sch.delivers(1, 2, 5) and sch.delivers(2, 1, 5) and sch.delivers(1, 2, 8)
    assert not sch.delivers(3, 4, 2) and not sch.delivers(4, 3, 2) and sch.delivers(3, 4, 3)
    assert sch.delivers(6, 1, 9) and not sch.delivers(6, 1, 10) and not sch.delivers(1, 6, 10)
    assert not sch.delivers(1, 3, 0)  # not a base edge
    assert graphs.survivors(sch, 10) == (1, 2, 3, 4, 5)


@pytest.mark.parametrize("name", ["paper-exp1", "paper-exp2", "paper-exp3", "altitude-exp3"])
def test_shipped_scenarios_meet_assumption_1_at_30_percent_loss(name):
    sch = assemble.build_schedule(_load(name), drop_probability=0.3)
    graphs.check_joint_connectivity(sch, 1000)


def test_a_disconnected_base_graph_is_rejected():
    sc = _with_comm(_load("paper-exp1"), edges=((1, 2), (2, 3), (4, 5), (5, 6)))
    with pytest.raises(ScenarioError, match="not connected"):
        graphs.check_joint_connectivity(assemble.build_schedule(sc), 100)
    with pytest.raises(ScenarioError, match="not connected"):
        sm.run_scenario(sc, max_rounds=50)


def test_a_long_outage_of_a_bridge_is_rejected():
    # exp2: UAVs 7, 8, 9 reach the others through the links 1–7 and 4–9 only
    sc = _with_comm(_load("paper-exp2"), outages=(Outage((1, 7), 20, 60), Outage((4, 9), 20, 60)))
    with pytest.raises(ScenarioError, match=r"Assumption 1 fails: in rounds 20\.\.29"):
        graphs.check_joint_connectivity(assemble.build_schedule(sc), 100)
    # shorter than a window: fine
    short = _with_comm(
        _load("paper-exp2"), outages=(Outage((1, 7), 21, 28), Outage((4, 9), 21, 28))
    )
    graphs.check_joint_connectivity(assemble.build_schedule(short), 100)


def test_links_that_only_work_one_way_are_rejected_where_they_are_bridges():
    sc = _with_comm(
        _load("paper-exp2"),
        outages=(Outage((7, 1), 0, 10**6, True), Outage((4, 9), 0, 10**6, True)),
    )
    with pytest.raises(ScenarioError, match="one direction"):
        graphs.check_joint_connectivity(assemble.build_schedule(sc), 50)


def test_a_failure_that_cuts_the_graph_is_rejected():
    # in exp1's base graph (ring 1..6 with chords at 1), removing 1 and 4 cuts it
    sc = _with_comm(_load("paper-exp1"), failures=(Failure(1, 10), Failure(4, 10)))
    with pytest.raises(ScenarioError, match="surviving"):
        graphs.check_joint_connectivity(assemble.build_schedule(sc), 100)


def test_commit_hold_is_twice_diameter_times_hop_delay():
    sc = _load("paper-exp3")
    sch = assemble.build_schedule(sc)
    d = graphs.diameter(sc.uav_ids, assemble.base_edges(sc))
    assert graphs.commit_hold(sch, 100) == 2 * d  # lossless: a hop per round
    lossy = assemble.build_schedule(sc, drop_probability=0.3)
    assert graphs.commit_hold(lossy, 100) == 2 * d * sc.comm.window


def test_lossless_check_catches_a_cut_that_a_later_failure_hides():
    """Path 1-2-3-…: killing 2 cuts 1 off at round 5; a later kill of 1 leaves the end
    connected, so only the check at each kill can see the cut."""
    sc = _load("paper-exp1")  # 6 UAVs
    path = tuple((i, i + 1) for i in range(1, 6))
    cut = _with_comm(sc, edges=path, drop_probability=0.0, failures=(Failure(2, 5), Failure(1, 20)))
    sch = assemble.build_schedule(cut)
    assert graphs.hop_delay(sch) == 1  # the lossless shortcut is the one under test
    with pytest.raises(ScenarioError, match="from round 5"):
        graphs.check_joint_connectivity(sch, 100)
    harmless = _with_comm(sc, edges=path, drop_probability=0.0, failures=(Failure(1, 5),))
    graphs.check_joint_connectivity(assemble.build_schedule(harmless), 100)
    # the general (lossy) path reaches the same verdict on the same failures
    lossy = assemble.build_schedule(_with_comm(cut, drop_probability=0.01), seed=4)
    with pytest.raises(ScenarioError):
        graphs.check_joint_connectivity(lossy, 100)

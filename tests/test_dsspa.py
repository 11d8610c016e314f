"""The DSSPA node step: unbiased on directed lossy graphs, deterministic, serialisable."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from planner import assemble
from planner.assemble import build_problem
from planner.core import agreement as ag
from planner.core import dsspa
from planner.runtime import simulate as sm
from planner.scenario import Outage, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"


def _exp1_with(edges, outages=(), p=0.0):
    sc = load_scenario(SCENARIOS / "paper-exp1.toml")
    comm = dataclasses.replace(
        sc.comm, edges=tuple(sorted(edges)), outages=tuple(outages), drop_probability=p
    )
    return dataclasses.replace(sc, comm=comm)


# a ring 1..6 (both ways) plus chords from node 1 that deliver one way only: 3, 4 and 5
# hear 1, 1 never hears them
RING = [(1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (1, 6)]
CHORDS = [(1, 3), (1, 4), (1, 5)]
ONE_WAY = [Outage((k, 1), 0, 10**9, True) for k in (3, 4, 5)]


def _terms(grad, cost=0.0):
    """A node's own terms with a given gradient (and no information matrix)."""
    return dsspa.Terms(np.array([cost]), np.zeros((1, 6)), np.asarray(grad, float)[None])


def _quadratic_consensus(scenario, rounds, naive=False):
    """Minimise Σ_i ½|x − c_i|²_W (optimum: the plain mean of the c_i) over the schedule.

    ``naive``: the row-stochastic alternative (average own and received copies equally),
    for contrast.
    """
    problem = build_problem(scenario)
    schedule = assemble.build_schedule(scenario)
    ids = schedule.nodes
    rng = np.random.default_rng(3)
    x0 = problem.x_init
    centres = {i: x0 + np.array([rng.uniform(-300, 300), rng.uniform(-0.4, 0.4)]) for i in ids}
    centres[1] = x0 + np.array([300.0, 0.4])
    optimum = np.mean([centres[i] for i in ids], axis=0)
    weight = np.array([1 / 300.0**2, 1 / 0.4**2])
    config = dsspa.DsspaConfig(
        alpha0=0.5, precond=tuple(1 / weight), hold_rounds=10**9, tolerance=1e-300, trust=1.0
    )
    states = {i: dsspa.init_state(problem, i, config=config) for i in ids}
    naive_x = {i: np.array(x0) for i in ids}
    outbox: dict[int, dsspa.Message] = {}
    for t in range(rounds):
        new = {}
        for i in ids:
            inbox = [
                outbox[j]
                for j in schedule.neighbours(i)
                if j in outbox and schedule.delivers(j, i, t - 1)
            ]
            if naive:
                v = np.mean([naive_x[i]] + [m.x for m in inbox], axis=0)
                naive_x[i] = v - config.alpha0 / np.sqrt(t + 1) * (v - centres[i])
                new[i] = dsspa.Message(i, t, naive_x[i], {}, (), False, None, False)
            else:
                fused = dsspa.fuse(states[i], inbox, t, problem=problem)
                grad = weight * (fused.v - centres[i])
                states[i], new[i] = dsspa.advance(
                    fused, _terms(grad), t, problem=problem, config=config
                )
        outbox = new
    final = naive_x if naive else {i: states[i].x for i in ids}
    spread = np.array([300.0, 0.4])
    mean = np.mean([final[i] for i in ids], axis=0)
    worst = max(float(np.max(np.abs(final[i] - optimum) / spread)) for i in ids)
    return float(np.max(np.abs(mean - optimum) / spread)), worst


def test_exact_with_links_down_in_one_direction_only():
    """Known optimum: the plain mean of the centres. With gradient tracking and a constant
    step every node's own copy reaches it (heterogeneous local costs notwithstanding);
    row-stochastic averaging over the same round graphs settles on a weighted mean."""
    scenario = _exp1_with(RING + CHORDS, ONE_WAY, p=0.3)
    bias, worst = _quadratic_consensus(scenario, 400)
    naive_bias, _ = _quadratic_consensus(scenario, 400, naive=True)
    assert worst < 1e-9, worst
    assert naive_bias > 0.01 and naive_bias > 1e6 * bias, (naive_bias, bias)


def test_exact_under_random_asymmetric_loss_only():
    bias, worst = _quadratic_consensus(_exp1_with(RING + CHORDS, (), p=0.3), 400)
    assert worst < 1e-9 and bias < 1e-9


def test_mass_is_conserved_without_loss():
    """Σ z / Σ y over nodes and in-flight shares stays the mean of the initial copies."""
    scenario = _exp1_with(RING, (), p=0.0)
    problem = build_problem(scenario)
    schedule = assemble.build_schedule(scenario)
    ids = schedule.nodes
    rng = np.random.default_rng(1)
    x0 = {
        i: problem.x_init + np.array([rng.uniform(-100, 100), rng.uniform(-0.1, 0.1)]) for i in ids
    }
    config = dsspa.DsspaConfig(precond=(1.0, 1.0), hold_rounds=10**9)
    states = {i: dsspa.init_state(problem, i, x0[i], config=config) for i in ids}
    outbox = {}
    for t in range(200):
        new = {}
        for i in ids:
            inbox = [outbox[j] for j in schedule.neighbours(i) if j in outbox]
            fused = dsspa.fuse(states[i], inbox, t, problem=problem)
            states[i], new[i] = dsspa.advance(
                fused, _terms(np.zeros(2)), t, problem=problem, config=config
            )
        outbox = new
    mean = np.mean([x0[i] for i in ids], axis=0)
    for i in ids:
        assert np.allclose(states[i].x, mean, rtol=1e-9, atol=1e-9)


def test_rotations_fuse_on_the_circle():
    """Copies just either side of ±π agree near π, not near 0."""
    scenario = _exp1_with(RING, (), p=0.0)
    problem = build_problem(scenario)
    schedule = assemble.build_schedule(scenario)
    rho = problem.x_init[0]
    x0 = {i: np.array([rho, math.pi - 0.01 if i % 2 else -math.pi + 0.01]) for i in schedule.nodes}
    config = dsspa.DsspaConfig(precond=(1.0, 1.0), hold_rounds=10**9)
    states = {i: dsspa.init_state(problem, i, x0[i], config=config) for i in schedule.nodes}
    outbox = {}
    for t in range(300):
        new = {}
        for i in schedule.nodes:
            inbox = [outbox[j] for j in schedule.neighbours(i) if j in outbox]
            fused = dsspa.fuse(states[i], inbox, t, problem=problem)
            states[i], new[i] = dsspa.advance(
                fused, _terms(np.zeros(2)), t, problem=problem, config=config
            )
        outbox = new
    for s in states.values():
        assert abs(abs(s.x[1]) - math.pi) < 0.011


def test_target_estimate_is_seeded_by_seed_node_and_round():
    problem = build_problem(load_scenario(SCENARIOS / "paper-exp2.toml"))
    cfg = dsspa.DsspaConfig(estimate_sigma_m=50.0, seed=7)
    a = dsspa.target_estimate(problem, cfg, 3, 10)
    assert np.array_equal(a, dsspa.target_estimate(problem, cfg, 3, 10))
    expected = problem.formation.target_enu_m + np.random.default_rng([7, 3, 10]).normal(
        0.0, 50.0, 3
    )
    assert np.array_equal(a, expected)
    assert not np.array_equal(a, dsspa.target_estimate(problem, cfg, 4, 10))
    assert not np.array_equal(a, dsspa.target_estimate(problem, cfg, 3, 11))
    zero = dsspa.DsspaConfig()
    assert np.array_equal(
        dsspa.target_estimate(problem, zero, 3, 10), problem.formation.target_enu_m
    )


def test_running_average_follows_the_paper_weights():
    scenario = load_scenario(SCENARIOS / "paper-exp1.toml")
    problem = build_problem(scenario, objective="crlb")
    schedule = assemble.build_schedule(scenario)
    cfg = assemble.make_config(scenario, problem, schedule, start="current")
    states = {i: dsspa.init_state(problem, i, config=cfg) for i in schedule.nodes}
    outbox: dict[int, dsspa.Message] = {}
    history = []
    for t in range(12):
        new = {}
        for i in schedule.nodes:
            inbox = [outbox[j] for j in schedule.neighbours(i) if j in outbox]
            states[i], new[i] = dsspa.step(states[i], inbox, t, problem=problem, config=cfg)
        outbox = new
        history.append(np.array(states[1].ratio))
    # x̂(t) = Σ_{s=1}^{t−1} s x(s) / S(t), S(t) = t(t − 1)/2; x(s) is produced by round s − 1
    # (x(s): radii in the box, rotations unwrapped so that the average is taken on the circle)
    assert len({tuple(h) for h in history}) > 5  # the copies move (from the UAVs' formation)
    ws = history
    t = len(ws) + 1
    num = sum(s * w for s, w in enumerate(ws, start=1))
    expected = problem.project(num / (t * (t - 1) / 2))
    assert np.allclose(states[1].x_avg, expected, rtol=1e-12, atol=1e-12)


def _run_through_json(problem, schedule, config, rounds):
    """The simulation loop with every message serialised and parsed, as over the mesh."""
    ids = schedule.nodes
    states = {i: dsspa.init_state(problem, i, config=config) for i in ids}
    outbox: dict[int, bytes] = {}
    for t in range(rounds):
        new = {}
        for i in ids:
            inbox = []
            for j in schedule.neighbours(i):
                if j in outbox and schedule.delivers(j, i, t - 1):
                    body = json.loads(outbox[j])
                    inbox.append(dsspa.Message.from_body(j, t - 1, body, problem.dim))
            # arrival order must not matter
            inbox.reverse()
            states[i], msg = dsspa.step(states[i], inbox, t, problem=problem, config=config)
            new[i] = json.dumps(msg.to_body()).encode()
        outbox = new
        if all(s.agreement.committed for s in states.values()):
            break
    return states


@pytest.mark.parametrize("noise_m", [0.0, 20.0])
def test_json_round_trip_reproduces_the_in_process_run_bit_for_bit(noise_m):
    """Serialising every message (as the mesh does) and shuffling arrival order changes
    nothing: same iterates bit for bit, and the same committed plan."""
    scenario = load_scenario(SCENARIOS / "paper-exp2.toml")
    problem = build_problem(scenario, objective="crlb")
    schedule = assemble.build_schedule(scenario, drop_probability=0.3, seed=5)
    config = dataclasses.replace(
        assemble.make_config(scenario, problem, schedule, seed=5, max_rounds=300),
        estimate_sigma_m=noise_m,
    )
    direct = sm.simulate(problem, schedule, config, max_rounds=300, record=False)
    assert direct.converged  # noisy: at the round budget, which fits the round limit
    states = _run_through_json(problem, schedule, config, direct.rounds)
    for i, s in states.items():
        assert s.agreement.committed == direct.states[i].agreement.committed
        for name in ("x", "z", "s", "h"):
            assert np.array_equal(getattr(s, name), getattr(direct.states[i], name)), name


def test_message_body_is_validated():
    problem = build_problem(load_scenario(SCENARIOS / "paper-exp1.toml"))
    share = dsspa.Share(np.array([1.0, 2.0]), 0.5, np.arange(6.0) * 1e-7, np.array([3.0, -4.0]))
    msg = dsspa.Message(
        3, 4, np.array([1000.0, 0.5]), {2: share}, (2, 4), False, ag.Proposal(1, (1, 2)), False
    )
    body = json.loads(json.dumps(msg.to_body()))
    back = dsspa.Message.from_body(3, 4, body, problem.dim)
    assert back.best == msg.best and back.heard == msg.heard
    for name in ("z", "f", "g"):
        assert np.array_equal(getattr(back.shares[2], name), getattr(share, name))
    good = body["shares"]["2"]
    for bad in (
        {**body, "extra": 1},
        {**body, "x": [1.0]},
        {**body, "x": [1.0, float("nan")]},
        {**body, "heard": ["a"]},
        {**body, "converged": 1},
        {**body, "best": {"proposer": 1, "plan": [1.5, 2]}},
        {**body, "shares": {"2": {"z": [1.0, 2.0], "y": 0.5}}},  # no trackers
        {**body, "shares": {"2": {**good, "f": [0.0] * 5}}},  # information: 6 numbers
        {**body, "shares": {"2": {**good, "g": [0.0, float("inf")]}}},
        {**body, "shares": {"2": {**good, "extra": 1}}},
        {**body, "shares": {"x": good}},
    ):
        with pytest.raises(ValueError):
            dsspa.Message.from_body(3, 4, bad, problem.dim)


def test_stale_duplicate_and_future_messages_are_ignored():
    scenario = _exp1_with(RING)
    problem = build_problem(scenario)
    cfg = dsspa.DsspaConfig(precond=(1.0, 1.0))
    a = dsspa.init_state(problem, 1, config=cfg)
    b = dsspa.init_state(problem, 2, config=cfg)
    b, mb0 = dsspa.step(b, [], 0, problem=problem, config=cfg)
    a, _ = dsspa.step(a, [mb0], 1, problem=problem, config=cfg)
    once = dsspa.fuse(a, [mb0], 2, problem=problem)  # already absorbed: ignored
    assert once.heard == ()
    future = dataclasses.replace(mb0, round=5)
    assert dsspa.fuse(a, [future], 2, problem=problem).heard == ()


def test_distance_is_relative_and_circular():
    a = np.array([1000.0, math.pi - 1e-3])
    b = np.array([1001.0, -math.pi + 1e-3])
    assert dsspa.distance(a, b) == pytest.approx(2e-3, rel=1e-6)
    assert dsspa.distance(a, a) == 0.0


def test_quantised_plan_round_trips_exactly():
    x = np.array([577.3502691896258, 1.2345678901234, 1618.0339887498949, -3.14159])
    plan = ag.quantise(x)
    assert ag.quantise(ag.dequantise(plan)) == plan
    assert dsspa.distance(ag.dequantise(plan), x) < 1e-9

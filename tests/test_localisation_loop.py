"""The closed loop in process (planner.runtime.localise): the claims of issue 13 on
smaller run counts than benchmarks/localisation.py's (whose figures docs/localisation.md
records)."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from planner.core.emitter import TrueEmitter
from planner.errors import ScenarioError
from planner.runtime.localise import LoopOptions, run_loop
from planner.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
STATIC = load_scenario(SCENARIOS / "localise-19.toml")
MOVING = load_scenario(SCENARIOS / "localise-19-moving.toml")

pytestmark = pytest.mark.slow


def _quick(scenario):
    """The static scenario with faster vehicles and a shorter interval (short runs)."""
    spec = scenario.localisation
    spec = dataclasses.replace(
        spec,
        replan=dataclasses.replace(spec.replan, min_interval_s=20.0),
        simulator=dataclasses.replace(spec.simulator, speed_h_mps=40.0, speed_v_mps=8.0),
    )
    return dataclasses.replace(scenario, localisation=spec)


def test_static_loop_replans_and_ends_within_three_crlb():
    r = run_loop(STATIC, LoopOptions(duration_s=240.0, seed=3))
    gains = [p for p in r.replans if p.reason == "gain"]
    assert gains, "the loop never re-planned"
    assert all(p.predicted_gain >= STATIC.localisation.replan.gain for p in gains)
    truth = np.array(STATIC.localisation.simulator.emitter.enu_m)
    assert np.linalg.norm(np.array(gains[0].around_enu_m) - truth) < 50.0
    assert gains[0].gdop_after_m < 0.2 * gains[0].gdop_before_m
    assert r.final_error_m < 3.0 * r.crlb_sqrt_trace_m
    # the estimate's own covariance is the CRLB of the flown geometry
    assert r.final_sqrt_trace_m == pytest.approx(r.crlb_sqrt_trace_m, rel=0.1)
    assert r.final_spread_m < 1e-6  # no loss: every node holds the same estimate
    assert r.error_m[0] > 10 * r.final_error_m  # the error falls


def test_monte_carlo_efficiency_and_the_loop_pays():
    sc = _quick(STATIC)
    loop, flat, crlb = [], [], []
    for seed in range(4):
        r = run_loop(sc, LoopOptions(duration_s=120.0, seed=seed, keep_traces=False))
        loop.append(r.final_error_m)
        crlb.append(r.crlb_sqrt_trace_m)
    for seed in range(2):
        r = run_loop(sc, LoopOptions(duration_s=120.0, seed=seed, replan=False, keep_traces=False))
        flat.append(r.final_error_m)
    rmse = math.sqrt(np.mean(np.square(loop)))
    # 4 runs: a looser bound than the benchmark's 1.2 over 100 runs
    assert rmse < 1.5 * np.mean(crlb), (rmse, np.mean(crlb))
    assert rmse < 0.5 * math.sqrt(np.mean(np.square(flat)))


def test_moving_emitter_is_tracked_within_three_crlb_with_rate_limited_replans():
    r = run_loop(MOVING, LoopOptions(duration_s=300.0, seed=1))
    late = [k for k, t in enumerate(r.times_s) if t >= 150.0]
    assert all(r.error_m[k] < 3.0 * r.crlb_m[k] for k in late)
    gaps = np.diff([p.t_s for p in r.replans])
    assert len(r.replans) >= 4
    assert gaps.min() >= MOVING.localisation.replan.min_interval_s - 1e-9


def test_loss_and_a_killed_node_survivors_agree_and_keep_replanning():
    r = run_loop(MOVING, LoopOptions(duration_s=300.0, seed=2, link_loss=0.3, kill=(12, 120.0)))
    assert r.alive == tuple(i for i in range(1, 20) if i != 12)
    lost = [p for p in r.replans if p.reason == "lost UAV 12"]
    assert len(lost) == 1 and 12 not in lost[0].members
    assert len([p for p in r.replans if p.t_s > lost[0].t_s and p.reason == "gain"]) >= 2
    assert r.final_spread_m < 0.5 * r.final_sqrt_trace_m
    assert r.final_error_m < 3.0 * r.crlb_sqrt_trace_m


def test_a_scenario_without_the_section_is_refused():
    plain = load_scenario(SCENARIOS / "altitude-exp1.toml")
    with pytest.raises(ScenarioError, match="localisation"):
        run_loop(plain, LoopOptions(duration_s=1.0))
    with pytest.raises(ScenarioError, match=r"localisation\.simulator"):
        spec = dataclasses.replace(STATIC.localisation, simulator=None)
        run_loop(dataclasses.replace(STATIC, localisation=spec), LoopOptions(duration_s=1.0))
    # an emitter given by the caller replaces the simulator's
    r = run_loop(
        _quick(STATIC),
        LoopOptions(duration_s=20.0, emitter=TrueEmitter((500.0, -300.0, 0.0)), replan=False),
    )
    assert r.truth.enu_m == (500.0, -300.0, 0.0)

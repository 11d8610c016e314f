"""Figures of the closed loop (measure bearings, agree on the emitter, re-plan), in process.

    .venv/bin/python benchmarks/localisation.py [--runs 100] [--no-loop-runs 30]
                                                [--only static,mc,moving,loss]

Every run is :func:`planner.runtime.localise.run_loop` on simulated time: 19 nodes'
estimators with push-sum over the scenario's link model, DSSPA epochs for the re-plans,
vehicles flying their transits, noisy bearings of a hidden emitter. It prints:

- static: one run of ``localise-19`` (true emitter 2 km from the initial guess): the
  re-plans with their predicted gains, the final error and 3 × the CRLB's √trace at the
  final geometry;
- mc: ``--runs`` seeds: the RMSE of the final error against the mean CRLB √trace
  (efficiency), and the same runs without re-planning (the first plan, the same number
  of bearings): the loop's RMSE against theirs;
- moving: ``localise-19-moving`` (20 m/s): the tracking error against 3 × the CRLB over
  the last half of the run, the re-plans and the shortest interval between two;
- loss: 30 % link loss and UAV 12 killed at 150 s: the survivors' largest disagreement on
  the estimate, against the estimate's √trace, and the re-plans after the kill.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from planner.runtime.localise import LoopOptions, LoopResult, run_loop
from planner.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "sitl_configs" / "scenarios"
STATIC_S = 300.0
MOVING_S = 600.0


def _replans(r: LoopResult) -> None:
    for p in r.replans:
        around = ", ".join(f"{v:.1f}" for v in p.around_enu_m)
        gain = "" if math.isnan(p.predicted_gain) else f" predicted gain {p.predicted_gain:.3f}"
        print(
            f"  t = {p.t_s:6.1f} s  epoch {p.number}  {p.reason}{gain}  around ({around})  "
            f"GDOP {p.gdop_before_m:.2f} -> {p.gdop_after_m:.2f} m"
        )


def static() -> None:
    sc = load_scenario(SCENARIOS / "localise-19.toml")
    guess = np.array(sc.target_enu_m)
    truth = np.array(sc.localisation.simulator.emitter.enu_m)
    print(f"static: localise-19, true emitter {np.linalg.norm(truth - guess):.0f} m from the guess")
    r = run_loop(sc, LoopOptions(duration_s=STATIC_S, seed=0))
    _replans(r)
    print(
        f"  final error {r.final_error_m:.3f} m; CRLB sqrt(trace) {r.crlb_sqrt_trace_m:.3f} m; "
        f"3 x CRLB {3 * r.crlb_sqrt_trace_m:.3f} m; {r.bearings} bearings; "
        f"nodes agree within {r.final_spread_m:.2e} m"
    )


def monte_carlo(runs: int, no_loop_runs: int) -> None:
    sc = load_scenario(SCENARIOS / "localise-19.toml")
    errs, crlbs, t0 = [], [], time.process_time()
    for seed in range(runs):
        r = run_loop(sc, LoopOptions(duration_s=STATIC_S, seed=seed, keep_traces=False))
        errs.append(r.final_error_m)
        crlbs.append(r.crlb_sqrt_trace_m)
    rmse = math.sqrt(float(np.mean(np.square(errs))))
    print(
        f"mc: {runs} runs ({time.process_time() - t0:.0f} s CPU): RMSE {rmse:.3f} m, "
        f"mean CRLB sqrt(trace) {np.mean(crlbs):.3f} m, ratio {rmse / np.mean(crlbs):.3f} "
        f"(claim <= 1.2)"
    )
    flat, flat_crlb = [], []
    for seed in range(no_loop_runs):
        r = run_loop(
            sc, LoopOptions(duration_s=STATIC_S, seed=seed, replan=False, keep_traces=False)
        )
        flat.append(r.final_error_m)
        flat_crlb.append(r.crlb_sqrt_trace_m)
    flat_rmse = math.sqrt(float(np.mean(np.square(flat))))
    print(
        f"  without re-planning ({no_loop_runs} runs, the same number of bearings): RMSE "
        f"{flat_rmse:.3f} m, mean CRLB {np.mean(flat_crlb):.3f} m; the loop's RMSE is "
        f"{rmse / flat_rmse:.3f} of it (claim < 1)"
    )


def moving() -> None:
    sc = load_scenario(SCENARIOS / "localise-19-moving.toml")
    v = sc.localisation.simulator.emitter.velocity_mps
    r = run_loop(sc, LoopOptions(duration_s=MOVING_S, seed=0))
    half = [k for k, t in enumerate(r.times_s) if t >= MOVING_S / 2]
    ratio = [r.error_m[k] / r.crlb_m[k] for k in half]
    gaps = np.diff([p.t_s for p in r.replans])
    print(f"moving: localise-19-moving, emitter at {np.linalg.norm(v):.0f} m/s")
    print(
        f"  last half: tracking error max {max(r.error_m[k] for k in half):.2f} m, "
        f"RMS {math.sqrt(np.mean([r.error_m[k] ** 2 for k in half])):.2f} m; CRLB "
        f"{min(r.crlb_m[k] for k in half):.2f}..{max(r.crlb_m[k] for k in half):.2f} m; "
        f"largest error / CRLB {max(ratio):.2f} (claim < 3)"
    )
    print(
        f"  {len(r.replans)} plans, shortest interval {gaps.min():.1f} s "
        f"(replan_min_interval_s = {sc.localisation.replan.min_interval_s:.0f})"
    )


def loss() -> None:
    for name, duration in (("localise-19", STATIC_S), ("localise-19-moving", MOVING_S)):
        sc = load_scenario(SCENARIOS / f"{name}.toml")
        _loss(
            name,
            run_loop(sc, LoopOptions(duration_s=duration, seed=0, link_loss=0.3, kill=(12, 150.0))),
        )


def _loss(name: str, r: LoopResult) -> None:
    after = [p for p in r.replans if p.t_s > 150.0]
    worst = max(
        s / t for s, t, tt in zip(r.spread_m, r.sqrt_trace_m, r.times_s, strict=False) if tt > 165
    )
    print(f"loss: {name}, 30 % link loss, UAV 12 killed at 150 s")
    _replans(r)
    print(
        f"  survivors {len(r.alive)}; at the end they agree within {r.final_spread_m:.3f} m "
        f"(estimate sqrt(trace) {r.final_sqrt_trace_m:.3f} m); from 10 s after the new "
        f"generation the largest disagreement is {worst:.3f} of the sqrt(trace); "
        f"{len(after)} plans after the kill; "
        f"final error {r.final_error_m:.3f} m, CRLB {r.crlb_sqrt_trace_m:.3f} m"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--no-loop-runs", type=int, default=30)
    parser.add_argument("--only", default="static,mc,moving,loss")
    args = parser.parse_args(argv)
    parts = set(args.only.split(","))
    if "static" in parts:
        static()
    if "moving" in parts:
        moving()
    if "loss" in parts:
        loss()
    if "mc" in parts:
        monte_carlo(args.runs, args.no_loop_runs)
    return 0


if __name__ == "__main__":
    sys.exit(main())

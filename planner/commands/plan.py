"""``parallax plan SCENARIO``: plan the formation with DSSPA, every node simulated in-process.

Runs one node state per UAV through the same step function the onboard node uses
(:func:`planner.core.dsspa.step`) over the scenario's time-varying communication graph, until
every surviving node has committed the same plan; prints a summary and optionally writes
the plan as JSON. Exit status 0 when one plan was committed, 1 when not (the JSON then
holds the lowest surviving node's estimate with ``converged: false``), 2 on errors.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from planner.apps.terminal import LiveStatus, RoundEta, eta_text
from planner.core import formation as fm
from planner.errors import PlannerError, ScenarioError
from planner.plan.document import Plan, Reference, RunReport, build_plan
from planner.runtime.simulate import Run, run_scenario
from planner.scenario import OBJECTIVES, PAPER_FORMS, Scenario, load_scenario


class ReferenceUnavailableError(PlannerError):
    """``--reference`` was asked for but :mod:`planner.core.baselines.reference` cannot be used."""


def configure(p: argparse.ArgumentParser) -> None:
    p.description = __doc__
    p.add_argument("scenario", type=Path, help="scenario TOML file")
    p.add_argument("--objective", choices=OBJECTIVES, help="override [objective].name")
    p.add_argument("--form", choices=PAPER_FORMS, help="override [objective].form (paper)")
    p.add_argument(
        "--link-loss",
        type=float,
        metavar="P",
        help="independent drop probability per link, direction and round (overrides [comm])",
    )
    p.add_argument("--seed", type=int, metavar="S", help="seed of link drops and target noise")
    p.add_argument("--sigma", type=float, metavar="RAD", help="bearing error of every UAV (rad)")
    p.add_argument("--transit-weight", type=float, metavar="MU", help="override μ (1/m)")
    p.add_argument("--max-rounds", type=int, metavar="N", help="override [dsspa].max_rounds")
    p.add_argument(
        "--fail",
        action="append",
        default=[],
        metavar="UAV:ROUND",
        help="kill a node from a round on (repeatable)",
    )
    p.add_argument(
        "--reference",
        action="store_true",
        help="also solve the centralised reference (planner.core.baselines.reference) and compare",
    )
    p.add_argument("--json", type=Path, metavar="FILE", help="write the plan as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def _failures(specs: list[str], scenario: Scenario) -> list[tuple[int, int]]:
    """``--fail UAV:ROUND`` options, each UAV one of the scenario's, each round ≥ 0."""
    out = []
    for spec in specs:
        try:
            uav, rnd = (int(v) for v in spec.split(":"))
        except ValueError:
            raise ScenarioError("--fail", f"{spec!r}: expected UAV:ROUND, e.g. 5:40") from None
        if uav not in scenario.uav_ids:
            ids = ", ".join(str(i) for i in scenario.uav_ids)
            raise ScenarioError(
                "--fail", f"{spec!r}: UAV {uav} is not in the scenario (ids: {ids})"
            )
        if rnd < 0:
            raise ScenarioError("--fail", f"{spec!r}: the round must be ≥ 0")
        out.append((uav, rnd))
    return out


def _reference(run: Run, dsspa_gdop_m: float) -> Reference:
    try:
        from planner.core.baselines import reference
    except ImportError as exc:  # pragma: no cover - depends on the baselines work
        raise ReferenceUnavailableError(
            f"--reference needs planner.core.baselines.reference.solve_reference, "
            f"not available: {exc}"
        ) from None
    res = reference.solve_reference(run.problem, seed=0)
    return Reference(
        gdop_m=float(res.gdop_m),
        cost=float(res.cost),
        x=tuple(float(v) for v in res.x),
        message=str(getattr(res, "message", "")),
        dsspa_over_reference=dsspa_gdop_m / float(res.gdop_m),
    )


def plan_report(
    scenario: Scenario,
    run: Run,
    *,
    link_loss: float,
    seed: int,
    wall_s: float,
    reference: bool = False,
) -> Plan:
    """The plan ``parallax plan`` writes, with its run report (see docs/dsspa.md)."""
    res = run.result
    problem = run.problem
    x = res.x if res.x is not None else res.states[min(res.alive)].x
    positions = problem.positions(x)
    closest, _, _ = fm.min_separation(np.array([positions[i] for i in sorted(positions)]))
    lowest = res.states[min(res.alive)]
    report = RunReport(
        form=problem.form,
        transit_weight=problem.transit_weight,
        status=res.message,
        first_converged_round=res.first_converged,
        commit_round=res.commit_round,
        x_running_average=None if lowest.x_avg is None else tuple(float(v) for v in lowest.x_avg),
        cost=problem.global_cost(x),
        closest_pair_m=closest,
        min_separation_m=scenario.min_separation_m,
        alive=tuple(res.alive),
        link_loss=link_loss,
        seed=seed,
        messages=res.messages,
        wall_s=wall_s,
    )
    plan = build_plan(
        problem,
        x,
        scenario.origin,
        scenario.layer_axis,
        converged=res.converged,
        rounds=res.rounds,
        disagreement=res.disagreement,
        mission=scenario.name,
        run=report,
    )
    if reference:
        assert plan.gdop_m is not None
        ref = _reference(run, plan.gdop_m)
        plan = dataclasses.replace(plan, run=dataclasses.replace(report, reference=ref))
    return plan


def summary(
    plan: Plan, result: Run, scenario: Scenario, *, loss: float, seed: int, wall_s: float
) -> None:
    """What ``parallax plan`` prints: the run, each layer's ring, the GDOP figures."""
    res = result.result
    print(
        f"scenario {scenario.name}: objective {plan.objective}, "
        f"{len(scenario.uavs)} UAVs, link loss {loss:g}, seed {seed}"
    )
    ref_name = "the plan" if res.converged else f"UAV {min(res.alive)}'s estimate"
    print(
        f"{res.message} after {res.rounds} rounds "
        f"(first convergence round {res.first_converged}, commit round {res.commit_round}); "
        f"max node distance to {ref_name} {res.disagreement:.2e}; wall {wall_s:.2f} s"
    )
    assert plan.x is not None and plan.layers is not None and plan.run is not None
    for q, layer in enumerate(plan.layers):
        rho, phi = plan.x[2 * q], plan.x[2 * q + 1]
        print(
            f"  layer {q}: rho = {rho:.3f} m (bounds {layer.rho_lo_m:.2f}.."
            f"{layer.rho_hi_m:.2f}), rotation = {math.degrees(phi):.4f} deg"
        )
    print(
        f"network GDOP {plan.gdop_m:.3f} m; physical bound {plan.gdop_bound_m:.3f} m; "
        f"closest pair {plan.run.closest_pair_m:.2f} m"
    )
    ref = plan.run.reference
    if ref is not None:
        print(
            f"centralised reference GDOP {ref.gdop_m:.3f} m "
            f"(DSSPA / reference = {ref.dsspa_over_reference:.6f})"
        )


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if args.link_loss is not None and not 0.0 <= args.link_loss < 1.0:
        raise ScenarioError("--link-loss", f"must be in [0, 1), got {args.link_loss}")
    if args.max_rounds is not None and args.max_rounds < 1:
        raise ScenarioError("--max-rounds", f"must be ≥ 1, got {args.max_rounds}")
    failures = _failures(args.fail, scenario)
    status = None if args.quiet else LiveStatus(sys.stderr)
    max_rounds = args.max_rounds or scenario.dsspa.max_rounds
    eta = RoundEta(max_rounds, scenario.dsspa.tolerance, scenario.dsspa.patience)

    def progress(t: int, n_conv: int, n_comm: int, dis: float) -> None:
        assert status is not None
        left = eta.rounds_left(t, dis, n_comm)
        status.show(
            f"round {t}/{max_rounds}: {n_conv}/{len(scenario.uavs)} converged, "
            f"{n_comm} committed, disagreement {dis:.2e}; {eta_text(eta.seconds_for(t, left))}",
            fraction=(t + 1) / (t + 1 + left),
        )

    t0 = time.perf_counter()
    try:
        result = _run(args, scenario, failures, None if status is None else progress)
    finally:
        if status is not None:
            status.close()
    wall = time.perf_counter() - t0
    return _finish(args, scenario, result, wall)


def _run(
    args: argparse.Namespace,
    scenario: Scenario,
    failures: list[tuple[int, int]],
    progress: Callable[[int, int, int, float], None] | None,
) -> Run:
    return run_scenario(
        scenario,
        objective=args.objective,
        form=args.form,
        link_loss=args.link_loss,
        seed=args.seed,
        sigma_rad=args.sigma,
        transit_weight=args.transit_weight,
        max_rounds=args.max_rounds,
        failures=failures,
        record=False,
        progress=progress,
    )


def _finish(args: argparse.Namespace, scenario: Scenario, result: Run, wall: float) -> int:
    seed = scenario.dsspa.seed if args.seed is None else args.seed
    loss = (
        args.link_loss
        if args.link_loss is not None
        else (scenario.comm.drop_probability if scenario.comm else 0.0)
    )
    plan = plan_report(
        scenario, result, link_loss=loss, seed=seed, wall_s=wall, reference=args.reference
    )
    summary(plan, result, scenario, loss=loss, seed=seed, wall_s=wall)
    if args.json:
        args.json.write_text(json.dumps(plan.to_json(), indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")
    return 0 if result.result.converged else 1

"""``parallax plan SCENARIO``: plan the formation with DSSPA, every node simulated in-process.

Runs one node state per UAV through the same step function the onboard node uses
(:func:`planner.core.dsspa.step`) over the scenario's time-varying communication graph, until
every surviving node has committed the same plan; prints a summary and optionally writes
the plan as JSON. Exit status 0 when one plan was committed, 1 when not (the JSON then
holds the lowest surviving node's estimate with ``converged: false``), 2 on errors.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from planner.core import formation as fm
from planner.core import gdop
from planner.errors import PlannerError
from planner.plan import planfile
from planner.runtime.simulate import Run, run_scenario
from planner.scenario import OBJECTIVES, PAPER_FORMS, Scenario, load_scenario


class ReferenceUnavailableError(PlannerError):
    """``--reference`` was asked for but :mod:`planner.core.baselines.reference` cannot be used."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan",
        help="plan the formation with DSSPA (all nodes simulated in-process)",
        description=__doc__,
    )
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


def _failures(specs: list[str]) -> list[tuple[int, int]]:
    out = []
    for spec in specs:
        try:
            uav, rnd = spec.split(":")
            out.append((int(uav), int(rnd)))
        except ValueError:
            raise PlannerError(f"--fail {spec!r}: expected UAV:ROUND, e.g. 5:40") from None
    return out


def _reference(run: Run) -> dict[str, Any]:
    try:
        from planner.core.baselines import reference
    except ImportError as exc:  # pragma: no cover - depends on the baselines work
        raise ReferenceUnavailableError(
            f"--reference needs planner.core.baselines.reference.solve_reference, "
            f"not available: {exc}"
        ) from None
    if not hasattr(reference, "solve_reference"):  # pragma: no cover
        raise ReferenceUnavailableError("planner.core.baselines.reference has no solve_reference")
    res = reference.solve_reference(run.problem, seed=0)
    return {
        "gdop_m": float(res.gdop_m),
        "cost": float(res.cost),
        "x": [float(v) for v in res.x],
        "message": str(getattr(res, "message", "")),
    }


def plan_report(
    scenario: Scenario, run: Run, *, link_loss: float, seed: int, wall_s: float
) -> dict[str, Any]:
    """The JSON of ``parallax plan`` (see docs/dsspa.md)."""
    res = run.result
    problem = run.problem
    x = res.x if res.x is not None else res.states[min(res.alive)].x
    positions = problem.positions(x)
    ids = tuple(sorted(positions))
    pos = np.array([positions[i] for i in ids])
    sigmas = np.array([problem.sigma_by_id[i] for i in ids])
    axis = problem.formation.basis[:, 2]
    gdop_m = gdop.network_gdop(pos, scenario.target_enu_m, sigmas, scenario.error_model, axis)
    bound_m = gdop.gdop_bound(pos, scenario.target_enu_m, sigmas, scenario.error_model, axis)
    closest, _, _ = fm.min_separation(pos)
    lowest = res.states[min(res.alive)]
    uavs = planfile.uavs_json(scenario, problem.formation, positions)
    for u in uavs:
        u["sigma_rad"] = problem.sigma_by_id[u["id"]]
    return {
        "scenario": scenario.name,
        "objective": problem.objective,
        "form": problem.form,
        "transit_weight": problem.transit_weight,
        "converged": res.converged,
        "status": res.message,
        "rounds": res.rounds,
        "first_converged_round": res.first_converged,
        "commit_round": res.commit_round,
        "disagreement": res.disagreement,
        "x": [float(v) for v in x],
        "x_running_average": None if lowest.x_avg is None else [float(v) for v in lowest.x_avg],
        "gdop_m": gdop_m,
        "gdop_bound_m": bound_m,
        "cost": problem.global_cost(x),
        "closest_pair_m": closest,
        "min_separation_m": scenario.min_separation_m,
        **planfile.scenario_json(scenario, problem.formation),
        "uavs": uavs,
        "alive": list(res.alive),
        "link_loss": link_loss,
        "seed": seed,
        "messages": res.messages,
        "wall_s": wall_s,
    }


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if args.link_loss is not None and not 0.0 <= args.link_loss < 1.0:
        raise PlannerError(f"--link-loss must be in [0, 1), got {args.link_loss}")
    failures = _failures(args.fail)
    seed = scenario.dsspa.seed if args.seed is None else args.seed
    loss = (
        args.link_loss
        if args.link_loss is not None
        else (scenario.comm.drop_probability if scenario.comm else 0.0)
    )

    def progress(t: int, n_conv: int, n_comm: int, dis: float) -> None:
        print(
            f"round {t:>5}: {n_conv:>4}/{len(scenario.uavs)} converged, {n_comm:>4} committed, "
            f"disagreement {dis:.3e}",
            file=sys.stderr,
            flush=True,
        )

    t0 = time.perf_counter()
    result = run_scenario(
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
        progress=None if args.quiet else progress,
    )
    wall = time.perf_counter() - t0
    report = plan_report(scenario, result, link_loss=loss, seed=seed, wall_s=wall)
    if args.reference:
        ref = _reference(result)
        ref["dsspa_over_reference"] = report["gdop_m"] / ref["gdop_m"]
        report["reference"] = ref
    res = result.result
    print(
        f"scenario {scenario.name}: objective {report['objective']}, "
        f"{len(scenario.uavs)} UAVs, link loss {loss:g}, seed {seed}"
    )
    ref_name = "the plan" if res.converged else f"UAV {min(res.alive)}'s estimate"
    print(
        f"{res.message} after {res.rounds} rounds "
        f"(first convergence round {res.first_converged}, commit round {res.commit_round}); "
        f"max node distance to {ref_name} {res.disagreement:.2e}; wall {wall:.2f} s"
    )
    for q, layer in enumerate(report["layers"]):
        rho, phi = report["x"][2 * q], report["x"][2 * q + 1]
        print(
            f"  layer {q}: rho = {rho:.3f} m (bounds {layer['rho_lo_m']:.2f}.."
            f"{layer['rho_hi_m']:.2f}), rotation = {math.degrees(phi):.4f} deg"
        )
    print(
        f"network GDOP {report['gdop_m']:.3f} m; physical bound {report['gdop_bound_m']:.3f} m; "
        f"closest pair {report['closest_pair_m']:.2f} m"
    )
    if "reference" in report:
        ref = report["reference"]
        print(
            f"centralised reference GDOP {ref['gdop_m']:.3f} m "
            f"(DSSPA / reference = {ref['dsspa_over_reference']:.6f})"
        )
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")
    return 0 if res.converged else 1

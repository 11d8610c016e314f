"""``parallax check SCENARIO [--json FILE]``: validate a scenario, show its closed-form optimum."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from planner.core import formation as fm
from planner.core import gdop
from planner.plan.document import frame_json, layers_of, uavs_of
from planner.scenario import Scenario, build_formation, load_scenario


def configure(p: argparse.ArgumentParser) -> None:
    p.description = __doc__
    p.add_argument("scenario", type=Path, help="scenario TOML file")
    p.add_argument("--json", type=Path, metavar="FILE", help="also write the report as JSON")
    p.set_defaults(func=run)


def check_report(scenario: Scenario) -> dict[str, Any]:
    """The report of ``parallax check`` as a JSON-ready dict (its ``paper_optimum`` is a
    plan that ``parallax upload`` and ``parallax preview`` accept)."""
    formation = build_formation(scenario)
    current = scenario.initial_positions()
    x = fm.paper_optimum(formation, current)
    positions = fm.order_slots_for_uavs(formation, x, current)
    ids = tuple(sorted(positions))
    fm.check_separation(np.array([positions[i] for i in ids]), ids, scenario.min_separation_m)
    gdop_m, bound_m = gdop.gdop_and_bound(
        positions,
        scenario.sigmas(),
        scenario.target_enu_m,
        scenario.error_model,
        formation.basis[:, 2],
    )
    sep, _, _ = fm.min_separation(np.array([positions[i] for i in ids]))
    frame = frame_json(
        scenario.origin,
        scenario.target_enu_m,
        scenario.layer_axis,
        scenario.error_model,
        layers_of(formation),
    )
    uavs = uavs_of(scenario.origin, formation, positions, scenario.sigmas())
    return {
        "scenario": scenario.name,
        **frame,
        "safe_separation_m": scenario.safe_separation_m,
        "baseline_m": scenario.baseline_m,
        "min_separation_m": scenario.min_separation_m,
        "paper_optimum": {
            "x": [float(v) for v in x],
            "uavs": [u.to_json() for u in uavs],
            "gdop_m": gdop_m,
            "closest_pair_m": sep,
        },
        "gdop_bound_m": bound_m,
    }


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    report = check_report(scenario)
    print(
        f"scenario {report['scenario']}: valid ({len(scenario.uavs)} UAVs, "
        f"{len(report['layers'])} layers, axis {report['layer_axis']}, "
        f"error model {report['error_model']})"
    )
    print(
        f"target ENU {np.round(report['target_enu_m'], 3).tolist()} m; "
        f"ΔH = {scenario.safe_separation_m:g} m, l = {scenario.baseline_m:g} m"
    )
    print(" layer  offset_m   UAVs  rho_lo_m  rho_hi_m  ids")
    for layer in report["layers"]:
        print(
            f" {layer['index']:>5}  {layer['offset_m']:>8.1f}  {len(layer['uav_ids']):>5}  "
            f"{layer['rho_lo_m']:>8.2f}  {layer['rho_hi_m']:>8.2f}  {layer['uav_ids']}"
        )
    opt = report["paper_optimum"]
    print("paper objective, closed-form optimum (every ring at rho_lo):")
    for q in range(len(report["layers"])):
        rho, phi = opt["x"][2 * q], opt["x"][2 * q + 1]
        print(f"  layer {q}: rho = {rho:.2f} m, rotation = {math.degrees(phi):.3f} deg")
    for u in opt["uavs"]:
        e, n, up = u["enu_m"]
        print(
            f"  UAV {u['id']:>3} layer {u['layer']}  ENU ({e:10.1f}, {n:10.1f}, {up:10.1f})  "
            f"lat {u['lat_deg']:.7f} lon {u['lon_deg']:.7f} alt {u['alt_m']:.1f} m"
        )
    print(
        f"network GDOP {opt['gdop_m']:.3f} m; physical bound {report['gdop_bound_m']:.3f} m; "
        f"closest pair {opt['closest_pair_m']:.2f} m"
    )
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")
    return 0

"""``parallax preview``: the ground-station view of a formation (see docs/preview.md).

    parallax preview --scenario FILE --connect tcp/127.0.0.1:PORT [--out DIR]
    parallax preview --scenario FILE --plan PLAN.json --out DIR      (offline)

Live, it joins the mission's Zenoh mesh without taking part, shows the consensus each
second and, once every member has committed the same plan, prints it. ``--out`` writes
the plan's pictures and one QGroundControl ``.plan`` file per vehicle.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from planner.commands.node import read_key
from planner.errors import ScenarioError
from planner.plan.read import load_plan
from planner.scenario import load_scenario


def configure(p: argparse.ArgumentParser) -> None:
    p.description = __doc__
    p.add_argument("--scenario", type=Path, required=True, metavar="FILE")
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help="Zenoh endpoint of a node (e.g. the swarm's seed); repeatable",
    )
    p.add_argument("--plan", type=Path, metavar="PLAN.json", help="offline: draw this plan")
    p.add_argument("--key-file", type=Path, metavar="FILE", help="mission key (hex)")
    p.add_argument("--out", type=Path, metavar="DIR", help="write pictures and .plan files")
    p.add_argument("--timeout", type=float, default=120.0, metavar="S")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from planner.apps import preview

    scenario = load_scenario(args.scenario)
    if args.plan is not None:
        plan = preview.check_previewable(load_plan(args.plan))
        print(preview.describe_plan(plan))
        if args.out is not None:
            for path in preview.write_outputs(scenario, plan, args.out):
                print(f"wrote {path}")
        return 0
    if not args.connect:
        raise ScenarioError("--connect", "give a node's Zenoh endpoint (or --plan for offline)")
    return preview.run_live(
        scenario,
        connect=args.connect,
        key=read_key(args.key_file),
        timeout_s=args.timeout,
        out=args.out,
    )

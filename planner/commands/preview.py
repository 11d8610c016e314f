"""parallax preview: the ground-station view of a formation (see docs/preview.md).

    parallax preview --scenario FILE --connect tcp/127.0.0.1:PORT [--serve] [--out DIR]
    parallax preview [--scenario FILE] --plan PLAN.json [--serve] [--out DIR]   (offline)

Live, it joins the mission's Zenoh mesh without taking part, shows the consensus and,
once every member has committed the same plan, prints it. --out writes the plan's
pictures and one QGroundControl .plan file per vehicle. --serve serves a web page (the
map, statuses, consensus, side view, downloads) on 127.0.0.1:8080 until Ctrl-C.

A plan file may be the JSON of parallax plan, a node's stored plan, parallax swarm
--json's summary or parallax check --json's report; with --scenario it must be of that
scenario (mission name, UAV ids, number of layers).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from planner.commands.node import read_key
from planner.errors import ScenarioError
from planner.plan.against import check_plan_matches
from planner.plan.read import load_plan
from planner.scenario import load_scenario

DEFAULT_SERVE = "127.0.0.1:8080"


def configure(p: argparse.ArgumentParser) -> None:
    p.description = __doc__
    p.add_argument(
        "--scenario",
        type=Path,
        metavar="FILE",
        help="scenario TOML (required live; offline it adds the UAVs' starts and transits)",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help="Zenoh endpoint of a node (e.g. the swarm's seed); repeatable",
    )
    p.add_argument("--plan", type=Path, metavar="PLAN.json", help="offline: show this plan file")
    p.add_argument("--key-file", type=Path, metavar="FILE", help="mission key (hex), if signed")
    p.add_argument("--out", type=Path, metavar="DIR", help="write pictures and .plan files here")
    p.add_argument(
        "--timeout",
        type=float,
        default=120.0,
        metavar="S",
        help="live, without --serve: give up when no plan is committed within S seconds",
    )
    p.add_argument(
        "--serve",
        nargs="?",
        const=DEFAULT_SERVE,
        metavar="HOST:PORT",
        help=f"serve the web page (default address {DEFAULT_SERVE}; port 0 picks a free one)",
    )
    p.add_argument(
        "--tiles",
        metavar="URL",
        help="map tiles for the page, e.g. http://127.0.0.1:8081/{z}/{x}/{y}.png (an offline "
        "tile server); none: a scaled grid",
    )
    p.add_argument(
        "--tiles-attribution", default="", metavar="TEXT", help="credit shown with the tiles"
    )
    p.add_argument(
        "--allow-non-loopback",
        action="store_true",
        help="let --serve listen on an address other than loopback (the page has no login)",
    )
    p.set_defaults(func=run)


def _web(args: argparse.Namespace) -> object | None:
    from planner.apps.preview import WebOptions

    if args.tiles is not None and not all(k in args.tiles for k in ("{z}", "{x}", "{y}")):
        raise ScenarioError(
            "--tiles", f"expected a URL template with {{z}}, {{x}} and {{y}}, got {args.tiles!r}"
        )
    if args.serve is None:
        if args.tiles is not None:
            raise ScenarioError("--tiles", "is for the web page: add --serve")
        return None
    from planner.apps.web.server import parse_address

    host, port = parse_address(args.serve, allow_non_loopback=args.allow_non_loopback)
    return WebOptions(host, port, args.tiles, args.tiles_attribution)


def run(args: argparse.Namespace) -> int:
    from planner.apps import preview

    web = _web(args)
    scenario = None if args.scenario is None else load_scenario(args.scenario)
    if args.plan is not None:
        plan = preview.check_previewable(load_plan(args.plan))
        if scenario is not None:
            check_plan_matches(plan, scenario)
        print(preview.describe_plan(plan))
        if args.out is not None:
            for path in preview.write_outputs(scenario, plan, args.out):
                print(f"wrote {path}")
        if web is not None:
            note = f"from {args.plan.name}"
            return preview.serve_offline(plan, scenario, web, note=note, show=_stderr)
        return 0
    if scenario is None:
        raise ScenarioError("--scenario", "is required to watch a formation live (or give --plan)")
    if not args.connect:
        raise ScenarioError("--connect", "give a node's Zenoh endpoint (or --plan for offline)")
    return preview.run_live(
        scenario,
        connect=args.connect,
        key=read_key(args.key_file),
        timeout_s=args.timeout,
        out=args.out,
        web=web,
        show=print if web is None else _stderr,
    )


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)

"""``parallax upload``: upload one UAV's mission from a plan file, read it back, compare.

Exit status: 0 only when the mission read back matches the one built; 1 on a vehicle
or protocol failure (no heartbeat, NACK, timeout, mismatch), with the reason on stderr;
2 on a bad plan or argument.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from links.mavlink.backends import BACKENDS, open_vehicle
from links.mavlink.errors import MavlinkError
from links.mavlink.link import upload_and_verify
from links.mavlink.protocol import Timeouts
from planner.plan.mission import ALTITUDE_FRAMES, build_mission
from planner.plan.read import load_plan


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def configure(p: argparse.ArgumentParser) -> None:
    p.description = __doc__
    p.add_argument("--vehicle", required=True, metavar="URL", help="e.g. udpout:127.0.0.1:14550")
    p.add_argument("--plan", required=True, type=Path, metavar="PLAN.json", help="plan JSON")
    p.add_argument("--id", required=True, type=int, metavar="N", help="UAV id in the plan")
    p.add_argument("--backend", choices=BACKENDS, default="pymavlink", help="MAVLink library")
    p.add_argument(
        "--altitude-frame",
        choices=tuple(ALTITUDE_FRAMES),
        default="relative",
        help="mission altitudes relative to home or AMSL",
    )
    p.add_argument(
        "--timeout",
        type=_positive,
        default=10.0,
        metavar="S",
        help="wait for heartbeat, position and home, seconds each (default 10)",
    )
    p.add_argument("--target-system", type=int, metavar="SYSID", help="only this system id")
    p.add_argument(
        "--takeoff",
        choices=("auto", "yes", "no"),
        default="auto",
        help="first item NAV_TAKEOFF (yes), NAV_WAYPOINT (no), or by height above home",
    )
    p.add_argument(
        "--loiter-radius",
        type=float,
        default=0.0,
        metavar="M",
        help="radius of the final loiter (0: the autopilot's own)",
    )
    p.add_argument("--qgc", type=Path, metavar="FILE", help="also write a QGroundControl .plan")
    p.add_argument("--start", action="store_true", help="arm and start the mission afterwards")
    g = p.add_argument_group("mission protocol timing (pymavlink backend)")
    g.add_argument(
        "--count-timeout",
        type=_positive,
        default=1.5,
        metavar="S",
        help="wait for the first request after MISSION_COUNT",
    )
    g.add_argument(
        "--item-timeout",
        type=_positive,
        default=0.25,
        metavar="S",
        help="wait for each next request",
    )
    g.add_argument("--retries", type=int, default=5, metavar="N", help="resends before giving up")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    plan = load_plan(args.plan)
    uav = plan.uav(args.id)
    timeouts = Timeouts(args.count_timeout, args.item_timeout, args.retries)
    takeoff = {"auto": None, "yes": True, "no": False}[args.takeoff]
    t0 = time.monotonic()
    try:
        link = open_vehicle(
            args.vehicle,
            args.backend,
            heartbeat_timeout_s=args.timeout,
            timeouts=timeouts,
            target_system=args.target_system,
        )
        try:
            info = link.info
            print(
                f"vehicle: system {info.system_id} component {info.component_id} "
                f"({info.autopilot.value}) via {args.backend}"
            )
            position = link.position(args.timeout)
            home = link.home(args.timeout)
            items = build_mission(
                uav,
                position,
                home,
                altitude_frame=args.altitude_frame,
                takeoff=takeoff,
                loiter_radius_m=args.loiter_radius,
            )
            if args.qgc is not None:
                from planner.plan.qgc import write_plan

                write_plan(args.qgc, items, home, autopilot=info.autopilot)
                print(f"wrote {args.qgc}")
            got = upload_and_verify(link, items)
            for item in got:
                print(f"  {item.describe()}")
            print(
                f"UAV {uav.id}: {len(got)} items uploaded and read back identical "
                f"in {time.monotonic() - t0:.2f} s"
            )
            if args.start:
                link.start_mission()
                print(f"UAV {uav.id}: mission started")
        finally:
            link.close()
    except MavlinkError as exc:
        print(f"parallax upload: error: UAV {uav.id} at {args.vehicle}: {exc}", file=sys.stderr)
        return 1
    return 0

"""``parallax upload``: upload one UAV's mission from a plan file, read it back, compare.

Exit status: 0 only when the mission read back matches the one built; 1 on a vehicle
or protocol failure (no heartbeat, no fix, NACK, timeout, deadline, link closed,
mismatch), with the reason on stderr in one line; 2 on a bad plan or argument
(connection URL included).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from links.mavlink.backends import BACKENDS, open_vehicle
from links.mavlink.errors import MavlinkError, UrlError
from links.mavlink.identity import Identity
from links.mavlink.link import VehicleLink, upload_and_verify
from links.mavlink.timing import Timeouts
from links.mavlink.urls import check_bind, parse_url
from planner.errors import ScenarioError
from planner.plan.document import Plan, PlanUav
from planner.plan.mission import (
    ALTITUDE_FRAMES,
    Heading,
    build_mission,
    resolve_altitude_frame,
    target_geodetic,
)
from planner.plan.read import load_plan


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def _mav_id(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 255:
        raise argparse.ArgumentTypeError(f"{text!r} is not a MAVLink id (1..255)")
    return int(text)


def add_vehicle_options(p: argparse.ArgumentParser) -> None:
    """The options ``parallax upload`` shares with ``parallax node``: identity, readiness,
    heading."""
    p.add_argument(
        "--source-system",
        type=_mav_id,
        metavar="SYSID",
        help="our MAVLink system id (default: the vehicle's, as a companion computer)",
    )
    p.add_argument(
        "--source-component",
        type=_mav_id,
        metavar="COMPID",
        help="our MAVLink component id (default 191, MAV_COMP_ID_ONBOARD_COMPUTER)",
    )
    p.add_argument(
        "--ready-timeout",
        dest="ready_timeout_s",
        type=_positive,
        metavar="S",
        help="wait for a 3D fix, a healthy estimator and home, seconds (default 120)",
    )
    p.add_argument(
        "--heading",
        metavar="H",
        help="yaw at the slot: hold (default: keep heading), target (face the target), "
        "or degrees from true north",
    )
    p.add_argument(
        "--boresight",
        dest="boresight_deg",
        type=float,
        metavar="DEG",
        help="the bearing sensor's boresight, degrees clockwise from the nose (default 0)",
    )


def configure(p: argparse.ArgumentParser) -> None:
    p.description = __doc__
    p.add_argument(
        "--vehicle",
        required=True,
        metavar="URL",
        help="e.g. tcp:127.0.0.1:5760, udpin:127.0.0.1:14540, /dev/ttyAMA0,921600",
    )
    p.add_argument("--plan", required=True, type=Path, metavar="PLAN.json", help="plan JSON")
    p.add_argument("--id", required=True, type=int, metavar="N", help="UAV id in the plan")
    p.add_argument("--backend", choices=BACKENDS, default="pymavlink", help="MAVLink library")
    p.add_argument(
        "--altitude-frame",
        choices=(*ALTITUDE_FRAMES, "auto"),
        default="auto",
        help="relative (to home), amsl, or auto: amsl for PX4 (it resets home when it "
        "arms), relative otherwise (default)",
    )
    p.add_argument(
        "--timeout",
        type=_positive,
        default=10.0,
        metavar="S",
        help="wait for the vehicle's heartbeat, seconds (default 10)",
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
    p.add_argument(
        "--allow-non-loopback",
        action="store_true",
        help="let a listening URL bind every interface (udpin:0.0.0.0:…)",
    )
    add_vehicle_options(p)
    g = p.add_argument_group("mission protocol timing")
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
    g.add_argument(
        "--deadline",
        type=_positive,
        metavar="S",
        help="overall deadline of each transfer (default (count + items × item timeout) × "
        "(retries + 1)); both backends",
    )
    p.set_defaults(func=run)


def identity_of(source_system: int | None, source_component: int | None) -> Identity:
    """The identity the flags ask for (default: the vehicle's companion computer)."""
    if source_component is None:
        return Identity(source_system)
    return Identity(source_system, source_component)


def run(args: argparse.Namespace) -> int:
    plan = load_plan(args.plan)
    uav = plan.uav(args.id)
    try:
        check_bind(parse_url(args.vehicle), allow_all_interfaces=args.allow_non_loopback)
        timeouts = Timeouts(args.count_timeout, args.item_timeout, args.retries, args.deadline)
    except UrlError as exc:
        raise ScenarioError("--vehicle", str(exc)) from None
    except ValueError as exc:
        raise ScenarioError("timing", str(exc)) from None
    heading = Heading.parse(args.heading or "hold", args.boresight_deg or 0.0)
    t0 = time.monotonic()
    try:
        link = open_vehicle(
            args.vehicle,
            args.backend,
            heartbeat_timeout_s=args.timeout,
            timeouts=timeouts,
            target_system=args.target_system,
            identity=identity_of(args.source_system, args.source_component),
            allow_all_interfaces=args.allow_non_loopback,
        )
        try:
            _upload(link, args, plan, uav, heading, t0)
        finally:
            link.close()
    except MavlinkError as exc:
        print(f"parallax upload: error: UAV {uav.id} at {args.vehicle}: {exc}", file=sys.stderr)
        return 1
    return 0


def _upload(
    link: VehicleLink,
    args: argparse.Namespace,
    plan: Plan,
    uav: PlanUav,
    heading: Heading,
    t0: float,
) -> None:
    """Wait for the fix, build, (export,) upload and verify, (start)."""
    info = link.info
    print(
        f"vehicle: system {info.system_id} component {info.component_id} "
        f"({info.autopilot.value}) via {args.backend}",
        flush=True,
    )
    position, home = link.wait_ready(
        args.ready_timeout_s or 120.0,
        lambda line: print(f"UAV {uav.id}: {line}", file=sys.stderr, flush=True),
    )
    items = build_mission(
        uav,
        position,
        home,
        altitude_frame=resolve_altitude_frame(args.altitude_frame, info.autopilot),
        takeoff={"auto": None, "yes": True, "no": False}[args.takeoff],
        loiter_radius_m=args.loiter_radius,
        heading=heading,
        target=target_geodetic(plan.target_enu_m, plan.origin),
        autopilot=info.autopilot,
    )
    if args.qgc is not None:
        from planner.plan.qgc import write_plan

        write_plan(args.qgc, items, home, autopilot=info.autopilot)
        print(f"wrote {args.qgc}")
    t_up = time.monotonic()
    got = upload_and_verify(link, items)
    for item in got:
        print(f"  {item.describe()}")
    print(
        f"UAV {uav.id}: {len(got)} items uploaded and read back identical "
        f"in {time.monotonic() - t0:.2f} s (upload and read-back {time.monotonic() - t_up:.2f} s)"
    )
    if args.start:
        link.start_mission()
        print(f"UAV {uav.id}: mission started")

"""``parallax mock-vehicle``: a mock MAVLink 2 vehicle on a UDP or TCP socket or a
serial device.

Speaks heartbeat (component 1), GLOBAL_POSITION_INT, GPS_RAW_INT, EKF_STATUS_REPORT
(ArduPilot), HOME_POSITION, commands and the full mission protocol, as ArduPilot or PX4
would, with injectable faults (lost messages, NACKs, delays, silence, misbehaving
requests, a lying read-back count, a link that ends). Prints one line
``listening on URL (connect with CLIENT_URL)`` once bound (port 0 picks a free port),
then serves until SIGINT or SIGTERM. Exit status: 0 when stopped, 2 on a bad argument.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from links.mavlink.codec import enum_value
from links.mavlink.errors import MavlinkError
from links.mavlink.mock.config import HANG_UPS, REQUEST_PATTERNS, Faults, MockConfig, Persona
from links.mavlink.mock.endpoint import MockVehicle


def _home(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--home {text!r}: expected LAT,LON,ALT") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"--home {text!r}: latitude/longitude out of range")
    return lat, lon, alt


def _probability(text: str) -> float:
    try:
        p = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 <= p < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be in [0, 1)")
    return p


def _nack(text: str) -> int:
    if text.isdigit():
        return int(text)
    try:
        return enum_value("MAV_MISSION_RESULT", text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def configure(p: argparse.ArgumentParser) -> None:
    p.description = __doc__
    p.add_argument(
        "--listen",
        required=True,
        metavar="URL",
        help="udpin:HOST:PORT or tcpin:HOST:PORT (or udpout:HOST:PORT to send to a listening "
        "GCS, or a serial device /dev/ttyX[,BAUD])",
    )
    p.add_argument("--sysid", type=int, default=1, metavar="N", help="MAVLink system id")
    p.add_argument(
        "--autopilot", choices=("ardupilot", "px4"), default="px4", help="which one to imitate"
    )
    p.add_argument(
        "--home",
        type=_home,
        default=(47.397742, 8.545594, 488.0),
        metavar="LAT,LON,ALT",
        help="home and start position: degrees, metres AMSL (default: 47.397742,8.545594,488)",
    )
    p.add_argument(
        "--lose-requests",
        type=_probability,
        default=0.0,
        metavar="P",
        help="fault: lose each item request (sent in an upload, received in a read-back) "
        "with probability P",
    )
    p.add_argument(
        "--lose-items",
        type=_probability,
        default=0.0,
        metavar="P",
        help="fault: lose each mission item (received in an upload, sent in a read-back) "
        "with probability P",
    )
    p.add_argument("--nack", type=_nack, metavar="RESULT", help="e.g. MAV_MISSION_NO_SPACE")
    p.add_argument(
        "--delay",
        type=float,
        default=0.0,
        metavar="S",
        help="fault: delay every mission-protocol reply by S seconds",
    )
    p.add_argument("--no-answer", action="store_true", help="ignore the mission protocol")
    p.add_argument(
        "--requests",
        choices=REQUEST_PATTERNS,
        default="normal",
        help="ask for items in order, item 0 forever (repeat), or 0,1,0,1 (cycle)",
    )
    p.add_argument("--readback-count", type=int, metavar="N", help="claim N items on read-back")
    p.add_argument(
        "--hang-up", choices=HANG_UPS, help="end a TCP link (EOF or reset) when a transfer begins"
    )
    p.add_argument(
        "--fix-after", type=float, default=0.0, metavar="S", help="no GPS fix for S seconds"
    )
    p.add_argument(
        "--drift-before-fix",
        action="store_true",
        help="before the fix, report a position drifting near (0, 0), as ArduPlane does",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the injected faults")
    p.add_argument("--speed", type=float, default=12.0, metavar="M/S", help="horizontal speed")
    p.add_argument("--climb", type=float, default=3.0, metavar="M/S", help="vertical speed")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    lat, lon, alt = args.home
    try:
        config = MockConfig(
            sysid=args.sysid,
            persona=Persona.named(args.autopilot),
            home_lat_deg=lat,
            home_lon_deg=lon,
            home_alt_m=alt,
            faults=Faults(
                lose_requests=args.lose_requests,
                lose_items=args.lose_items,
                nack=args.nack,
                delay_s=args.delay,
                no_answer=args.no_answer,
                requests=args.requests,
                readback_count=args.readback_count,
                hang_up=args.hang_up,
                seed=args.seed,
            ),
            speed_h_mps=args.speed,
            speed_v_mps=args.climb,
            position_fix_after_s=args.fix_after,
            drift_before_fix=args.drift_before_fix,
        )
        mock = MockVehicle(args.listen, config).open()
    except (ValueError, MavlinkError) as exc:
        print(f"parallax mock-vehicle: error: {exc}", file=sys.stderr, flush=True)
        return 2
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    client = mock.bound_url if mock.bound_url.scheme == "serial" else mock.client_url
    print(
        f"mock vehicle sysid {args.sysid} ({args.autopilot}) listening on {mock.bound_url} "
        f"(connect with {client})",
        flush=True,
    )
    try:
        mock.serve(stop)
    finally:
        mock.stop()
        for s, h in old.items():
            signal.signal(s, h)
    print("mock vehicle stopped", flush=True)
    return 0

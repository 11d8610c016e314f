"""``parallax emitter --scenario FILE --connect EP [--emitter E,N,U[,VE,VN,VU]] …``: a
hidden emitter and a simulated direction-finding receiver on every UAV."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from planner.apps.emitter import parse_emitter
from planner.commands.node import read_key
from planner.errors import ScenarioError
from planner.scenario import load_scenario


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario",
        type=Path,
        required=True,
        metavar="FILE",
        help="scenario TOML with a [localisation] section",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help="a node's Zenoh endpoint (repeat for more)",
    )
    p.add_argument(
        "--emitter",
        metavar="E,N,U[,VE,VN,VU]",
        help="the true emitter (default: [localisation.simulator])",
    )
    p.add_argument(
        "--rate",
        type=float,
        metavar="HZ",
        help="bearings per second and UAV (default: [localisation].sensor_rate_hz)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--key-file", type=Path, metavar="FILE", help="mission key (hex), if signed")
    p.add_argument(
        "--t0",
        type=float,
        metavar="UNIX_S",
        help="formation-clock time at which the emitter is at E,N,U (default: now)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from planner.apps.emitter import EmitterOptions, run_emitter

    scenario = load_scenario(args.scenario)
    if not args.connect:
        raise ScenarioError("--connect", "give a node's Zenoh endpoint")
    from links.mesh.errors import MeshConfigError, MeshError
    from links.mesh.zenoh_bus import zenoh_config

    try:
        zenoh_config(connect=list(args.connect))
    except MeshConfigError as exc:
        raise ScenarioError("--connect", str(exc)) from None
    if args.rate is not None and not (0 < args.rate <= 100):
        raise ScenarioError("--rate", f"must be in (0, 100] Hz, got {args.rate}")
    stopped = []
    signal.signal(signal.SIGTERM, lambda *_: stopped.append(1))
    opts = EmitterOptions(
        connect=tuple(args.connect),
        key=read_key(args.key_file),
        emitter=None if args.emitter is None else parse_emitter(args.emitter),
        rate_hz=args.rate,
        seed=args.seed,
        duration_s=args.duration,
        t0_s=args.t0,
    )
    try:
        sent = run_emitter(scenario, opts, stop=lambda: bool(stopped))
    except KeyboardInterrupt:
        return 0
    except MeshError as exc:
        print(f"parallax emitter: error: {exc}", file=sys.stderr)
        return 1
    print(f"emitter: {sent} bearings published")
    return 0

"""``parallax swarm SCENARIO``: the local formation demo (see docs/demo.md).

Starts one planner node and one mock vehicle per UAV on loopback, shows the consensus
live, prints a summary and exits 0 only when every vehicle's mission was read back and
matched and every node committed the same plan.
"""

from __future__ import annotations

import argparse
import json
import secrets
import sys
from pathlib import Path

from planner.apps.swarm import SwarmOptions, describe, run_swarm


def _kill(text: str) -> tuple[int, float]:
    try:
        uid, after = text.split("@")
        return int(uid), float(after)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: use ID@SECONDS, e.g. 7@0.5") from None


def configure(p: argparse.ArgumentParser) -> None:
    p.description = __doc__
    p.add_argument("scenario", type=Path, help="scenario TOML")
    p.add_argument(
        "--objective",
        choices=("paper", "crlb"),
        help="override the scenario's [objective].name (default: the scenario's)",
    )
    p.add_argument(
        "--link-loss",
        type=float,
        metavar="P",
        help="simulated drop probability per link (default: the scenario's [comm])",
    )
    p.add_argument("--seed", type=int, help="seed of the simulated drops (default: the scenario's)")
    p.add_argument(
        "--key",
        action="store_true",
        help="sign messages with a fresh mission key (the default; kept for old scripts)",
    )
    p.add_argument(
        "--insecure",
        action="store_true",
        help="run without a mission key: anyone on the network could steer the formation",
    )
    p.add_argument(
        "--backend",
        choices=("pymavlink", "mavsdk"),
        default="pymavlink",
        help="MAVLink library of the nodes",
    )
    p.add_argument(
        "--autopilot",
        choices=("mixed", "ardupilot", "px4"),
        default="mixed",
        help="mock vehicles' persona; mixed: ArduPilot for odd ids, PX4 for even",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=180.0,
        metavar="S",
        help="give up when not every mission is verified within S seconds",
    )
    p.add_argument(
        "--round-timeout",
        type=float,
        default=2.0,
        metavar="S",
        help="each node waits this long for a round's messages",
    )
    _run_options(p)
    p.set_defaults(func=run)


def _run_options(p: argparse.ArgumentParser) -> None:
    """Faults, lingering, positions and where the results go."""
    p.add_argument(
        "--kill",
        type=_kill,
        action="append",
        default=[],
        metavar="ID@S",
        help="kill node ID S seconds after all joined (fault demo); repeatable",
    )
    p.add_argument(
        "--linger",
        type=float,
        default=0.0,
        metavar="S",
        help="keep the formation up S seconds after it finished (for a preview)",
    )
    p.add_argument(
        "--position",
        choices=("scenario", "vehicle"),
        default="scenario",
        help="plan from the scenario's start positions or the vehicles' own",
    )
    p.add_argument(
        "--workdir",
        type=Path,
        metavar="DIR",
        help="logs and stored plans here (default: a new temporary folder, printed)",
    )
    p.add_argument(
        "--emitter",
        metavar="E,N,U[,VE,VN,VU]",
        help="close the loop: a hidden emitter there (ENU m about the origin, m/s); the "
        "nodes measure its bearings, agree on it and re-plan (the scenario needs "
        "[localisation])",
    )
    p.add_argument(
        "--loop-duration",
        type=float,
        default=240.0,
        metavar="S",
        help="how long the closed loop runs after the first missions (default 240)",
    )
    p.add_argument("--json", type=Path, metavar="FILE", help="write the summary as JSON")


def run(args: argparse.Namespace) -> int:
    options = SwarmOptions(
        objective=args.objective,
        link_loss=args.link_loss,
        seed=args.seed,
        key_hex=None if args.insecure else secrets.token_hex(32),
        insecure=args.insecure,
        backend=args.backend,
        autopilot=args.autopilot,
        timeout_s=args.timeout,
        workdir=args.workdir,
        round_timeout_s=args.round_timeout,
        kill=tuple(args.kill),
        linger_s=args.linger,
        position_source=args.position,
        emitter=args.emitter,
        loop_s=args.loop_duration,
    )
    if args.emitter is not None:
        _check_loop(args)
    from planner.apps.terminal import LiveStatus

    with LiveStatus(sys.stderr) as status:
        result = run_swarm(args.scenario, options, report=status)
    print(describe(result))
    if args.json:
        args.json.write_text(json.dumps(result.to_json(), indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")
    return 0 if result.ok else 1


def _check_loop(args: argparse.Namespace) -> None:
    from planner.apps.emitter import parse_emitter
    from planner.errors import ScenarioError
    from planner.scenario import load_scenario

    parse_emitter(args.emitter)
    if load_scenario(args.scenario).localisation is None:
        raise ScenarioError("--emitter", "the scenario has no [localisation] section")
    if not args.loop_duration > 0:
        raise ScenarioError("--loop-duration", f"must be > 0, got {args.loop_duration}")

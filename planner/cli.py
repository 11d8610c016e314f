"""The ``parallax`` command line.

Each subcommand lives in its own module of :mod:`planner.commands` with a
``configure(parser)`` that adds its options and sets ``func`` (``args -> int`` exit
code). Only the module of the subcommand being run is imported, so ``parallax --help``
and a light command do not pay for the others' libraries (scipy, pymavlink, MAVSDK,
Zenoh, matplotlib).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from planner.errors import PlannerError

COMMANDS: dict[str, tuple[str, str]] = {
    "check": (
        "planner.commands.check",
        "validate a scenario; print its layers and the paper objective's closed-form optimum",
    ),
    "node": (
        "planner.commands.node",
        "run one UAV's onboard planner node",
    ),
    "swarm": (
        "planner.commands.swarm",
        "local formation demo: a node and a mock vehicle per UAV",
    ),
    "preview": (
        "planner.commands.preview",
        "ground-station view: watch the consensus, see the plan",
    ),
    "plan": (
        "planner.commands.plan",
        "plan the formation with DSSPA (all nodes simulated in-process)",
    ),
    "upload": (
        "planner.commands.upload",
        "upload a UAV's mission from a plan file to its vehicle, read back and compare",
    ),
    "mock-vehicle": (
        "planner.commands.mock_vehicle",
        "run a mock MAVLink vehicle",
    ),
    "experiments": (
        "planner.commands.experiments",
        "run the paper's three experiments with DSSPA, PSO and MA; write plots and a report",
    ),
}
"""Subcommand → (module, one-line help), in the order ``parallax --help`` lists them."""


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser; with ``argv``, only the subcommand it names is configured (imported)."""
    parser = argparse.ArgumentParser(
        prog="parallax",
        description="Distributed mission planner for bearing-only UAV formations.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    wanted = None if argv is None else next((a for a in argv if a in COMMANDS), "")
    for name, (module, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, formatter_class=argparse.RawDescriptionHelpFormatter)
        if wanted is None or name == wanted:
            importlib.import_module(module).configure(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args_in = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(args_in)
    args = parser.parse_args(args_in)
    try:
        return int(args.func(args))
    except PlannerError as exc:
        print(f"parallax {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

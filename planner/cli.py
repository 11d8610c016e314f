"""The ``parallax`` command line.

Each subcommand lives in its own module exposing ``register(subparsers)``; the module
adds its parser and sets ``func`` (``args -> int`` exit code) as the default.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from planner.errors import PlannerError

# Modules that register a subcommand, in the order ``parallax --help`` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "planner.commands.check",
    "planner.commands.node",
    "planner.commands.swarm",
    "planner.commands.preview",
    "planner.commands.plan",
    "planner.commands.upload",
    "planner.commands.mock_vehicle",
    "planner.commands.experiments",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="parallax",
        description="Distributed mission planner for bearing-only UAV formations.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except PlannerError as exc:
        print(f"parallax {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""The ``parallax`` command line.

Each subcommand lives in its own module of :mod:`planner.commands` with a
``configure(parser)`` that adds its options and sets ``func`` (``args -> int`` exit
code). Only the module of the subcommand being run is imported, so ``parallax --help``
and a light command do not pay for the others' libraries (scipy, pymavlink, MAVSDK,
Zenoh, matplotlib, aiohttp, rich).
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Sequence

from planner import __version__
from planner.errors import GeometryError, PlannerError, ScenarioError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_CODES = """\
exit status:
  0  ok: the command did what was asked
  1  runtime failure: it ran but did not succeed (no plan committed, a mission not
     verified, a vehicle did not answer, a file could not be written)
  2  bad input: a scenario, plan or configuration file or an option was refused
     (one line on stderr names the field and what was wrong); nothing was changed
  130  interrupted (Ctrl-C)"""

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
        "ground-station view: watch the consensus, see the plan, serve the web page",
    ),
    "emitter": (
        "planner.commands.emitter",
        "a hidden emitter: publish each UAV's noisy bearing of it (the closed loop's sensor)",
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

_ROLE = re.compile(r":(?:func|mod|class|meth|data|attr|exc|obj):`~?([^`]+)`")


def plain(text: str | None) -> str:
    """A docstring as help text: reST roles and literals shown as plain words."""
    if not text:
        return ""
    text = _ROLE.sub(
        lambda m: m.group(1).rsplit(".", 1)[-1] if "." in m.group(1) else m.group(1), text
    )
    return text.replace("``", "").strip()


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions as written (plain text, see :func:`plain`); every option's default
    shown after its help, unless the help already says it or there is none."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (
            "%(default)" in text
            or "default" in text
            or default is None
            or default is False
            or (isinstance(default, list) and not default)
            or default == argparse.SUPPRESS
            or action.option_strings == []
            or isinstance(action, argparse._HelpAction | argparse._VersionAction)
        ):
            return text
        return f"{text} (default: %(default)s)" if text else "(default: %(default)s)"


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser; with ``argv``, only the subcommand it names is configured (imported)."""
    parser = argparse.ArgumentParser(
        prog="parallax",
        description="Distributed mission planner for bearing-only UAV formations.",
        epilog=EXIT_CODES + "\n\nparallax COMMAND --help tells each command's options.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"parallax {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    wanted = None if argv is None else next((a for a in argv if a in COMMANDS), "")
    for name, (module, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, formatter_class=HelpFormatter, epilog=EXIT_CODES)
        if wanted is None or name == wanted:
            importlib.import_module(module).configure(p)
            p.description = plain(p.description)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args_in = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(args_in)
    args = parser.parse_args(args_in)
    where = f"parallax {args.command}"
    try:
        return int(args.func(args))
    except (ScenarioError, GeometryError) as exc:
        print(f"{where}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PlannerError as exc:
        print(f"{where}: error: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", EXIT_FAILED)
    except OSError as exc:
        name = f" {exc.filename}" if exc.filename else ""
        print(f"{where}: error:{name}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

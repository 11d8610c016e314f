"""``parallax node``: run one UAV's planner node (see docs/node.md, docs/deploy.md).

    parallax node --scenario FILE --id N [--listen EP] [--connect EP ...] [--vehicle URL]
    parallax node --config NODE.toml

As a service (systemd ``Type=notify``, sample unit in sitl_configs/systemd/): it
notifies readiness once its mesh is open, its phase as STATUS, pings the watchdog
(``WatchdogSec=``) and logs for journald when stderr is the journal (``--log-format``).
"""

from __future__ import annotations

import argparse
import asyncio
from pathlib import Path
from typing import TYPE_CHECKING, Any

from planner.config.node import CONFIG_KEYS, KEY_ENV, read_key, read_node_config
from planner.errors import ScenarioError
from planner.runtime.node import Node, NodeOptions
from planner.runtime.node.logs import LOG_FORMATS, configure_logging
from planner.scenario import Scenario, load_scenario

__all__ = ["KEY_ENV", "configure", "make_node", "options_from_args", "read_key", "read_node_config"]

if TYPE_CHECKING:
    from links.mavlink.link import VehicleLink
    from links.mesh.bus import Bus, MeshConfig

EXIT_CODES = """\
exit status:
  0  the node committed a plan (and, with a vehicle, uploaded and verified its mission;
     or, started again, resumed its stored plan or adopted the formation's) and was
     then stopped by SIGINT/SIGTERM
  1  runtime failure: no vehicle or no fix in time, peers missing, left out of the
     formation, upload refused or not verified (the reason is logged as an ERROR line)
  2  bad input: scenario, node configuration, option or vehicle URL, no mission key on
     non-loopback endpoints without --insecure (one line naming it)
  3  started again, it cannot rejoin: no majority took it back into a new epoch, or the
     formation committed a plan without it (one line; do not restart it:
     RestartPreventExitStatus=3)
  130  interrupted (Ctrl-C) before the node started"""
"""The node's exit statuses, shown by ``parallax node --help``."""


def _add_vehicle_arguments(p: argparse.ArgumentParser) -> None:
    from planner.commands.upload import add_vehicle_options

    p.add_argument(
        "--vehicle",
        metavar="URL",
        help="MAVLink URL of the autopilot (tcp:…, udpin:…, /dev/ttyAMA0,921600, udpin://…; "
        "default: none, plan without uploading)",
    )
    p.add_argument(
        "--backend",
        choices=("pymavlink", "mavsdk"),
        help=f"MAVLink library (default: {NodeOptions.backend})",
    )
    p.add_argument(
        "--altitude-frame",
        choices=("relative", "amsl", "auto"),
        help="mission altitudes: relative to home, amsl, or auto (amsl for PX4, relative "
        f"otherwise; default: {NodeOptions.altitude_frame})",
    )
    add_vehicle_options(p)


def configure(p: argparse.ArgumentParser) -> None:
    p.description = __doc__
    p.epilog = EXIT_CODES
    p.add_argument(
        "--config",
        type=Path,
        metavar="NODE.toml",
        help="node configuration file (flat TOML, the keys of these options); options given "
        "on the command line win",
    )
    p.add_argument("--scenario", type=Path, metavar="FILE", help="scenario TOML (required)")
    p.add_argument("--id", type=int, metavar="N", help="this UAV's id in the scenario (required)")
    p.add_argument(
        "--listen",
        action="append",
        metavar="EP",
        help="Zenoh endpoint to listen on (default tcp/127.0.0.1:0); repeatable",
    )
    p.add_argument(
        "--connect",
        action="append",
        metavar="EP",
        help="Zenoh endpoint of another member; repeatable",
    )
    _add_vehicle_arguments(p)
    p.add_argument(
        "--position",
        dest="position_source",
        choices=("scenario", "vehicle"),
        help="plan from the scenario's positions or the vehicle's "
        f"(default: {NodeOptions.position_source})",
    )
    p.add_argument(
        "--key-file",
        type=Path,
        metavar="FILE",
        help=f"mission key as hex (≥ 32 digits); or set ${KEY_ENV}",
    )
    p.add_argument(
        "--identity",
        type=Path,
        metavar="FILE",
        help="this member's Ed25519 private key, 64 hex digits (with --roster: every "
        "message is signed by its sender; default: none)",
    )
    p.add_argument(
        "--roster",
        type=Path,
        metavar="FILE",
        help='every member\'s public key, JSON {"<id>": "<hex>"} (default: none)',
    )
    p.add_argument(
        "--state-dir",
        type=Path,
        metavar="DIR",
        help=f"where the committed plan is stored (default: {NodeOptions.state_dir}/)",
    )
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
        "--join-timeout",
        dest="join_timeout_s",
        type=float,
        metavar="S",
        help=f"wait this long for the vehicle and the other members (default: "
        f"{NodeOptions.join_timeout_s:g} s)",
    )
    p.add_argument(
        "--round-timeout",
        dest="round_timeout_s",
        type=float,
        metavar="S",
        help=f"wait this long for a round's messages (default: {NodeOptions.round_timeout_s:g} s)",
    )
    p.add_argument(
        "--peer-timeout",
        dest="peer_timeout_s",
        type=float,
        metavar="S",
        help=f"a member silent this long is lost and the rest re-plan (default: "
        f"{NodeOptions.peer_timeout_s:g} s)",
    )
    p.add_argument(
        "--round-period",
        dest="round_period_s",
        type=float,
        metavar="S",
        help="least wall time per round (pacing); 0: as fast as messages arrive "
        f"(default: {NodeOptions.round_period_s:g})",
    )
    p.add_argument(
        "--max-rounds",
        type=int,
        metavar="N",
        help="round limit per epoch (default: the scenario's [dsspa].max_rounds)",
    )
    p.add_argument(
        "--zenoh-config",
        dest="zenoh_config_file",
        type=Path,
        metavar="JSON5",
        help="a Zenoh configuration file for the field (default: none; loopback endpoints)",
    )
    p.add_argument(
        "--allow-non-loopback",
        action="store_true",
        default=None,
        help="accept Zenoh endpoints that are not loopback and a vehicle URL on every "
        "interface (default: refused)",
    )
    p.add_argument(
        "--start-missions",
        dest="start_missions",
        action="store_true",
        default=None,
        help="start every uploaded mission (the closed loop's demo with mock vehicles; "
        "default: a pilot starts them)",
    )
    p.add_argument(
        "--insecure",
        action="store_true",
        default=None,
        help="run without a mission key on non-loopback endpoints (anyone on the network "
        "could then steer the formation; default: refused)",
    )
    p.add_argument(
        "--log-level",
        default="INFO",
        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
        help="log messages from this level on stderr",
    )
    p.add_argument(
        "--log-format",
        choices=LOG_FORMATS,
        help="text (timestamps), journal (no timestamps, syslog priorities), json (one "
        "object a line); auto (default): journal under journald, else text",
    )
    p.set_defaults(func=run)


def _identity(identity: Any, roster: Any) -> dict[str, Any]:
    """The member identity and the roster from their files (both, or neither)."""
    from links.mesh.errors import MeshConfigError
    from links.mesh.identity import read_identity, read_roster

    if (identity is None) != (roster is None):
        raise ScenarioError("--roster" if roster is None else "--identity", "give both or neither")
    if identity is None:
        return {}
    try:
        return {"identity": read_identity(Path(identity)), "roster": read_roster(Path(roster))}
    except MeshConfigError as exc:
        raise ScenarioError(exc.field, exc.reason) from None


def options_from_args(args: argparse.Namespace) -> tuple[Path, NodeOptions]:
    merged: dict[str, Any] = read_node_config(args.config) if args.config else {}
    for key in CONFIG_KEYS:
        value = getattr(args, key, None)
        if value is not None:
            merged[key] = value
    if "scenario" not in merged:
        raise ScenarioError("--scenario", "is required (or scenario in --config)")
    if "id" not in merged:
        raise ScenarioError("--id", "is required (or id in --config)")
    key = read_key(Path(merged.pop("key_file")) if "key_file" in merged else None)
    merged.update(_identity(merged.pop("identity", None), merged.pop("roster", None)))
    scenario_path = Path(merged.pop("scenario"))
    node_id = merged.pop("id")
    for k in ("listen", "connect"):
        if k in merged:
            merged[k] = tuple(merged[k])
    for k in ("state_dir", "zenoh_config_file"):
        if k in merged:
            merged[k] = Path(merged[k])
    for k in ("join_timeout_s", "round_timeout_s", "peer_timeout_s"):
        if k in merged and not merged[k] > 0:
            raise ScenarioError(k, f"must be > 0, got {merged[k]}")
    if merged.get("round_period_s", 0.0) < 0:
        raise ScenarioError("round_period_s", f"must be ≥ 0, got {merged['round_period_s']}")
    if "link_loss" in merged and not 0.0 <= merged["link_loss"] < 1.0:
        raise ScenarioError("link_loss", f"must be in [0, 1), got {merged['link_loss']}")
    if "identity" in merged:
        from links.mesh.identity import public_bytes

        if merged["roster"].get(node_id) != public_bytes(merged["identity"]):
            raise ScenarioError("--identity", f"is not the key the roster gives for UAV {node_id}")
    check_vehicle_options(merged)
    insecure = bool(merged.pop("insecure", False))
    if key is None and not insecure and _beyond_loopback(merged):
        raise ScenarioError(
            "--key-file",
            "a node on non-loopback endpoints needs a mission key (--key-file or "
            f"${KEY_ENV}); pass --insecure to run without one",
        )
    return scenario_path, NodeOptions(node_id=node_id, key=key, **merged)


def _beyond_loopback(merged: dict[str, Any]) -> bool:
    """Whether the node may talk beyond loopback: a Zenoh file, or endpoints allowed."""
    from links.mesh.endpoints import is_loopback_endpoint

    endpoints = [*merged.get("listen", ()), *merged.get("connect", ())]
    return (
        bool(merged.get("allow_non_loopback"))
        or merged.get("zenoh_config_file") is not None
        or not all(is_loopback_endpoint(ep) for ep in endpoints)
    )


def check_vehicle_options(merged: dict[str, Any]) -> None:
    """The vehicle's options, checked before anything is opened (bad input: status 2)."""
    from links.mavlink.errors import UrlError
    from links.mavlink.urls import check_bind, parse_url
    from planner.plan.mission import Heading

    if merged.get("vehicle") is not None:
        try:
            url = parse_url(merged["vehicle"])
            check_bind(url, allow_all_interfaces=bool(merged.get("allow_non_loopback")))
            if merged.get("backend") == "mavsdk":
                url.mavsdk()
        except UrlError as exc:
            raise ScenarioError("vehicle", str(exc)) from None
    if "ready_timeout_s" in merged and not merged["ready_timeout_s"] > 0:
        raise ScenarioError("ready_timeout_s", f"must be > 0, got {merged['ready_timeout_s']}")
    for key in ("source_system", "source_component"):
        if key in merged and not 1 <= merged[key] <= 255:
            raise ScenarioError(key, f"must be a MAVLink id 1..255, got {merged[key]}")
    frame = merged.get("altitude_frame", "auto")
    if frame not in ("relative", "amsl", "auto"):
        raise ScenarioError("altitude_frame", f"{frame!r} is not relative, amsl or auto")
    fmt = merged.get("log_format", "auto")
    if fmt not in LOG_FORMATS:
        raise ScenarioError("log_format", f"{fmt!r} is not one of {', '.join(LOG_FORMATS)}")
    Heading.parse(merged.get("heading", "hold"), merged.get("boresight_deg", 0.0))


def run(args: argparse.Namespace) -> int:
    scenario_path, options = options_from_args(args)
    configure_logging(options.node_id, args.log_level, options.log_format)
    scenario = load_scenario(scenario_path)
    node = make_node(scenario, options)
    return asyncio.run(node.run())


def make_node(scenario: Scenario, options: NodeOptions) -> Node:
    """A node wired to the real transports: a Zenoh peer session and, if given, MAVLink."""
    from links.mesh.zenoh_bus import ZenohBus, zenoh_config

    def bus_factory(config: MeshConfig) -> Bus:
        zconf = zenoh_config(
            listen=options.listen,
            connect=options.connect,
            allow_non_loopback=options.allow_non_loopback,
            config_file=options.zenoh_config_file,
        )
        return ZenohBus(config, zconf)

    vehicle_factory = None
    if options.vehicle is not None:
        from links.mavlink.backends import open_vehicle
        from planner.commands.upload import identity_of

        def vehicle_factory() -> VehicleLink:
            assert options.vehicle is not None
            return open_vehicle(
                options.vehicle,
                options.backend,
                heartbeat_timeout_s=options.join_timeout_s,
                identity=identity_of(options.source_system, options.source_component),
                allow_all_interfaces=options.allow_non_loopback,
            )

    return Node(scenario, options, bus_factory=bus_factory, vehicle_factory=vehicle_factory)

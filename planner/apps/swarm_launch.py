"""What the children of one demo run are started with: the options, the work directory,
the mission key and the members' identities, and the command lines of the mock vehicles
and the planner nodes (started in :mod:`planner.apps.swarm`)."""

from __future__ import annotations

import os
import re
import secrets
import socket
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from planner.apps.processes import ChildProcess
from planner.apps.swarm_result import persona
from planner.core.frames import enu_to_geodetic
from planner.errors import PlannerError, ScenarioError
from planner.scenario import Scenario, load_scenario

if TYPE_CHECKING:
    from planner.apps.swarm import Report

_LISTENING = re.compile(r"listening on (\S+) \(connect with (\S+)\)")
MAX_SYSID = 255


@dataclass
class SwarmOptions:
    objective: str | None = None
    link_loss: float | None = None
    seed: int | None = None
    key_hex: str | None = None  # None: a fresh key is made for the run (unless insecure)
    insecure: bool = False
    backend: str = "pymavlink"
    autopilot: str = "mixed"
    timeout_s: float = 180.0
    workdir: Path | None = None
    round_timeout_s: float = 2.0
    kill: tuple[tuple[int, float], ...] = ()  # (uav id, seconds after all joined)
    linger_s: float = 0.0  # keep the formation up this long after it finished
    position_source: str = "scenario"
    emitter: str | None = None  # E,N,U[,VE,VN,VU]: close the loop (docs/localisation.md)
    loop_s: float = 240.0  # how long the closed loop is watched


@dataclass(frozen=True)
class Launch:
    """What every child of one demo run is started with."""

    scenario: Scenario
    scenario_path: Path
    options: SwarmOptions
    workdir: Path
    state_dir: Path
    key: bytes | None
    key_file: Path | None
    env: dict[str, str]
    roster: dict[int, bytes] | None = None  # with identities in workdir/keys/
    py: tuple[str, ...] = (sys.executable, "-m", "planner.cli")

    def start(self, name: str, cmd: list[str]) -> ChildProcess:
        log = self.workdir / "logs" / f"{name}.log"
        return ChildProcess(name, [*self.py, *cmd], log, self.env)


def launch(scenario_path: Path, options: SwarmOptions) -> Launch:
    """Check the scenario's ids, make the work directory and the key file (if any)."""
    scenario = load_scenario(scenario_path)
    for uid in scenario.uav_ids:
        if not 1 <= uid <= MAX_SYSID:
            raise ScenarioError(
                "uavs", f"UAV id {uid} cannot be a MAVLink system id (1..{MAX_SYSID})"
            )
    workdir = options.workdir or Path(tempfile.mkdtemp(prefix=f"parallax-{scenario.name}-"))
    (workdir / "logs").mkdir(parents=True, exist_ok=True)
    key_file = None
    key = None
    key_hex = options.key_hex or (None if options.insecure else secrets.token_hex(32))
    if key_hex:
        key = bytes.fromhex(key_hex)
        key_file = workdir / "mission.key"
        key_file.write_text(key_hex + "\n", encoding="ascii")
        key_file.chmod(0o600)
    roster = None if key is None else _identities(workdir / "keys", scenario.uav_ids)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("PARALLAX_MISSION_KEY", None)
    return Launch(
        scenario, scenario_path, options, workdir, workdir / "state", key, key_file, env, roster
    )


def _identities(folder: Path, ids: Sequence[int]) -> dict[int, bytes]:
    """A fresh Ed25519 identity per UAV (``uav<id>.identity``, owner-only) and the roster
    of their public keys (``roster.json``); returns the roster."""
    from links.mesh.identity import make_identities, roster_text

    folder.mkdir(parents=True, exist_ok=True)
    seeds, roster = make_identities(ids)
    for uid, seed in seeds.items():
        path = folder / f"uav{uid}.identity"
        path.touch(mode=0o600)
        path.write_text(seed.hex() + "\n", encoding="ascii")
    (folder / "roster.json").write_text(roster_text(roster), encoding="utf-8")
    return roster


def wait_listening(
    port: int, nodes: dict[int, ChildProcess], out: Report, timeout_s: float
) -> bool:
    """Until the seed node accepts TCP on ``port`` (True) or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    n = len(nodes)
    while time.monotonic() < deadline:
        running = sum(1 for p in nodes.values() if p.popen.poll() is None)
        out.show(f"planner nodes starting… {running}/{n} running, waiting for the seed to listen")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return True
        except OSError:
            time.sleep(0.2)  # pacing of the probe only; the wait ends on the condition
    return False


def start_mocks(run: Launch, mocks: dict[int, ChildProcess], out: Report) -> dict[int, str]:
    """A mock vehicle per UAV at its start position; returns each one's MAVLink URL."""
    scenario = run.scenario
    n = len(scenario.uavs)
    out.show(f"starting {n} mock vehicles… 0/{n}")
    for u in scenario.uavs:
        lat, lon, _ = enu_to_geodetic(u.initial_enu_m, scenario.origin)
        home = f"{float(lat):.7f},{float(lon):.7f},{scenario.origin.alt_m:.2f}"
        cmd = [
            "mock-vehicle",
            "--listen",
            "udpin:127.0.0.1:0",
            "--sysid",
            str(u.id),
            "--autopilot",
            persona(run.options.autopilot, u.id),
            "--home",
            home,
        ]
        sim = scenario.localisation.simulator if scenario.localisation else None
        if run.options.emitter is not None and sim is not None:
            cmd += ["--speed", str(sim.speed_h_mps), "--climb", str(sim.speed_v_mps)]
        mocks[u.id] = run.start(f"mock{u.id}", cmd)
    urls: dict[int, str] = {}
    for uid, proc in mocks.items():
        line = proc.readline(60.0)
        m = _LISTENING.search(line or "")
        if m is None:
            raise PlannerError(f"mock vehicle {uid} did not start (see {proc.log_path})")
        urls[uid] = m.group(2)
        out.show(f"starting {n} mock vehicles… {len(urls)}/{n}")
    out.note(f"started {n} mock vehicles")
    return urls


def _node_command(run: Launch, uid: int, url: str, ports: dict[int, int]) -> list[str]:
    """``parallax node`` for UAV ``uid``; the lowest id is the others' Zenoh seed."""
    options = run.options
    seed_id = min(run.scenario.uav_ids)
    cmd = [
        "node",
        "--scenario",
        str(run.scenario_path),
        "--id",
        str(uid),
        "--listen",
        f"tcp/127.0.0.1:{ports[uid]}",
        "--vehicle",
        url,
        "--backend",
        options.backend,
        "--state-dir",
        str(run.state_dir),
        "--round-timeout",
        str(options.round_timeout_s),
        "--position",
        options.position_source,
        "--join-timeout",
        str(max(30.0, options.timeout_s / 2)),
    ]
    if uid != seed_id:
        cmd += ["--connect", f"tcp/127.0.0.1:{ports[seed_id]}"]
    for flag, value in (
        ("--objective", options.objective),
        ("--link-loss", options.link_loss),
        ("--seed", options.seed),
    ):
        if value is not None:
            cmd += [flag, str(value)]
    if run.key_file is not None:
        cmd += ["--key-file", str(run.key_file)]
    if run.roster is not None:
        keys = run.workdir / "keys"
        cmd += ["--identity", str(keys / f"uav{uid}.identity")]
        cmd += ["--roster", str(keys / "roster.json")]
    if options.emitter is not None:
        cmd += ["--start-missions"]
    return cmd


def start_nodes(
    run: Launch, urls: dict[int, str], ports: dict[int, int], nodes: dict[int, ChildProcess]
) -> None:
    for uid in run.scenario.uav_ids:
        nodes[uid] = run.start(f"node{uid}", _node_command(run, uid, urls[uid], ports))

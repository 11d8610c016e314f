"""The local formation demo: one node process and one mock vehicle per UAV, on loopback.

:func:`run_swarm` starts, for every UAV of a scenario, a ``parallax mock-vehicle``
process (MAVLink 2 over UDP on 127.0.0.1, ArduPilot and PX4 personas alternating by
default) and a ``parallax node`` process (its own Zenoh peer session on 127.0.0.1; the
first node is the others' seed, gossip completes the mesh). A ground-station observer
(:mod:`planner.runtime.groundstation`) watches the status messages until every node has uploaded
and verified its mission, or failed, or the timeout passes. Then every process it started
is stopped by its PID (SIGTERM, then SIGKILL after a grace period) and the nodes' stored
plans are compared: the demo succeeds only if every node committed the same plan and every
vehicle's mission was read back and matched.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from links.ports import free_loopback_port
from planner.core.frames import enu_to_geodetic
from planner.errors import PlannerError
from planner.runtime.groundstation import Observer, observer_config
from planner.scenario import Scenario, load_scenario

_LISTENING = re.compile(r"listening on (\S+) \(connect with (\S+)\)")
MAX_SYSID = 255


@dataclass
class SwarmOptions:
    objective: str | None = None
    link_loss: float | None = None
    seed: int | None = None
    key_hex: str | None = None
    backend: str = "pymavlink"
    autopilot: str = "mixed"
    timeout_s: float = 180.0
    workdir: Path | None = None
    round_timeout_s: float = 2.0
    kill: tuple[tuple[int, float], ...] = ()  # (uav id, seconds after all joined)
    linger_s: float = 0.0  # keep the formation up this long after it finished
    position_source: str = "scenario"


@dataclass
class SwarmResult:
    ok: bool
    message: str
    plan: dict[str, Any] | None
    vehicles: list[dict[str, Any]]
    timings: dict[str, float | None]
    traffic: dict[str, float | None]
    workdir: Path
    statuses: dict[int, dict[str, Any]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = dict(self.plan or {})
        doc.update(
            {
                "ok": self.ok,
                "message": self.message,
                "vehicles": self.vehicles,
                "timings": self.timings,
                "traffic": self.traffic,
                "workdir": str(self.workdir),
            }
        )
        return doc


class ChildProcess:
    """A child process this demo started, stopped only through its own PID."""

    def __init__(self, name: str, cmd: list[str], log_path: Path, env: dict[str, str]) -> None:
        self.name = name
        self.log_path = log_path
        self._log = log_path.open("w", encoding="utf-8")
        self.popen = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=self._log,
            stdin=subprocess.DEVNULL,
            text=True,
            env=env,
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def readline(self, timeout: float) -> str | None:
        """First stdout line within ``timeout`` s (used for the mock's address)."""
        import selectors

        assert self.popen.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(self.popen.stdout, selectors.EVENT_READ)
        try:
            if sel.select(timeout):
                return self.popen.stdout.readline()
            return None
        finally:
            sel.close()

    def stop(self, grace: float) -> int | None:
        if self.popen.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGTERM)
            try:
                self.popen.wait(grace)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(self.pid, signal.SIGKILL)
                self.popen.wait(5.0)
        self._log.close()
        if self.popen.stdout is not None:
            self.popen.stdout.close()
        return self.popen.returncode

    def kill(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.pid, signal.SIGKILL)


def _persona(option: str, uav_id: int) -> str:
    if option == "mixed":
        return "ardupilot" if uav_id % 2 else "px4"
    return option


def run_swarm(
    scenario_path: Path, options: SwarmOptions, *, show: Callable[[str], None] = print
) -> SwarmResult:
    """Run the demo; see the module docstring. Never leaves a child process behind."""
    scenario = load_scenario(scenario_path)
    for uid in scenario.uav_ids:
        if not 1 <= uid <= MAX_SYSID:
            raise PlannerError(f"UAV id {uid} cannot be a MAVLink system id (1..{MAX_SYSID})")
    workdir = options.workdir or Path(tempfile.mkdtemp(prefix=f"parallax-{scenario.name}-"))
    (workdir / "logs").mkdir(parents=True, exist_ok=True)
    state_dir = workdir / "state"
    key_file = None
    key = None
    if options.key_hex:
        key = bytes.fromhex(options.key_hex)
        key_file = workdir / "mission.key"
        key_file.write_text(options.key_hex + "\n", encoding="ascii")
        key_file.chmod(0o600)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("PARALLAX_MISSION_KEY", None)
    py = [sys.executable, "-m", "planner.cli"]
    mocks: dict[int, ChildProcess] = {}
    nodes: dict[int, ChildProcess] = {}
    observer_bus = None
    t_start = time.monotonic()
    try:
        show(f"starting {len(scenario.uav_ids)} mock vehicles")
        urls = _start_mocks(scenario, options, py, env, workdir, mocks)
        ports = {uid: free_loopback_port() for uid in scenario.uav_ids}
        seed_id = min(scenario.uav_ids)
        seed_ep = f"tcp/127.0.0.1:{ports[seed_id]}"
        show(f"starting {len(scenario.uav_ids)} planner nodes (Zenoh seed {seed_ep})")
        for uid in scenario.uav_ids:
            cmd = [
                *py,
                "node",
                "--scenario",
                str(scenario_path),
                "--id",
                str(uid),
                "--listen",
                f"tcp/127.0.0.1:{ports[uid]}",
                "--vehicle",
                urls[uid],
                "--backend",
                options.backend,
                "--state-dir",
                str(state_dir),
                "--round-timeout",
                str(options.round_timeout_s),
                "--position",
                options.position_source,
                "--join-timeout",
                str(max(30.0, options.timeout_s / 2)),
            ]
            if uid != seed_id:
                cmd += ["--connect", seed_ep]
            for flag, value in (
                ("--objective", options.objective),
                ("--link-loss", options.link_loss),
                ("--seed", options.seed),
            ):
                if value is not None:
                    cmd += [flag, str(value)]
            if key_file is not None:
                cmd += ["--key-file", str(key_file)]
            nodes[uid] = ChildProcess(f"node{uid}", cmd, workdir / "logs" / f"node{uid}.log", env)
        from links.mesh.zenoh_bus import ZenohBus, zenoh_config

        # every node's endpoint: the ground station joins through whichever is up first
        # (Zenoh retries an endpoint that is not listening yet with a growing back-off)
        endpoints = [f"tcp/127.0.0.1:{ports[uid]}" for uid in scenario.uav_ids]
        observer_bus = ZenohBus(observer_config(scenario, key), zenoh_config(connect=endpoints))
        obs = Observer(scenario, observer_bus)
        finished = _watch(scenario, obs, nodes, options, show)
        statuses = dict(obs.statuses)
        if options.linger_s > 0:
            show(
                f"formation stays up for {options.linger_s:g} s (Zenoh seed {seed_ep}); "
                "Ctrl-C ends it"
            )
            with contextlib.suppress(KeyboardInterrupt):
                end = time.monotonic() + options.linger_s
                while time.monotonic() < end:
                    obs.poll(0.5)
    finally:
        if observer_bus is not None:
            observer_bus.close()
        exit_codes = {uid: p.stop(10.0) for uid, p in nodes.items()}
        for p in mocks.values():
            p.stop(5.0)
    return _result(
        scenario,
        options,
        statuses,
        exit_codes,
        finished,
        workdir,
        state_dir,
        urls,
        time.monotonic() - t_start,
    )


def _start_mocks(
    scenario: Scenario,
    options: SwarmOptions,
    py: list[str],
    env: dict[str, str],
    workdir: Path,
    mocks: dict[int, ChildProcess],
) -> dict[int, str]:
    for u in scenario.uavs:
        lat, lon, _ = enu_to_geodetic(u.initial_enu_m, scenario.origin)
        home = f"{float(lat):.7f},{float(lon):.7f},{scenario.origin.alt_m:.2f}"
        cmd = [
            *py,
            "mock-vehicle",
            "--listen",
            "udpin:127.0.0.1:0",
            "--sysid",
            str(u.id),
            "--autopilot",
            _persona(options.autopilot, u.id),
            "--home",
            home,
        ]
        mocks[u.id] = ChildProcess(f"mock{u.id}", cmd, workdir / "logs" / f"mock{u.id}.log", env)
    urls: dict[int, str] = {}
    for uid, proc in mocks.items():
        line = proc.readline(60.0)
        m = _LISTENING.search(line or "")
        if m is None:
            raise PlannerError(f"mock vehicle {uid} did not start (see {proc.log_path})")
        urls[uid] = m.group(2)
    return urls


def _watch(
    scenario: Scenario,
    obs: Observer,
    nodes: dict[int, ChildProcess],
    options: SwarmOptions,
    show: Callable[[str], None],
) -> bool:
    ids = set(scenario.uav_ids)
    killed: set[int] = set()
    joined_at: float | None = None

    def done(o: Observer) -> bool:
        live = ids - killed
        finished = {
            i
            for i, s in o.statuses.items()
            if s.get("verified") is not None or s.get("phase") == "failed"
        }
        exited = {i for i, p in nodes.items() if p.popen.poll() is not None}
        return live <= finished | exited

    def tick(o: Observer) -> None:
        nonlocal joined_at
        if (
            joined_at is None
            and len(o.statuses) == len(ids)
            and all(s.get("joined_mono_s") is not None for s in o.statuses.values())
        ):
            joined_at = time.monotonic()
        for uid, after in options.kill:
            if (
                uid not in killed
                and joined_at is not None
                and time.monotonic() - joined_at >= after
            ):
                nodes[uid].kill()
                killed.add(uid)
                show(f"killed node {uid} (PID {nodes[uid].pid}) as asked")
        show(o.summary_line())

    return obs.wait_until(done, options.timeout_s, every=1.0, show=tick)


def _result(
    scenario: Scenario,
    options: SwarmOptions,
    statuses: dict[int, dict[str, Any]],
    exit_codes: dict[int, int | None],
    finished: bool,
    workdir: Path,
    state_dir: Path,
    urls: dict[int, str],
    wall_s: float,
) -> SwarmResult:
    killed = {uid for uid, _ in options.kill}
    plans: dict[int, dict[str, Any]] = {}
    for uid in scenario.uav_ids:
        path = state_dir / f"{scenario.name}-uav{uid}-plan.json"
        if path.exists():
            plans[uid] = json.loads(path.read_text(encoding="utf-8"))
    vehicles = []
    for uid in scenario.uav_ids:
        s = statuses.get(uid, {})
        vehicles.append(
            {
                "id": uid,
                "vehicle": urls.get(uid),
                "autopilot": _persona(options.autopilot, uid),
                "backend": options.backend,
                "phase": s.get("phase"),
                "committed": bool(s.get("committed")),
                "verified": s.get("verified") is True,
                "error": s.get("error"),
                "killed": uid in killed,
                "exit_code": exit_codes.get(uid),
                "rejected": s.get("rejected"),
            }
        )
    survivors = [v for v in vehicles if not v["killed"]]
    xs = {json.dumps(p["x"]) for uid, p in plans.items() if uid not in killed}
    problems = []
    if not finished:
        problems.append(f"timed out after {options.timeout_s} s")
    if len(xs) > 1:
        problems.append(f"nodes committed {len(xs)} different plans")
    missing = [v["id"] for v in survivors if v["id"] not in plans]
    if missing:
        problems.append(f"no stored plan from UAVs {missing}")
    unverified = [v["id"] for v in survivors if not v["verified"]]
    if unverified:
        problems.append(f"missions not verified on UAVs {unverified}")
    bad_exit = [v["id"] for v in survivors if v["exit_code"] not in (0, None)]
    if bad_exit:
        problems.append(f"nodes {bad_exit} exited with an error")
    plan = next((p for uid, p in sorted(plans.items()) if uid not in killed), None)
    joined = [s.get("joined_mono_s") for u, s in statuses.items() if u not in killed]
    committed = [s.get("committed_mono_s") for u, s in statuses.items() if u not in killed]
    t_joined = max(joined) if joined and None not in joined else None
    t_committed = max(committed) if committed and None not in committed else None
    rounds = [s.get("round", 0) for u, s in statuses.items() if u not in killed]
    sent = [s.get("messages_sent", 0) for u, s in statuses.items() if u not in killed]
    nbytes = [s.get("bytes_sent", 0) for u, s in statuses.items() if u not in killed]
    per_round = [n / max(r, 1) for n, r in zip(sent, rounds, strict=True)]
    bytes_round = [b / max(r, 1) for b, r in zip(nbytes, rounds, strict=True)]
    recv = [
        (s.get("received") or {}, max(s.get("round", 0), 1))
        for u, s in statuses.items()
        if u not in killed
    ]
    timings = {
        "wall_s": wall_s,
        "joined_to_committed_s": None
        if t_joined is None or t_committed is None
        else t_committed - t_joined,
        "commit_rounds": max((s.get("commit_round", -1) for s in statuses.values()), default=-1),
    }
    traffic = {
        "rounds": max(rounds, default=0),
        "messages_per_node_per_round": _mean(per_round),
        "bytes_per_node_per_round": _mean(bytes_round),
        # everything that reached a node's session (Zenoh delivers every put to every
        # peer; non-neighbours' consensus messages are dropped by key, unread)
        "received_messages_per_node_per_round": _mean([r.get("messages", 0) / n for r, n in recv]),
        "received_bytes_per_node_per_round": _mean([r.get("bytes", 0) / n for r, n in recv]),
        "decoded_messages_per_node_per_round": _mean(
            [(r.get("messages", 0) - r.get("filtered", 0)) / n for r, n in recv]
        ),
    }
    ok = not problems
    message = "every mission verified" if ok else "; ".join(problems)
    return SwarmResult(ok, message, plan, vehicles, timings, traffic, workdir, statuses)


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def describe(result: SwarmResult) -> str:
    """A person-readable summary of a demo run."""
    lines = []
    t = result.timings
    if result.plan is not None:
        p = result.plan
        lines.append(
            f"committed plan: objective {p['objective']}, network GDOP "
            f"{p['gdop_m']:.3f} m (physical bound {p['gdop_bound_m']:.3f} m)"
        )
        radii = ", ".join(f"{p['x'][2 * q]:.2f}" for q in range(len(p["x"]) // 2))
        lines.append(f"ring radii [m]: {radii}")
    j2c = t.get("joined_to_committed_s")
    lines.append(
        f"rounds to commit: {t.get('commit_rounds')}; all joined → all committed: "
        f"{'n/a' if j2c is None else f'{j2c:.2f} s'}; wall {t['wall_s']:.1f} s"
    )
    tr = result.traffic
    if tr.get("messages_per_node_per_round") is not None:
        lines.append(
            f"traffic per node per round: sent {tr['messages_per_node_per_round']:.2f} "
            f"messages, {tr['bytes_per_node_per_round']:.0f} bytes; received "
            f"{tr['received_messages_per_node_per_round']:.1f} messages, "
            f"{tr['received_bytes_per_node_per_round']:.0f} bytes "
            f"({tr['decoded_messages_per_node_per_round']:.1f} decoded)"
        )
    for v in result.vehicles:
        mark = "verified" if v["verified"] else ("killed" if v["killed"] else "NOT verified")
        extra = f" ({v['error']})" if v.get("error") else ""
        lines.append(f"  UAV {v['id']:>3} {v['autopilot']:<9} {v['vehicle']}: {mark}{extra}")
    lines.append(("OK: " if result.ok else "FAILED: ") + result.message)
    lines.append(f"logs and stored plans: {result.workdir}")
    return "\n".join(lines)

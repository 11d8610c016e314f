"""Real node processes on loopback for tests: start, watch from the ground, stop by PID.

Every wait is on the mesh: :meth:`NodeFormation.wait` reads the nodes' status messages
as they arrive (the observer blocks on its inbox) until a condition holds, with a
generous deadline only as a guard against a hang.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from links.mesh.zenoh_bus import ZenohBus, zenoh_config
from links.ports import free_loopback_ports
from planner.apps.swarm import ChildProcess
from planner.runtime.groundstation import Observer, observer_config
from planner.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "sitl_configs" / "scenarios"


class NodeFormation:
    """One ``parallax node`` process per UAV of a scenario, plus an observer (vehicles, if
    any, through ``extra_for(uid)``: that UAV's own flags)."""

    def __init__(
        self,
        scenario_path: Path,
        workdir: Path,
        *,
        extra: Iterable[str] = (),
        key_hex: str | None = None,
        extra_for: Callable[[int], Iterable[str]] | None = None,
    ) -> None:
        self.scenario_path = scenario_path
        self.scenario: Scenario = load_scenario(scenario_path)
        self.workdir = workdir
        self.state_dir = workdir / "state"
        self.extra = list(extra)
        self.extra_for = extra_for  # per UAV (its --vehicle, say)
        self.key_hex = key_hex
        self.key = bytes.fromhex(key_hex) if key_hex else None
        self.procs: dict[int, ChildProcess] = {}
        self.cmds: dict[int, list[str]] = {}
        ids = self.scenario.uav_ids
        self.ports = dict(zip(ids, free_loopback_ports(len(ids)), strict=True))
        self.seed_id = min(self.scenario.uav_ids)
        self.seed_ep = f"tcp/127.0.0.1:{self.ports[self.seed_id]}"
        self.bus: ZenohBus | None = None
        self.observer: Observer | None = None
        self.exit_codes: dict[int, int | None] = {}

    def __enter__(self) -> NodeFormation:
        (self.workdir / "logs").mkdir(parents=True, exist_ok=True)
        key_args: list[str] = []
        if self.key_hex:
            key_file = self.workdir / "mission.key"
            key_file.write_text(self.key_hex, encoding="ascii")
            key_args = ["--key-file", str(key_file)]
        try:
            for uid in self.scenario.uav_ids:
                cmd = [
                    sys.executable,
                    "-m",
                    "planner.cli",
                    "node",
                    "--scenario",
                    str(self.scenario_path),
                    "--id",
                    str(uid),
                    "--listen",
                    f"tcp/127.0.0.1:{self.ports[uid]}",
                    "--state-dir",
                    str(self.state_dir),
                    "--join-timeout",
                    "90",
                    "--round-timeout",
                    "5",
                    *key_args,
                    *self.extra,
                    *(self.extra_for(uid) if self.extra_for else ()),
                ]
                if uid != self.seed_id:
                    cmd += ["--connect", self.seed_ep]
                self.cmds[uid] = cmd
                self.procs[uid] = ChildProcess(
                    f"node{uid}",
                    cmd,
                    self.workdir / "logs" / f"node{uid}.log",
                    {"PYTHONUNBUFFERED": "1", **_env()},
                )
            self.bus = ZenohBus(
                observer_config(self.scenario, self.key),
                zenoh_config(connect=[f"tcp/127.0.0.1:{p}" for p in self.ports.values()]),
            )
            self.observer = Observer(self.scenario, self.bus)
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait(self, done: Callable[[Observer], bool], timeout: float) -> bool:
        assert self.observer is not None
        return self.observer.wait_until(done, timeout)

    def all_phase(self, phases: Iterable[str], ids: Iterable[int] | None = None) -> bool:
        assert self.observer is not None
        want = set(phases)
        ids = set(self.scenario.uav_ids if ids is None else ids)
        st = self.observer.statuses
        return all(st.get(i, {}).get("phase") in want for i in ids)

    def logs(self) -> str:
        return "\n".join(
            f"--- node {uid}\n" + p.log_path.read_text(encoding="utf-8")[-3000:]
            for uid, p in self.procs.items()
            if p.log_path.exists()
        )

    def plan(self, uid: int) -> dict[str, Any]:
        path = self.state_dir / f"{self.scenario.name}-uav{uid}-plan.json"
        return json.loads(path.read_text(encoding="utf-8"))

    def restart(self, uid: int, grace_s: float = 15.0) -> int | None:
        """Stop node ``uid`` (SIGTERM, by PID) and start it again with the same command
        line (its log: ``node<uid>-restarted.log``); the first process's exit status."""
        status = self.procs[uid].stop(grace_s)
        self.procs[uid] = ChildProcess(
            f"node{uid}",
            self.cmds[uid],
            self.workdir / "logs" / f"node{uid}-restarted.log",
            {"PYTHONUNBUFFERED": "1", **_env()},
        )
        return status

    def stop(self) -> None:
        if self.bus is not None:
            self.bus.close()
            self.bus = None
        for uid, p in self.procs.items():
            if uid not in self.exit_codes:
                self.exit_codes[uid] = p.stop(15.0)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PARALLAX_MISSION_KEY", None)
    return env

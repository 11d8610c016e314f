"""Watching a formation from the ground: an observer on the mission's mesh.

:class:`Observer` joins the Zenoh mesh without taking part (``MeshConfig(observer=True)``:
it publishes nothing and needs no member id), keeps the newest status of every node and
renders the consensus as a table. ``parallax swarm`` and ``parallax preview`` use it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

from links.mesh.bus import Bus, MeshConfig
from planner.scenario import Scenario

PHASES_DONE = ("committed", "verified", "stopped")


def observer_id(scenario: Scenario) -> int:
    """An id for the ground station that no UAV has."""
    return max(scenario.uav_ids) + 1000


def observer_config(scenario: Scenario, key: bytes | None = None) -> MeshConfig:
    return MeshConfig(
        mission=scenario.name,
        node_id=observer_id(scenario),
        members=frozenset(scenario.uav_ids),
        key=key,
        observer=True,
        vector_from=frozenset(),  # status is enough: skip decoding the consensus traffic
    )


@dataclass
class Observer:
    """Newest status of every node, from the status messages on the mesh."""

    scenario: Scenario
    bus: Bus
    statuses: dict[int, dict[str, Any]] = field(default_factory=dict)
    received: int = 0
    history: list[tuple[int, int, Any, Any, Any]] = field(default_factory=list)

    def poll(self, timeout: float) -> int:
        """Absorb what arrived within ``timeout`` s; return the number of status messages."""
        n = 0
        for env in self.bus.receive(timeout):
            if env.kind == "status":
                s = self.statuses[env.sender] = dict(env.body)
                self.history.append(
                    (
                        env.sender,
                        s.get("round", -1),
                        s.get("local_cost"),
                        s.get("global_cost"),
                        s.get("disagreement"),
                    )
                )
                n += 1
        self.received += n
        return n

    def count(self, predicate: str) -> int:
        return sum(1 for s in self.statuses.values() if s.get(predicate))

    def phases(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for s in self.statuses.values():
            out[s.get("phase", "?")] = out.get(s.get("phase", "?"), 0) + 1
        return out

    def digests(self) -> set[str]:
        return {s["plan_digest"] for s in self.statuses.values() if s.get("plan_digest")}

    def summary_line(self) -> str:
        n = len(self.scenario.uav_ids)
        rounds = [s.get("round", -1) for s in self.statuses.values()]
        dis = [
            s["disagreement"] for s in self.statuses.values() if s.get("disagreement") is not None
        ]
        phases = ", ".join(f"{k} {v}" for k, v in sorted(self.phases().items()))
        return (
            f"seen {len(self.statuses)}/{n}  round {max(rounds, default=-1)}  "
            f"committed {self.count('committed')}/{n}  verified {self.count('verified')}/{n}  "
            f"disagreement {max(dis) if dis else math.nan:.2e}  [{phases}]"
        )

    def table(self) -> str:
        """Per-node view: round, local and global objective, disagreement, members."""
        lines = [" uav  phase       round  local_cost    global_cost   disagreement  members"]
        for i in sorted(self.statuses):
            s = self.statuses[i]
            lines.append(
                f" {i:>3}  {s.get('phase', '?'):<10}  {s.get('round', -1):>5}  "
                f"{_num(s.get('local_cost'))}  {_num(s.get('global_cost'))}  "
                f"{_num(s.get('disagreement'))}  {len(s.get('members') or [])}"
            )
        return "\n".join(lines)

    def wait_until(
        self, done: Any, timeout: float, *, every: float = 1.0, show: Any = None
    ) -> bool:
        """Poll until ``done(self)``; call ``show(self)`` every ``every`` s; False on timeout."""
        deadline = time.monotonic() + timeout
        next_show = time.monotonic()
        while True:
            self.poll(0.1)
            if show is not None and time.monotonic() >= next_show:
                show(self)
                next_show = time.monotonic() + every
            if done(self):
                return True
            if time.monotonic() > deadline:
                return False


def _num(v: Any) -> str:
    return f"{v:>12.6g}" if isinstance(v, int | float) else f"{'-':>12}"

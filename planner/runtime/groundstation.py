"""Watching a formation from the ground: an observer on the mission's mesh.

:class:`Observer` joins the Zenoh mesh without taking part (``MeshConfig(observer=True)``:
it publishes nothing and needs no member id), keeps the newest status of every node (and
when it was heard), a bounded consensus history, and renders the consensus as a summary
line and rows. ``parallax swarm`` and ``parallax preview`` use it.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from links.mesh.bus import Bus, MeshConfig
from planner.scenario import Scenario

PHASES_DONE = ("committed", "verified", "stopped")
HISTORY_ROWS = 100_000
"""Consensus rows an observer keeps (a row per node and round; older ones are dropped)."""
TABLE_HEADER = (
    "UAV",
    "phase",
    "round",
    "local cost [m]",
    "global cost [m]",
    "disagreement",
    "members",
)


BACKFILL_ROWS = 1024
"""Most rounds taken from one node's info answer (a node keeps 256)."""


def _finite(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def clean_history(rows: Any) -> list[tuple[int, float | None, float | None, float | None]]:
    """A node's round history from its info answer, type-checked: (round, local cost,
    global cost, disagreement) rows; anything malformed is left out."""
    if not isinstance(rows, list):
        return []
    out = []
    for row in rows[-BACKFILL_ROWS:]:
        if not isinstance(row, list) or len(row) != 4:
            continue
        t = row[0]
        if isinstance(t, bool) or not isinstance(t, int) or t < 0:
            continue
        out.append((t, _finite(row[1]), _finite(row[2]), _finite(row[3])))
    return out


def observer_id(scenario: Scenario) -> int:
    """An id for the ground station that no UAV has."""
    return max(scenario.uav_ids) + 1000


def observer_config(
    scenario: Scenario, key: bytes | None = None, roster: dict[int, bytes] | None = None
) -> MeshConfig:
    return MeshConfig(
        mission=scenario.name,
        node_id=observer_id(scenario),
        members=frozenset(scenario.uav_ids),
        key=key,
        roster=roster,
        observer=True,
        vector_from=frozenset(),  # status is enough: skip decoding the consensus traffic
    )


def _history() -> deque[tuple[int, int, Any, Any, Any]]:
    return deque(maxlen=HISTORY_ROWS)


@dataclass
class Observer:
    """Newest status of every node, from the status messages on the mesh.

    ``history`` rows are (node, round, local cost, global cost, disagreement), one per
    node and round; ``seen`` the monotonic time each node was last heard; ``on_status``
    (if given) is called with every status as it arrives.
    """

    scenario: Scenario
    bus: Bus
    statuses: dict[int, dict[str, Any]] = field(default_factory=dict)
    received: int = 0
    history: deque[tuple[int, int, Any, Any, Any]] = field(default_factory=_history)
    seen: dict[int, float] = field(default_factory=dict)
    on_status: Callable[[int, dict[str, Any]], None] | None = None

    def poll(self, timeout: float) -> int:
        """Absorb what arrived within ``timeout`` s; return the number of status messages."""
        n = 0
        for env in self.bus.receive(timeout):
            if env.kind == "status":
                previous = self.statuses.get(env.sender, {}).get("round")
                s = self.statuses[env.sender] = dict(env.body)
                self.seen[env.sender] = time.monotonic()
                if s.get("round", -1) != previous:
                    self.history.append(
                        (
                            env.sender,
                            s.get("round", -1),
                            s.get("local_cost"),
                            s.get("global_cost"),
                            s.get("disagreement"),
                        )
                    )
                if self.on_status is not None:
                    self.on_status(env.sender, s)
                n += 1
        self.received += n
        return n

    def backfill(self, uid: int, info: Any) -> int:
        """Add the rounds of ``uid``'s current epoch that its info answer carries and the
        history lacks (an observer that attached late); the number added."""
        if not isinstance(info, dict) or info.get("epoch") != self.statuses.get(uid, {}).get(
            "epoch"
        ):
            return 0
        have = {row[1] for row in self.history if row[0] == uid}
        new = [(uid, *row) for row in clean_history(info.get("history")) if row[0] not in have]
        self.history.extend(new)
        return len(new)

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
        """One line: members heard, round, committed and verified, the largest
        disagreement and the phases; only what is known (no placeholders)."""
        n = len(self.scenario.uav_ids)
        parts = [f"heard {len(self.statuses)}/{n}"]
        rounds = [r for s in self.statuses.values() if (r := s.get("round", -1)) >= 0]
        if rounds:
            parts.append(f"round {max(rounds)}")
        parts.append(f"committed {self.count('committed')}/{n}")
        parts.append(f"verified {self.count('verified')}/{n}")
        dis = [d for s in self.statuses.values() if (d := s.get("disagreement")) is not None]
        if dis:
            parts.append(f"disagreement {max(dis):.1e}")
        phases = ", ".join(f"{k} {v}" for k, v in sorted(self.phases().items()))
        return "  ".join(parts) + (f"  [{phases}]" if phases else "")

    def rows(self) -> list[tuple[str, ...]]:
        """Per node (sorted by id): the cells of :data:`TABLE_HEADER` ("–" where unknown)."""
        out = []
        for i in sorted(self.statuses):
            s = self.statuses[i]
            rnd = s.get("round", -1)
            out.append(
                (
                    str(i),
                    str(s.get("phase", "?")),
                    str(rnd) if isinstance(rnd, int) and rnd >= 0 else "–",
                    _num(s.get("local_cost")),
                    _num(s.get("global_cost")),
                    _num(s.get("disagreement"), "{:.2e}"),
                    str(len(s.get("members") or [])),
                )
            )
        return out

    def table(self) -> str:
        """:meth:`rows` as fixed-width text."""
        widths = (4, 10, 6, 15, 16, 13, 8)
        lines = ["  ".join(h.rjust(w) for h, w in zip(TABLE_HEADER, widths, strict=True))]
        for row in self.rows():
            lines.append("  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)))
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


def _num(v: Any, form: str = "{:.6g}") -> str:
    return form.format(v) if isinstance(v, int | float) and not isinstance(v, bool) else "–"

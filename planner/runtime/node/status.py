"""What a node tells the ground station: its status, and the loop that publishes it."""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from links.mesh.bus import Bus
from links.mesh.errors import MeshError
from planner.runtime.node.timing import pause

FINISHED_PHASES = ("committed", "uploading", "verified", "stopped")
BEAT_PERIOD_S = 0.5
"""Heartbeats at least this far apart unless the view they carry changed (six in the
default 3 s peer timeout). Every member checks every member's heartbeat signature: at the
0.25 s status period that was 72 Ed25519 checks a second per node at 19 UAVs, the
largest part of what a formation on one 2-core machine computed besides its rounds."""
"""Phases of a node that has left its rounds."""
HISTORY_ROUNDS = 256
"""Rounds of the current epoch a node keeps for a ground station that attaches late
(round, local cost, global cost, disagreement): its info answer carries them, well under
the mesh's message cap."""


def _fin(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


def _rounds() -> deque[list[Any]]:
    return deque(maxlen=HISTORY_ROUNDS)


@dataclass
class NodeStatus:
    """What the node publishes as ``status`` (and answers to info queries)."""

    phase: str = "starting"
    epoch: int = 0
    members: list[int] = field(default_factory=list)
    round: int = -1
    local_cost: float | None = None
    global_cost: float | None = None
    disagreement: float | None = None
    converged: bool = False
    committed: bool = False
    commit_round: int = -1
    plan_digest: str | None = None
    x: list[float] | None = None
    gdop_m: float | None = None
    verified: bool | None = None
    error: str | None = None
    rejected: dict[str, int] = field(default_factory=dict)
    timeouts: int = 0
    timeouts_to_commit: int | None = None
    started_s: float = 0.0
    joined_s: float | None = None
    committed_s: float | None = None
    messages_sent: int = 0
    bytes_sent: int = 0
    received: dict[str, int] = field(default_factory=dict)
    emitter: dict[str, Any] | None = None
    position_enu_m: list[float] | None = None
    replans: int = 0
    history: deque[list[Any]] = field(default_factory=_rounds, repr=False)

    def record_round(self) -> None:
        """Keep this round's figures (the global cost is added when it is evaluated)."""
        self.history.append([self.round, _fin(self.local_cost), None, _fin(self.disagreement)])

    def record_global_cost(self, cost: float) -> None:
        """The global cost just evaluated, on the row of the round it belongs to."""
        if self.history and self.history[-1][0] == self.round:
            self.history[-1][2] = _fin(cost)

    def history_rows(self) -> list[list[Any]]:
        """The current epoch's rounds, oldest first (at most :data:`HISTORY_ROUNDS`)."""
        return [list(row) for row in self.history]

    def body(self) -> dict[str, Any]:
        """A JSON body with finite numbers only (None where unknown)."""

        def fin(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else float(v)

        return {
            "phase": self.phase,
            "epoch": self.epoch,
            "members": list(self.members),
            "round": self.round,
            "local_cost": fin(self.local_cost),
            "global_cost": fin(self.global_cost),
            "disagreement": fin(self.disagreement),
            "converged": self.converged,
            "committed": self.committed,
            "commit_round": self.commit_round,
            "plan_digest": self.plan_digest,
            "x": self.x,
            "gdop_m": fin(self.gdop_m),
            "verified": self.verified,
            "error": self.error,
            "rejected": dict(self.rejected),
            "timeouts": self.timeouts,
            "timeouts_to_commit": self.timeouts_to_commit,
            "join_s": None if self.joined_s is None else fin(self.joined_s - self.started_s),
            "commit_s": None
            if self.committed_s is None or self.joined_s is None
            else fin(self.committed_s - self.joined_s),
            "messages_sent": self.messages_sent,
            "bytes_sent": self.bytes_sent,
            "received": dict(self.received),
            # CLOCK_MONOTONIC is shared by the processes of one machine: the demo
            # compares these across nodes; in the field only the differences above count
            "joined_mono_s": self.joined_s,
            "committed_mono_s": self.committed_s,
            # the closed loop (docs/localisation.md): None without [localisation]
            "emitter": self.emitter,
            "position_enu_m": self.position_enu_m,
            "replans": self.replans,
        }

    def forget_commit(self) -> None:
        """A new epoch starts: what was committed in the last one no longer holds."""
        self.committed = False
        self.commit_round = -1
        self.plan_digest = None
        self.x = None
        self.gdop_m = None
        self.timeouts_to_commit = None
        self.committed_s = None


class StatusPublisher:
    """Publishes the status every period, and keeps the info queryable's answer fresh.

    Status messages are numbered on their own (the envelope's ``round``): the link model
    decides per (sender, receiver, round), so a status stamped with a DSSPA round that
    no longer advances would meet the same fate every time, and a finished node's status
    could never reach a neighbour that missed it once.
    """

    def __init__(self, status: NodeStatus, period_s: float) -> None:
        self.status = status
        self.period_s = period_s
        self._number = 0
        self._beat_every = max(1, round(BEAT_PERIOD_S / period_s)) if period_s > 0 else 1
        self._since_beat = 0
        self._view: tuple[Any, ...] | None = None

    def send(self, bus: Bus, info: dict[str, Any] | None = None) -> None:
        """One status message (and the info answer, if given) and, when it is due, one
        heartbeat; mesh errors are ignored.

        The heartbeat (kind ``beat``) goes to every member, not only the neighbours: it
        is how the others know this node is alive, and which members it plans with. It
        goes with the first status, with every status whose view (epoch, members, phase,
        plan) changed, and otherwise every :data:`BEAT_PERIOD_S`.
        """
        body = self.status.body()
        self._number += 1
        beat = self.beat()
        view = (beat["epoch"], tuple(beat["members"]), beat["phase"], beat["plan_digest"])
        self._since_beat += 1
        due = view != self._view or self._since_beat >= self._beat_every
        with contextlib.suppress(MeshError):
            bus.publish("status", self._number, body)
            if due:
                bus.publish("beat", self._number, beat, epoch=self.status.epoch)
                self._view, self._since_beat = view, 0
            if info is not None:
                bus.set_info({**info, "status": body})

    def beat(self) -> dict[str, Any]:
        """The heartbeat's body: this node's epoch, its members, and its commit."""
        st = self.status
        return {
            "epoch": st.epoch,
            "members": list(st.members),
            "phase": st.phase,
            "round": st.round,
            "plan_digest": st.plan_digest,
        }

    async def run(
        self,
        refresh: Callable[[], Bus | None],
        info: Callable[[], dict[str, Any]],
        stop: asyncio.Event,
    ) -> None:
        """Until ``stop``: ``refresh()`` the status (it returns the open bus, or None),
        publish it; then a last word with phase ``stopped`` (unless failed)."""
        while not stop.is_set():
            bus = refresh()
            if bus is not None:
                self.send(bus, info())
            await pause(stop, self.period_s)
        bus = refresh()
        if bus is not None:
            if self.status.error is None:
                self.status.phase = "stopped"
            self.send(bus)

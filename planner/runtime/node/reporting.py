"""What a node tells about itself: its endpoints in the log, its phase to systemd, its
info answer, its status counters and the rate-limited summary of what it refused. A part
of :class:`~planner.runtime.node.service.Node`, kept apart to keep each file small."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

from planner.runtime.node.logs import listening_endpoints
from planner.runtime.node.parts import NodeParts

if TYPE_CHECKING:
    from links.mesh.bus import Bus
    from planner.runtime.node.epoch import EpochRunner
    from planner.runtime.node.systemd import Notifier

log = logging.getLogger("parallax.node")

REJECT_LOG_PERIOD_S = 10.0
"""Least time between two log lines summarising refused messages."""


class Reporting(NodeParts):
    """The reporting half of the node: it uses the attributes of
    :class:`.parts.NodeParts` and those named below."""

    runner: EpochRunner | None
    localiser: Any  # .localiser.Localiser with [localisation]
    notifier: Notifier
    _signals: bool
    _notified_phase: str
    _start_enu: list[float] | None
    _rejects_logged: dict[str, int]
    _rejects_logged_at: float

    def _log_endpoints(self) -> None:
        """Where the node listens and whom it connects to (and, in a process of its own,
        the TCP ports it really listens on, port 0 resolved)."""
        o = self.options
        bound = listening_endpoints() if self._signals else []
        log.info(
            "UAV %d: mesh listening on %s%s, connecting to %s",
            self.me,
            ", ".join(o.listen) or "(Zenoh configuration file)",
            f" (bound {', '.join(bound)})" if bound else "",
            ", ".join(o.connect) or "nobody (the others connect here)",
        )

    def _notify_phase(self) -> None:
        st = self.status
        if st.phase != self._notified_phase:
            self._notified_phase = st.phase
            text = st.phase if st.error is None else f"{st.phase}: {st.error}"
            self.notifier.status(text)

    def _info(self) -> dict[str, Any]:
        """What the node answers on its info queryable (the ground station asks for it)."""
        return {
            "vehicle_state": None if self.vehicle is None else self.vehicle.info,
            "start_enu_m": self._start_enu,
            "plan": None if self.plan is None else self.plan.to_json(),
            "node": self.me,
            "mission": self.scenario.name,
            "members": sorted(self.scenario.uav_ids),
            "vehicle": self.options.vehicle,
            "backend": self.options.backend,
            "objective": self.options.objective or self.scenario.objective.name,
            "epoch": self.status.epoch,
            "history": self.status.history_rows(),
        }

    def _refresh_status(self) -> Bus | None:
        """Bring the traffic counters and the global cost up to date; the open bus."""
        self._notify_phase()
        bus = self.bus
        if bus is None or bus.closed:
            return None
        st = self.status
        if self.localiser is not None:
            st.emitter = self.localiser.step()
        if self.runner is not None:
            st.rejected = self.runner.rejections()
            self._summarise_rejects(st.rejected)
            cost = self.runner.global_cost()
            if cost is not None:
                st.global_cost = cost
                st.record_global_cost(cost)
        inbox = bus.stats().inbox
        st.received = {
            "messages": inbox.messages_received,
            "bytes": inbox.bytes_received,
            "filtered": inbox.filtered,
            "accepted": inbox.accepted,
        }
        return bus

    def _summarise_rejects(self, counts: dict[str, int]) -> None:
        """One log line, at most every :data:`REJECT_LOG_PERIOD_S`, with what was refused
        since the last one (never a line per message)."""
        now = self._clock()
        if now - self._rejects_logged_at < REJECT_LOG_PERIOD_S:
            return
        new = {
            k: v - self._rejects_logged.get(k, 0)
            for k, v in counts.items()
            if k != "dropped_by_link_model" and v > self._rejects_logged.get(k, 0)
        }
        if new:
            log.warning("UAV %d: refused since the last summary: %s", self.me, new)
            self._rejects_logged = dict(counts)
            self._rejects_logged_at = now

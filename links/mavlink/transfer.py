"""What every mission transfer of :mod:`links.mavlink.protocol` keeps the same way: which
messages are its own, the message last sent and its resend timer, the retries left, the
overall deadline, the cancel and the result."""

from __future__ import annotations

from typing import Any

from links.mavlink.codec import Message, dialect, enum_name
from links.mavlink.errors import MavlinkError, MavlinkTimeoutError, MissionNackError
from links.mavlink.timing import Timeouts

_M = dialect


class TransferBase:
    """Common bookkeeping: target filtering, resend timer, result."""

    operation = "transfer"

    def __init__(
        self,
        mav: Any,
        target_system: int,
        target_component: int,
        mission_type: int,
        timeouts: Timeouts,
    ) -> None:
        self.mav = mav
        self.target_system = target_system
        self.target_component = target_component
        self.mission_type = mission_type
        self.timeouts = timeouts
        self.done = False
        self.error: MavlinkError | None = None
        self.next_deadline = float("inf")
        self.deadline = float("inf")
        self.budget_s = 0.0
        self.resends = 0
        self._last: Message | None = None
        self._retries_left = timeouts.retries
        self._waiting_for = ""
        self._wait_s = timeouts.count_s

    # -- helpers ---------------------------------------------------------------------
    def _ours(self, msg: Message) -> bool:
        """From our target, addressed to us (or broadcast), of our mission type."""
        if msg.get_srcSystem() != self.target_system:
            return False
        if msg.get_srcComponent() != self.target_component:
            return False
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.mav.srcSystem):
            return False
        return getattr(msg, "mission_type", _M.MAV_MISSION_TYPE_MISSION) == self.mission_type

    def _send(self, msg: Message, now: float, waiting_for: str, wait_s: float) -> list[Message]:
        self._last = msg
        self._waiting_for = waiting_for
        self._wait_s = wait_s
        self.next_deadline = min(now + wait_s, self.deadline)
        return [msg]

    def _set_deadline(self, now: float, budget_s: float) -> None:
        """Fix the overall deadline ``budget_s`` after ``now`` (the transfer's start)."""
        self.budget_s = budget_s
        self.deadline = now + budget_s

    def _progress_text(self) -> str:
        return ""

    def _progress(self) -> None:
        self._retries_left = self.timeouts.retries

    def _finish(self, error: MavlinkError | None = None) -> None:
        self.done = True
        self.error = error
        self.next_deadline = float("inf")

    def _cancel(self) -> Message:
        return self.mav.mission_ack_encode(
            self.target_system,
            self.target_component,
            _M.MAV_MISSION_OPERATION_CANCELLED,
            self.mission_type,
        )

    def _nack(self, msg: Message) -> list[Message]:
        result = int(msg.type)
        self._finish(
            MissionNackError(result, enum_name("MAV_MISSION_RESULT", result), self.operation)
        )
        return []

    # -- interface ---------------------------------------------------------------------
    def poll(self, now: float) -> list[Message]:
        """Handle the passage of time: resend or give up. Returns messages to send."""
        if self.done or now < self.next_deadline or self._last is None:
            return []
        if now >= self.deadline:
            progress = self._progress_text()
            self._finish(
                MavlinkTimeoutError(
                    f"the mission {self.operation} to end",
                    self.budget_s,
                    f"its deadline passed{', ' + progress if progress else ''} "
                    f"(last waiting for {self._waiting_for})",
                )
            )
            return [self._cancel()]
        if self._retries_left <= 0:
            total = self._wait_s * (self.timeouts.retries + 1)
            self._finish(
                MavlinkTimeoutError(
                    self._waiting_for,
                    total,
                    f"mission {self.operation}, {self.timeouts.retries} retries",
                )
            )
            return [self._cancel()]
        self._retries_left -= 1
        self.resends += 1
        self.next_deadline = min(now + self._wait_s, self.deadline)
        return [self._last]

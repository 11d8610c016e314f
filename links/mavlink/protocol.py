"""The MAVLink mission protocol, client side, as I/O-free state machines.

A transfer never touches a socket or a clock: it is given messages and the time, and
returns the messages to send. :func:`run_transfer` drives one with a ``send`` and a
``receive`` function, so the pymavlink backend, the in-memory tests and the benchmark run
the same code.

Upload (GCS → vehicle)::

    MISSION_COUNT(n) ─▶            ◀─ MISSION_REQUEST_INT(0)   (or legacy MISSION_REQUEST)
    MISSION_ITEM_INT(0) ─▶         ◀─ MISSION_REQUEST_INT(1)
    …                              ◀─ MISSION_ACK(result)

Download (read-back)::

    MISSION_REQUEST_LIST ─▶        ◀─ MISSION_COUNT(n)
    MISSION_REQUEST_INT(0) ─▶      ◀─ MISSION_ITEM_INT(0)
    …  MISSION_ACK(ACCEPTED) ─▶

Timeouts and retries follow the protocol's defaults (:class:`Timeouts`): the message
last sent is sent again when no answer came within ``count_s`` (MISSION_COUNT,
MISSION_REQUEST_LIST) or ``item_s`` (items, item requests), at most ``retries`` times in a
row; each step forward (a new item requested or received) resets the count. After the
last retry the transfer fails with :class:`~links.mavlink.errors.MavlinkTimeoutError`
and tells the vehicle with a ``MISSION_ACK(MAV_MISSION_OPERATION_CANCELLED)``.

Whatever the vehicle does, a transfer ends by its overall deadline, fixed when it
starts (:meth:`Timeouts.deadline_for`): a vehicle that keeps asking for item 0, or
cycles 0, 1, 0, 1, resets no timer that could keep it going. An item asked for more
than ``item_resends`` times over fails the upload at once, and a read-back whose count
exceeds ``max_items`` fails before any item is asked for. A ``MISSION_ACK`` other than
``MAV_MISSION_ACCEPTED`` fails it with :class:`~links.mavlink.errors.MissionNackError`,
but for ``MAV_MISSION_INVALID_SEQUENCE`` during an upload: ArduPilot sends it for an item
it did not ask for (our resend crossed its next request) and goes on waiting for the item
it asked for (re-asking about once a second), so the upload counts it, takes it as a
sign of life (the retry count starts again) and goes on, up to a cap and its deadline.
Legacy ``MISSION_REQUEST`` is answered with ``MISSION_ITEM_INT``, as the protocol asks.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

from links.mavlink.codec import Message, dialect
from links.mavlink.errors import (
    MissionProtocolError,
    MissionTooLongError,
)
from links.mavlink.items import MissionItem
from links.mavlink.timing import DEFAULT_TIMEOUTS, Timeouts
from links.mavlink.transfer import TransferBase

__all__ = [
    "DEFAULT_TIMEOUTS",
    "DownloadTransfer",
    "Timeouts",
    "Transfer",
    "UploadTransfer",
    "run_transfer",
]

_M = dialect


class UploadTransfer(TransferBase):
    """Upload of a mission (the items are sent exactly as given, renumbered by position).

    Args:
        items: the items to upload; item ``i`` is sent with ``seq = i``.
        mav: codec (see :func:`links.mavlink.codec.codec`) that builds our messages.
        target_system, target_component: the vehicle.
        mission_type: ``MAV_MISSION_TYPE``.
        timeouts: protocol timing.
    """

    operation = "upload"

    def __init__(
        self,
        items: Sequence[MissionItem],
        mav: Any,
        target_system: int,
        target_component: int,
        mission_type: int = _M.MAV_MISSION_TYPE_MISSION,
        timeouts: Timeouts = DEFAULT_TIMEOUTS,
    ) -> None:
        super().__init__(mav, target_system, target_component, mission_type, timeouts)
        self.items = tuple(
            replace(it, seq=i, mission_type=mission_type) for i, it in enumerate(items)
        )
        self.highest_requested = -1
        self.sent_times = [0] * len(self.items)
        self.result: tuple[MissionItem, ...] = ()
        self.out_of_sequence = 0  # INVALID_SEQUENCE NACKs taken as "not that one"

    def _final_nack(self) -> bool:
        """An INVALID_SEQUENCE NACK ends the upload only when the vehicle never asked for
        an item, or has NACKed more items than the resend cap allows over the mission."""
        cap = (self.timeouts.item_resends + 1) * max(len(self.items), 1)
        return self.highest_requested < 0 or self.out_of_sequence >= cap

    def _progress_text(self) -> str:
        return f"{self.highest_requested + 1} of {len(self.items)} items asked for"

    def start(self, now: float) -> list[Message]:
        """Begin: send MISSION_COUNT."""
        self._set_deadline(now, self.timeouts.deadline_for(len(self.items)))
        count = self.mav.mission_count_encode(
            self.target_system, self.target_component, len(self.items), self.mission_type
        )
        waiting = "MISSION_ACK" if not self.items else "MISSION_REQUEST for item 0"
        return self._send(count, now, waiting, self.timeouts.count_s)

    def handle(self, msg: Message, now: float) -> list[Message]:
        """React to one received message; returns messages to send."""
        if self.done or not self._ours(msg):
            return []
        kind = msg.get_type()
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(msg.seq)
            if not 0 <= seq < len(self.items):
                self._finish(
                    MissionProtocolError(
                        f"vehicle requested item {seq} of a {len(self.items)}-item mission"
                    )
                )
                return [self._cancel()]
            if seq > self.highest_requested:
                self.highest_requested = seq
                self._progress()
            self.sent_times[seq] += 1
            if self.sent_times[seq] > self.timeouts.item_resends + 1:
                self._finish(
                    MissionProtocolError(
                        f"the vehicle asked for item {seq} of {len(self.items)} "
                        f"{self.sent_times[seq]} times (at most "
                        f"{self.timeouts.item_resends + 1}): the upload makes no progress"
                    )
                )
                return [self._cancel()]
            item = self.items[seq].to_message(self.mav, self.target_system, self.target_component)
            last = seq == len(self.items) - 1
            waiting = "MISSION_ACK" if last else f"MISSION_REQUEST for item {seq + 1}"
            return self._send(item, now, waiting, self.timeouts.item_s)
        if kind == "MISSION_ACK":
            if int(msg.type) == _M.MAV_MISSION_INVALID_SEQUENCE and not self._final_nack():
                # ArduPilot's answer to an item it did not ask for (our resend crossed its
                # next request); it goes on waiting for the one it asked for: not the end
                self.out_of_sequence += 1
                self._retries_left = self.timeouts.retries  # it is alive: wait for its re-ask
                return []
            if int(msg.type) != _M.MAV_MISSION_ACCEPTED:
                return self._nack(msg)
            if self.items and self.highest_requested < 0:
                return []  # a stale ACK of an earlier transfer: this one has not begun
            if self.highest_requested != len(self.items) - 1:
                self._finish(
                    MissionProtocolError(
                        f"MISSION_ACK accepted after {self.highest_requested + 1} of "
                        f"{len(self.items)} items were requested"
                    )
                )
                return []
            self.result = self.items
            self._finish()
        return []


class DownloadTransfer(TransferBase):
    """Download (read-back) of the vehicle's mission.

    The items come back as the vehicle reports them (``result``), numbered from 0.
    """

    operation = "download"

    def __init__(
        self,
        mav: Any,
        target_system: int,
        target_component: int,
        mission_type: int = _M.MAV_MISSION_TYPE_MISSION,
        timeouts: Timeouts = DEFAULT_TIMEOUTS,
    ) -> None:
        super().__init__(mav, target_system, target_component, mission_type, timeouts)
        self.count: int | None = None
        self._items: list[MissionItem] = []
        self.result: tuple[MissionItem, ...] = ()

    def _progress_text(self) -> str:
        if self.count is None:
            return "no MISSION_COUNT received"
        return f"{len(self._items)} of {self.count} items received"

    def start(self, now: float) -> list[Message]:
        """Begin: send MISSION_REQUEST_LIST."""
        self._set_deadline(now, self.timeouts.deadline_for(0))
        req = self.mav.mission_request_list_encode(
            self.target_system, self.target_component, self.mission_type
        )
        return self._send(req, now, "MISSION_COUNT", self.timeouts.count_s)

    def _request(self, seq: int, now: float) -> list[Message]:
        req = self.mav.mission_request_int_encode(
            self.target_system, self.target_component, seq, self.mission_type
        )
        return self._send(req, now, f"MISSION_ITEM_INT {seq}", self.timeouts.item_s)

    def _accept(self) -> list[Message]:
        self.result = tuple(self._items)
        self._finish()
        return [
            self.mav.mission_ack_encode(
                self.target_system,
                self.target_component,
                _M.MAV_MISSION_ACCEPTED,
                self.mission_type,
            )
        ]

    def handle(self, msg: Message, now: float) -> list[Message]:
        """React to one received message; returns messages to send."""
        if self.done or not self._ours(msg):
            return []
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            if self.count is not None:
                return []  # a duplicate answer to a resent MISSION_REQUEST_LIST
            self.count = int(msg.count)
            self._progress()
            if self.count > self.timeouts.max_items:
                self._finish(MissionTooLongError(self.count, self.timeouts.max_items))
                return []
            if self.timeouts.deadline_s is None:  # the count is known (and capped) once
                self._set_deadline(
                    self.deadline - self.budget_s, self.timeouts.deadline_for(self.count)
                )
            if self.count == 0:
                return self._accept()
            return self._request(0, now)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and self.count is not None:
            seq = int(msg.seq)
            if seq != len(self._items):
                return []  # a late duplicate; the timer resends our request
            self._items.append(MissionItem.from_message(msg))
            self._progress()
            if len(self._items) == self.count:
                return self._accept()
            return self._request(len(self._items), now)
        if kind == "MISSION_ACK" and int(msg.type) != _M.MAV_MISSION_ACCEPTED:
            return self._nack(msg)
        return []


Transfer = UploadTransfer | DownloadTransfer


def run_transfer(
    transfer: Transfer,
    *,
    send: Callable[[Message], None],
    receive: Callable[[float], Message | None],
    clock: Callable[[], float] = time.monotonic,
) -> tuple[MissionItem, ...]:
    """Drive ``transfer`` to its end.

    Args:
        transfer: a fresh :class:`UploadTransfer` or :class:`DownloadTransfer`.
        send: sends one message object.
        receive: returns the next received message, waiting at most the given seconds,
            or ``None``.
        clock: monotonic time in seconds.

    Returns:
        the uploaded items (upload) or the items read back (download).

    Raises:
        MavlinkError: the transfer's error (timeout, NACK, protocol error). The time taken
            is bounded by the transfer's overall deadline, whatever the vehicle sends.
    """
    for msg in transfer.start(clock()):
        send(msg)
    while not transfer.done:
        wait = max(0.0, min(transfer.next_deadline - clock(), 0.1))
        msg = receive(wait)
        now = clock()
        out = transfer.handle(msg, now) if msg is not None else []
        out += transfer.poll(now)
        for m in out:
            send(m)
    if transfer.error is not None:
        raise transfer.error
    return transfer.result

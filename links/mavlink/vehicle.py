"""The pymavlink backend: a vehicle link over a pymavlink connection.

:meth:`PymavlinkVehicle.connect` opens the URL (:mod:`links.mavlink.connection`) and
waits for an autopilot's heartbeat; the first one (or the one from ``target_system``)
fixes the target system and component and the autopilot family. We speak as
:class:`~links.mavlink.identity.Identity` says: by default as the vehicle's companion
computer (its system id, component 191, an onboard-controller heartbeat once a second;
before the vehicle is heard, on links where it learns our address from us, with a
provisional system id). :meth:`PymavlinkVehicle.wait_ready` waits for a position fit
to use (:mod:`links.mavlink.readiness`). Mission transfers run the state machines of
:mod:`links.mavlink.protocol`; ArduPilot's home item is handled by
:mod:`links.mavlink.autopilots`. A link that ends (EOF, reset) raises
:class:`~links.mavlink.errors.LinkClosedError` from whatever call was reading it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

from links.mavlink.autopilots import Autopilot, from_wire, to_wire
from links.mavlink.codec import Message, dialect, enum_name
from links.mavlink.connection import open_connection
from links.mavlink.errors import CommandError, MavlinkTimeoutError, NoPositionError
from links.mavlink.identity import COMPANION, Identity
from links.mavlink.items import MissionItem
from links.mavlink.link import GlobalPosition, HomePosition, Progress, VehicleInfo
from links.mavlink.protocol import DownloadTransfer, UploadTransfer, run_transfer
from links.mavlink.readiness import Readiness, home_from_message
from links.mavlink.timing import DEFAULT_TIMEOUTS, Timeouts
from links.mavlink.urls import LinkUrl, check_bind, parse_url

_M = dialect
_HEARTBEAT_S = 1.0
_READY_STREAMS_HZ = {
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    _M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
}
_ARDUPILOT_STREAMS_HZ = {_M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 2.0}
_ASK_AGAIN_S = 2.0


class PymavlinkVehicle:
    """A connected vehicle (use :meth:`connect`).

    Attributes:
        info: target system/component and autopilot family.
        timeouts: mission protocol timing.
    """

    def __init__(
        self,
        conn: Any,
        info: VehicleInfo,
        timeouts: Timeouts,
        clock: Callable[[], float] = time.monotonic,
        identity: Identity = COMPANION,
        speak_first: bool = True,
    ) -> None:
        self._conn = conn
        self.info = info
        self.timeouts = timeouts
        self.identity = identity
        self.readiness = Readiness()
        self._clock = clock
        self._next_heartbeat = 0.0
        self._speak_first = speak_first

    # -- connecting -------------------------------------------------------------------------
    @classmethod
    def connect(
        cls,
        url: str | LinkUrl,
        *,
        target_system: int | None = None,
        heartbeat_timeout_s: float = 5.0,
        timeouts: Timeouts = DEFAULT_TIMEOUTS,
        identity: Identity = COMPANION,
        autopilot: Autopilot | None = None,
        allow_all_interfaces: bool = False,
    ) -> PymavlinkVehicle:
        """Open ``url`` and wait for a vehicle's heartbeat.

        Args:
            url: connection URL (see :mod:`links.mavlink.urls`).
            target_system: only accept this system id (None: the first autopilot heard).
            heartbeat_timeout_s: how long to wait for the heartbeat, seconds.
            timeouts: mission protocol timing.
            identity: our own ids (default: the vehicle's companion computer).
            autopilot: override the family read from the heartbeat.
            allow_all_interfaces: let a listening URL bind every interface.

        Raises:
            UrlError, MavlinkConnectionError, MavlinkTimeoutError.
        """
        link_url = parse_url(url) if isinstance(url, str) else url
        check_bind(link_url, allow_all_interfaces=allow_all_interfaces)
        conn = open_connection(
            link_url,
            source_system=identity.system_for(target_system),
            source_component=identity.component_id,
        )
        vehicle = cls(
            conn,
            VehicleInfo(0, 0, Autopilot.GENERIC),
            timeouts,
            identity=identity,
            speak_first=link_url.speaks_first,
        )
        try:
            vehicle._identify(target_system, heartbeat_timeout_s, autopilot)
        except BaseException:
            vehicle.close()
            raise
        return vehicle

    def _identify(
        self, target_system: int | None, timeout_s: float, autopilot: Autopilot | None
    ) -> None:
        """Wait for the autopilot's heartbeat, fill :attr:`info` from it and take our
        system id from it (unless the identity names one)."""
        hb = self._wait_heartbeat(target_system, timeout_s)
        family = autopilot or Autopilot.from_heartbeat(int(hb.autopilot))
        self.info = VehicleInfo(hb.get_srcSystem(), hb.get_srcComponent(), family)
        self._conn.mav.srcSystem = self.identity.system_for(self.info.system_id)
        self._conn.mav.srcComponent = self.identity.component_id
        self._speak_first = True
        self._next_heartbeat = 0.0

    @property
    def source(self) -> tuple[int, int]:
        """Our (system id, component id) on the link."""
        return int(self._conn.mav.srcSystem), int(self._conn.mav.srcComponent)

    def close(self) -> None:
        """Close the connection. Idempotent."""
        if self._conn is not None:
            try:
                self._conn.close()
            finally:
                self._conn = None

    def __enter__(self) -> PymavlinkVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- low level ----------------------------------------------------------------------------
    def _heartbeat_if_due(self) -> None:
        now = self._clock()
        if self._speak_first and now >= self._next_heartbeat:
            self._next_heartbeat = now + _HEARTBEAT_S
            self._conn.mav.heartbeat_send(
                self.identity.mav_type, _M.MAV_AUTOPILOT_INVALID, 0, 0, _M.MAV_STATE_ACTIVE
            )

    def send(self, msg: Message) -> None:
        """Send one message object."""
        self._conn.mav.send(msg)

    def receive(self, timeout_s: float) -> Message | None:
        """Next message from anyone within ``timeout_s`` seconds, or None."""
        end = self._clock() + timeout_s
        while True:
            self._heartbeat_if_due()
            msg = self._conn.recv_msg()
            if msg is not None and msg.get_type() != "BAD_DATA":
                return msg
            left = end - self._clock()
            if left <= 0:
                return None
            self._conn.select(min(left, 0.05))

    def _from_target(self, msg: Message) -> bool:
        return msg.get_srcSystem() == self.info.system_id

    def _wait(
        self, what: str, timeout_s: float, accept: Callable[[Message], bool]
    ) -> Message | None:
        end = self._clock() + timeout_s
        while (left := end - self._clock()) > 0:
            msg = self.receive(min(left, 0.1))
            if msg is not None and accept(msg):
                return msg
        return None

    def _wait_heartbeat(self, target_system: int | None, timeout_s: float) -> Message:
        def accept(m: Message) -> bool:
            if m.get_type() != "HEARTBEAT" or m.autopilot == _M.MAV_AUTOPILOT_INVALID:
                return False
            if m.type in (_M.MAV_TYPE_GCS, _M.MAV_TYPE_ONBOARD_CONTROLLER):
                return False
            return target_system is None or m.get_srcSystem() == target_system

        hb = self._wait("heartbeat", timeout_s, accept)
        if hb is None:
            who = f"system {target_system}" if target_system else "any vehicle"
            raise MavlinkTimeoutError(f"a heartbeat from {who}", timeout_s)
        return hb

    def command(
        self,
        command: int,
        params: Sequence[float] = (),
        *,
        timeout_s: float = 1.0,
        retries: int = 3,
    ) -> None:
        """Send COMMAND_LONG and wait for its COMMAND_ACK (resending with ``confirmation``
        counting up).

        Raises:
            CommandError: the ACK's result is not MAV_RESULT_ACCEPTED.
            MavlinkTimeoutError: no ACK after ``retries`` resends.
        """
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        name = enum_name("MAV_CMD", command)
        for confirmation in range(retries + 1):
            self._conn.mav.command_long_send(
                self.info.system_id, self.info.component_id, command, confirmation, *p
            )
            ack = self._wait(
                f"COMMAND_ACK for {name}",
                timeout_s,
                lambda m: (
                    m.get_type() == "COMMAND_ACK" and self._from_target(m) and m.command == command
                ),
            )
            if ack is None:
                continue
            if ack.result == _M.MAV_RESULT_IN_PROGRESS:
                continue
            if ack.result != _M.MAV_RESULT_ACCEPTED:
                raise CommandError(name, enum_name("MAV_RESULT", ack.result))
            return
        raise MavlinkTimeoutError(f"COMMAND_ACK for {name}", timeout_s * (retries + 1))

    def set_message_interval(self, message_id: int, rate_hz: float, timeout_s: float = 1.0) -> None:
        """Ask for ``message_id`` at ``rate_hz`` (MAV_CMD_SET_MESSAGE_INTERVAL)."""
        interval_us = 1e6 / rate_hz if rate_hz > 0 else -1
        self.command(
            _M.MAV_CMD_SET_MESSAGE_INTERVAL, (message_id, interval_us), timeout_s=timeout_s
        )

    # -- telemetry ----------------------------------------------------------------------------
    def _ask_streams(self, done: set[int]) -> None:
        """Ask (without waiting for the ACK) for the messages readiness needs."""
        rates = dict(_READY_STREAMS_HZ)
        if self.info.autopilot is Autopilot.ARDUPILOT:
            rates.update(_ARDUPILOT_STREAMS_HZ)
        for msg_id, rate_hz in rates.items():
            if msg_id not in done:
                self._send_command(_M.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, 1e6 / rate_hz))
        if _M.MAVLINK_MSG_ID_HOME_POSITION not in done:
            self._send_command(_M.MAV_CMD_REQUEST_MESSAGE, (_M.MAVLINK_MSG_ID_HOME_POSITION,))

    def _send_command(self, command: int, params: Sequence[float]) -> None:
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        self._conn.mav.command_long_send(
            self.info.system_id, self.info.component_id, command, 0, *p
        )

    def wait_ready(
        self,
        timeout_s: float = 120.0,
        progress: Progress | None = None,
        progress_every_s: float = 5.0,
    ) -> tuple[GlobalPosition, HomePosition]:
        """Wait for a position fit to use and the home it agrees with (see
        :mod:`links.mavlink.readiness`); calls ``progress(text)`` every
        ``progress_every_s`` with what it still waits for.

        Raises:
            NoPositionError: not ready within ``timeout_s``; says what was missing.
        """
        start = self._clock()
        end, next_report, next_ask = start + timeout_s, start + progress_every_s, start
        ready = self.readiness
        ready.position = ready.home = None  # a fresh position and home for this call
        seen: set[int] = set()
        while (now := self._clock()) < end:
            if now >= next_ask:
                self._ask_streams(seen)
                next_ask = now + _ASK_AGAIN_S
            if progress is not None and now >= next_report:
                progress(
                    f"waiting for {ready.waiting_for()} ({now - start:.0f} s of {timeout_s:.0f} s)"
                )
                next_report = now + progress_every_s
            msg = self.receive(min(end - now, 0.2))
            if msg is None or not self._from_target(msg):
                continue
            seen.add(msg.id)
            ready.update(msg)
            if (got := ready.ready()) is not None:
                return got
        raise NoPositionError(
            "a position fit to use", timeout_s, f"still waiting for {ready.waiting_for()}"
        )

    def position(self, timeout_s: float = 120.0) -> GlobalPosition:
        """The vehicle's position, once it is fit to use (:meth:`wait_ready`).

        Raises:
            NoPositionError: none within ``timeout_s``.
        """
        return self.wait_ready(timeout_s)[0]

    def home(self, timeout_s: float = 120.0) -> HomePosition:
        """The vehicle's home from HOME_POSITION (asked for with MAV_CMD_REQUEST_MESSAGE
        once a second).

        Raises:
            MavlinkTimeoutError: no valid HOME_POSITION within ``timeout_s``.
        """
        end = self._clock() + timeout_s
        while (left := end - self._clock()) > 0:
            self._send_command(_M.MAV_CMD_REQUEST_MESSAGE, (_M.MAVLINK_MSG_ID_HOME_POSITION,))
            msg = self._wait(
                "HOME_POSITION",
                min(left, 1.0),
                lambda m: (
                    m.get_type() == "HOME_POSITION"
                    and self._from_target(m)
                    and home_from_message(m) is not None
                ),
            )
            if msg is not None:
                home = home_from_message(msg)
                assert home is not None
                self.readiness.home = home
                return home
        raise MavlinkTimeoutError("a valid HOME_POSITION", timeout_s)

    # -- missions -----------------------------------------------------------------------------
    def _run(self, transfer: UploadTransfer | DownloadTransfer) -> tuple[MissionItem, ...]:
        return run_transfer(transfer, send=self.send, receive=self.receive, clock=self._clock)

    def upload_mission(self, items: Sequence[MissionItem]) -> None:
        """Upload ``items`` (numbered from 0; ArduPilot gets its home placeholder first).

        Raises:
            MissionNackError, MavlinkTimeoutError, MissionProtocolError.
        """
        wire = to_wire(items, self.info.autopilot)
        self._run(
            UploadTransfer(
                wire,
                self._conn.mav,
                self.info.system_id,
                self.info.component_id,
                timeouts=self.timeouts,
            )
        )

    def download_mission(self, max_items: int | None = None) -> tuple[MissionItem, ...]:
        """Read the mission back (ArduPilot's home item dropped), numbered from 0.

        Args:
            max_items: the most items expected (ArduPilot's home not counted); a vehicle
                that reports more fails the read-back at once (None: ``timeouts.max_items``).
        """
        timeouts = self.timeouts
        if max_items is not None:
            wire_max = max_items + int(self.info.autopilot.home_at_seq0)
            timeouts = replace(timeouts, max_items=max(1, wire_max))
        raw = self._run(
            DownloadTransfer(
                self._conn.mav, self.info.system_id, self.info.component_id, timeouts=timeouts
            )
        )
        return from_wire(raw, self.info.autopilot)

    def start_mission(self, timeout_s: float = 1.0) -> None:
        """Arm and start the mission (MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_MISSION_START).

        Raises:
            CommandError: the vehicle refused (e.g. no mission, pre-arm checks).
        """
        self.command(_M.MAV_CMD_COMPONENT_ARM_DISARM, (1,), timeout_s=timeout_s)
        self.command(_M.MAV_CMD_MISSION_START, (0, 0), timeout_s=timeout_s)

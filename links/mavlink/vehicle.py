"""The pymavlink backend: a vehicle link over a pymavlink connection.

:meth:`PymavlinkVehicle.connect` opens the URL, sends GCS heartbeats (so a vehicle
listening on UDP learns our address), and waits for an autopilot's heartbeat; the first
one (or the one from ``target_system``) fixes the target system and component and the
autopilot family. Mission transfers run the state machines of
:mod:`links.mavlink.protocol`; ArduPilot's home item is handled by
:mod:`links.mavlink.autopilots`.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from typing import Any

from links.mavlink.autopilots import Autopilot, from_wire, to_wire
from links.mavlink.codec import Message, dialect, enum_name, mavutil
from links.mavlink.errors import (
    CommandError,
    MavlinkConnectionError,
    MavlinkTimeoutError,
    NoPositionError,
)
from links.mavlink.items import MissionItem, e7_to_deg
from links.mavlink.link import GlobalPosition, HomePosition, VehicleInfo, valid_position
from links.mavlink.protocol import (
    DEFAULT_TIMEOUTS,
    DownloadTransfer,
    Timeouts,
    UploadTransfer,
    run_transfer,
)
from links.mavlink.urls import LinkUrl, parse_url

_M = dialect
_GCS_HEARTBEAT_S = 1.0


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
    ) -> None:
        self._conn = conn
        self.info = info
        self.timeouts = timeouts
        self._clock = clock
        self._next_heartbeat = 0.0

    # -- connecting -------------------------------------------------------------------------
    @classmethod
    def connect(
        cls,
        url: str | LinkUrl,
        *,
        target_system: int | None = None,
        heartbeat_timeout_s: float = 5.0,
        timeouts: Timeouts = DEFAULT_TIMEOUTS,
        source_system: int = 255,
        source_component: int = _M.MAV_COMP_ID_MISSIONPLANNER,
        autopilot: Autopilot | None = None,
    ) -> PymavlinkVehicle:
        """Open ``url`` and wait for a vehicle's heartbeat.

        Args:
            url: connection URL (see :mod:`links.mavlink.urls`).
            target_system: only accept this system id (None: the first autopilot heard).
            heartbeat_timeout_s: how long to wait for the heartbeat, seconds.
            timeouts: mission protocol timing.
            source_system, source_component: our own ids.
            autopilot: override the family read from the heartbeat.

        Raises:
            UrlError, MavlinkConnectionError, MavlinkTimeoutError.
        """
        link_url = parse_url(url) if isinstance(url, str) else url
        try:
            if link_url.scheme == "serial":
                conn = mavutil.mavlink_connection(
                    link_url.device,
                    baud=link_url.baud,
                    source_system=source_system,
                    source_component=source_component,
                )
            else:
                conn = mavutil.mavlink_connection(
                    link_url.pymavlink(),
                    source_system=source_system,
                    source_component=source_component,
                    retries=0,
                )
        except (OSError, ConnectionError) as exc:
            raise MavlinkConnectionError(f"cannot open {link_url}: {exc}") from exc
        except Exception as exc:  # pymavlink raises bare Exception on TCP connect failure
            raise MavlinkConnectionError(f"cannot open {link_url}: {exc}") from exc
        vehicle = cls(conn, VehicleInfo(0, 0, Autopilot.GENERIC), timeouts)
        try:
            vehicle._identify(target_system, heartbeat_timeout_s, autopilot)
        except BaseException:
            vehicle.close()
            raise
        return vehicle

    def _identify(
        self, target_system: int | None, timeout_s: float, autopilot: Autopilot | None
    ) -> None:
        """Wait for the autopilot's heartbeat and fill :attr:`info` from it."""
        hb = self._wait_heartbeat(target_system, timeout_s)
        family = autopilot or Autopilot.from_heartbeat(int(hb.autopilot))
        self.info = VehicleInfo(hb.get_srcSystem(), hb.get_srcComponent(), family)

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
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + _GCS_HEARTBEAT_S
            self._conn.mav.heartbeat_send(
                _M.MAV_TYPE_GCS, _M.MAV_AUTOPILOT_INVALID, 0, 0, _M.MAV_STATE_ACTIVE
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
            if m.type == _M.MAV_TYPE_GCS:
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
    def position(self, timeout_s: float = 5.0, rate_hz: float = 5.0) -> GlobalPosition:
        """The vehicle's position from GLOBAL_POSITION_INT, skipping (0, 0).

        Asks for the message at ``rate_hz`` first (best effort: an autopilot that
        refuses the command but streams anyway still works).

        Raises:
            NoPositionError: only invalid positions (or none) within ``timeout_s``.
        """
        end = self._clock() + timeout_s
        with contextlib.suppress(CommandError, MavlinkTimeoutError):
            self.command(
                _M.MAV_CMD_SET_MESSAGE_INTERVAL,
                (_M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e6 / rate_hz),
                timeout_s=min(0.5, timeout_s / 4),
                retries=0,
            )
        seen_invalid = 0

        def accept(m: Message) -> bool:
            nonlocal seen_invalid
            if m.get_type() != "GLOBAL_POSITION_INT" or not self._from_target(m):
                return False
            if not valid_position(e7_to_deg(m.lat), e7_to_deg(m.lon)):
                seen_invalid += 1
                return False
            return True

        msg = self._wait("GLOBAL_POSITION_INT", max(0.0, end - self._clock()), accept)
        if msg is None:
            # one may have arrived while we waited for the COMMAND_ACK: pymavlink keeps it
            last = self._conn.messages.get("GLOBAL_POSITION_INT")
            if last is not None and accept(last):
                msg = last
        if msg is None:
            detail = f"{seen_invalid} invalid (0, 0) positions seen" if seen_invalid else ""
            raise NoPositionError("a valid GLOBAL_POSITION_INT", timeout_s, detail)
        return GlobalPosition(
            e7_to_deg(msg.lat), e7_to_deg(msg.lon), msg.alt / 1000.0, msg.relative_alt / 1000.0
        )

    def home(self, timeout_s: float = 5.0) -> HomePosition:
        """The vehicle's home from HOME_POSITION (asked for with MAV_CMD_REQUEST_MESSAGE
        once a second).

        Raises:
            MavlinkTimeoutError: no valid HOME_POSITION within ``timeout_s``.
        """
        end = self._clock() + timeout_s
        while (left := end - self._clock()) > 0:
            self._conn.mav.command_long_send(
                self.info.system_id,
                self.info.component_id,
                _M.MAV_CMD_REQUEST_MESSAGE,
                0,
                _M.MAVLINK_MSG_ID_HOME_POSITION,
                0,
                0,
                0,
                0,
                0,
                0,
            )
            msg = self._wait(
                "HOME_POSITION",
                min(left, 1.0),
                lambda m: (
                    m.get_type() == "HOME_POSITION"
                    and self._from_target(m)
                    and valid_position(e7_to_deg(m.latitude), e7_to_deg(m.longitude))
                ),
            )
            if msg is not None:
                return HomePosition(
                    e7_to_deg(msg.latitude), e7_to_deg(msg.longitude), msg.altitude / 1000.0
                )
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

    def download_mission(self) -> tuple[MissionItem, ...]:
        """Read the mission back (ArduPilot's home item dropped), numbered from 0."""
        raw = self._run(
            DownloadTransfer(
                self._conn.mav,
                self.info.system_id,
                self.info.component_id,
                timeouts=self.timeouts,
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

"""The mock autopilot: messages and time in, messages out, no I/O.

:class:`MockAutopilot` routes what a GCS sends to the mission server
(:mod:`~links.mavlink.mock.missions`) and the command handler
(:mod:`~links.mavlink.mock.commands`), streams telemetry
(:mod:`~links.mavlink.mock.telemetry`) and, once started, flies its mission
(:mod:`~links.mavlink.mock.flight`). It builds message objects with a codec that has no
file; a runner (:mod:`~links.mavlink.mock.endpoint` on a socket,
:mod:`~links.mavlink.mock.memory` in memory) moves the bytes.
"""

from __future__ import annotations

import math

from links.mavlink.codec import Message, codec, dialect
from links.mavlink.items import MissionItem
from links.mavlink.mock.commands import Commands, Modes
from links.mavlink.mock.config import MockConfig
from links.mavlink.mock.flight import Flight, Geodetic
from links.mavlink.mock.missions import MissionServer, Upload
from links.mavlink.mock.telemetry import (
    StreamRates,
    autopilot_version,
    ekf_status,
    global_position,
    gps_raw,
    heartbeat,
    home_position,
)

_M = dialect


class MockAutopilot:
    """The mock's state machine. Feed it with :meth:`handle` and :meth:`tick`.

    Args:
        config: the vehicle.
        now: start time (seconds, any monotonic clock).
    """

    def __init__(self, config: MockConfig, now: float = 0.0) -> None:
        self.config = config
        self.persona = config.persona
        self.faults = config.faults
        self.mav = codec(config.sysid, _M.MAV_COMP_ID_AUTOPILOT1)
        self.t0 = now
        self.home = Geodetic(config.home_lat_deg, config.home_lon_deg, config.home_alt_m)
        self.flight = Flight(self.home, config.start_enu_m)
        self.modes = Modes()
        self.mission_server = MissionServer(config, self._send_at, on_new_mission=self._land)
        self.rates = StreamRates(config, now)
        self.commands = Commands(
            self.persona.autopilot, self.modes, self.mission_server, self.rates, self.message
        )
        self._outbox: list[tuple[float, Message]] = []
        self._last_tick = now
        self.heading_deg: float | None = None
        self.heard: dict[tuple[int, int], int] = {}
        """Who sent heartbeats: (system id, component id) → ``MAV_TYPE``."""

    # -- state, as tests and runners read it -------------------------------------------------
    @property
    def mission(self) -> list[MissionItem]:
        """The stored mission (ArduPilot: home first)."""
        return self.mission_server.mission

    @mission.setter
    def mission(self, items: list[MissionItem]) -> None:
        self.mission_server.mission = items

    @property
    def user_items(self) -> list[MissionItem]:
        """The mission without ArduPilot's home item."""
        return self.mission_server.user_items

    @property
    def current(self) -> int:
        return self.mission_server.current

    @property
    def upload(self) -> Upload | None:
        return self.mission_server.upload

    @property
    def stats(self) -> dict[str, int]:
        """Faults that happened: ``requests_lost``, ``items_lost``, ``rerequests``."""
        return self.mission_server.stats

    @property
    def flying(self) -> bool:
        return self.modes.flying

    @flying.setter
    def flying(self, value: bool) -> None:
        self.modes.flying = value

    @property
    def here(self) -> Geodetic:
        """Where the mock is."""
        return self.flight.here

    @property
    def lat_deg(self) -> float:
        return self.here.lat_deg

    @property
    def lon_deg(self) -> float:
        return self.here.lon_deg

    @property
    def alt_m(self) -> float:
        """Altitude, metres AMSL."""
        return self.here.alt_amsl_m

    def position(self) -> tuple[float, float, float]:
        """Current (lat_deg, lon_deg, alt_amsl_m)."""
        return self.here.lat_deg, self.here.lon_deg, self.here.alt_amsl_m

    def has_fix(self, now: float) -> bool:
        return now - self.t0 >= self.config.position_fix_after_s

    @property
    def hang_up(self) -> str | None:
        """``"eof"`` or ``"reset"`` once a fault asks the runner to end the link."""
        return self.mission_server.hang_up

    def _reported_position(self, now: float) -> Geodetic | None:
        """Where it says it is: None ((0, 0)) before the fix, or a drift from (0, 0)."""
        if self.has_fix(now):
            return self.here
        if self.config.drift_before_fix:
            t_s = now - self.t0
            return Geodetic(1e-5 * t_s, -6e-7 * t_s, -0.3 * t_s)  # ArduPlane's pre-fix walk
        return None

    # -- messages in ---------------------------------------------------------------------
    def handle(self, msg: Message, now: float) -> None:
        """Process one message received from a GCS."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.config.sysid):
            return
        gcs = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "HEARTBEAT":
            self.heard[gcs] = int(msg.type)
        elif kind == "COMMAND_LONG":
            result, follow = self.commands.handle(msg, now)
            ack = self.mav.command_ack_encode(int(msg.command), result, 0, 0, gcs[0], gcs[1])
            for m in (ack, *follow):
                self._send_at(m, now)
        elif kind.startswith("MISSION_"):
            self.mission_server.handle(msg, gcs, now)

    # -- messages out --------------------------------------------------------------------
    def _send_at(self, msg: Message, at_s: float) -> None:
        self._outbox.append((at_s, msg))

    def message(self, msg_id: int, now: float) -> Message | None:
        """The message ``msg_id`` as sent on request (None: not one the mock sends so)."""
        if msg_id == _M.MAVLINK_MSG_ID_HEARTBEAT:
            m = self.modes
            return heartbeat(
                self.mav,
                self.persona.autopilot,
                armed=m.armed,
                flying=m.flying,
                custom_mode=m.custom_mode,
            )
        if msg_id == _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            return global_position(
                self.mav,
                self._reported_position(now),
                self.home.alt_amsl_m,
                now - self.t0,
                self.heading_deg,
            )
        if msg_id == _M.MAVLINK_MSG_ID_GPS_RAW_INT:
            return gps_raw(self.mav, self.here if self.has_fix(now) else None, now - self.t0)
        if msg_id == _M.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
            return ekf_status(self.mav, self.has_fix(now))
        if msg_id == _M.MAVLINK_MSG_ID_HOME_POSITION:
            return home_position(self.mav, self.home) if self.has_fix(now) else None
        if msg_id == _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return autopilot_version(self.mav, self.config.sysid)
        return None

    def _streamed(self, msg_id: int, now: float) -> Message | None:
        """The message ``msg_id`` as streamed: home only once there is a fix."""
        if msg_id == _M.MAVLINK_MSG_ID_MISSION_CURRENT:
            return self.mav.mission_current_encode(self.current)
        if msg_id == _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return None
        return self.message(msg_id, now)

    # -- time ------------------------------------------------------------------------------
    def tick(self, now: float) -> list[Message]:
        """Advance to ``now``: fly, stream telemetry, time out transfers. Returns the
        messages to send now."""
        dt_s = max(0.0, now - self._last_tick)
        self._last_tick = now
        if self.modes.flying:
            self._fly(dt_s, now)
        self.mission_server.tick(now)
        for msg_id in self.rates.due(now):
            msg = self._streamed(msg_id, now)
            if msg is not None:
                self._send_at(msg, now)
        due = [m for t, m in self._outbox if t <= now]
        self._outbox = [(t, m) for t, m in self._outbox if t > now]
        return due

    def _land(self) -> None:
        """A new mission: stop flying the old one."""
        self.modes.flying = False

    def _fly(self, dt_s: float, now: float) -> None:
        mission, seq = self.mission_server.mission, self.mission_server.current
        if not 0 <= seq < len(mission):
            return
        item = mission[seq]
        if item.command > _M.MAV_CMD_NAV_LAST:  # a command, not a place: done at once
            self._next_item(seq, len(mission), now)
            return
        if self.persona.keeps_nav_yaw and math.isfinite(item.param4):
            self.heading_deg = item.param4 % 360.0
        for later in mission[seq + 1 :]:  # the commands up to the next place run with it
            if later.command <= _M.MAV_CMD_NAV_LAST:
                break
            if later.command == _M.MAV_CMD_CONDITION_YAW:
                self.heading_deg = later.param1 % 360.0
        c = self.config
        left = self.flight.towards(
            seq, item, speed_h_mps=c.speed_h_mps, speed_v_mps=c.speed_v_mps, dt_s=dt_s
        )
        if left <= c.acceptance_m and item.command != _M.MAV_CMD_NAV_LOITER_UNLIM:
            self._send_at(self.mav.mission_item_reached_encode(seq), now)
            self._next_item(seq, len(mission), now)

    def _next_item(self, seq: int, count: int, now: float) -> None:
        if seq + 1 < count:
            self.mission_server.current = seq + 1
        else:
            self.modes.flying = False

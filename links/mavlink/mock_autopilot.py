"""The mock vehicle's behaviour, with no I/O: an autopilot imitation fed messages and time.

:class:`MockAutopilot` answers the mission protocol (upload and read-back), commands
(``SET_MESSAGE_INTERVAL``, ``REQUEST_MESSAGE``, ``MISSION_START``, arming), streams
``HEARTBEAT`` from component 1, ``GLOBAL_POSITION_INT``, ``HOME_POSITION`` and
``MISSION_CURRENT``, and once started flies its mission with simple kinematics (constant
horizontal and vertical speeds on a local flat-earth approximation).

Personas (:class:`Persona`) imitate what the link must cope with:

- **ArduPilot**: asks for items with the legacy ``MISSION_REQUEST``; keeps seq 0 as home
  and overwrites whatever was uploaded there; reads seq 0 back as the current home in
  ``MAV_FRAME_GLOBAL`` (AMSL); returns items with the non-INT frame number, altitudes in
  whole centimetres; re-sends its request after ~1 s without an item and cancels an
  upload after ~8 s; one transfer at a time; reports position (0, 0) until its EKF
  origin is set (``position_fix_after_s``).
- **PX4**: asks with ``MISSION_REQUEST_INT``; no home item; re-sends its request after
  250 ms without an item (PX4's mission manager retry timeout) and gives up after 5 s.

``Persona(..., rerequest_s=None)`` makes a vehicle that never re-asks, so that only the
client's timers can recover a loss (used to prove that they do).

Faults (:class:`Faults`), drawn from a seeded RNG: lost requests (outgoing item requests
during upload, incoming item requests during read-back), lost items (incoming items
during upload, outgoing items during read-back), a NACK with a given ``MAV_MISSION_RESULT``
instead of accepting an upload, a delay on every mission reply, and no answer at all to
the mission protocol.

The runner (:mod:`links.mavlink.mock_vehicle`) moves bytes; this class never sees them.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field, replace

from links.mavlink.autopilots import Autopilot
from links.mavlink.codec import Message, codec, dialect
from links.mavlink.items import MissionItem, canonical_frame, deg_to_e7

_M = dialect
_EARTH_R_M = 6_378_137.0


@dataclass(frozen=True, slots=True)
class Persona:
    """Autopilot-specific behaviour of the mock (see the module docstring)."""

    autopilot: Autopilot
    legacy_requests: bool
    home_at_seq0: bool
    plain_frames_on_readback: bool
    rerequest_s: float | None
    idle_cancel_s: float
    z_quantum_m: float

    @classmethod
    def ardupilot(cls) -> Persona:
        return cls(Autopilot.ARDUPILOT, True, True, True, 1.0, 8.0, 0.01)

    @classmethod
    def px4(cls) -> Persona:
        return cls(Autopilot.PX4, False, False, False, 0.25, 5.0, 0.0)

    @classmethod
    def named(cls, name: str) -> Persona:
        """``"ardupilot"`` or ``"px4"``."""
        key = name.strip().lower()
        if key == "ardupilot":
            return cls.ardupilot()
        if key == "px4":
            return cls.px4()
        raise ValueError(f"unknown autopilot persona {name!r} (ardupilot or px4)")


@dataclass(frozen=True, slots=True)
class Faults:
    """Injected faults.

    Attributes:
        lose_requests: probability that an item request is lost (0..1).
        lose_items: probability that a mission item is lost (0..1).
        nack: ``MAV_MISSION_RESULT`` sent instead of accepting an upload (None: accept).
        delay_s: delay added to every mission-protocol reply, seconds.
        no_answer: ignore the mission protocol entirely.
        seed: RNG seed.
    """

    lose_requests: float = 0.0
    lose_items: float = 0.0
    nack: int | None = None
    delay_s: float = 0.0
    no_answer: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("lose_requests", "lose_items"):
            p = getattr(self, name)
            if not 0.0 <= p < 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {p}")
        if self.delay_s < 0:
            raise ValueError(f"delay_s must be >= 0, got {self.delay_s}")


@dataclass(frozen=True, slots=True)
class MockConfig:
    """Everything that defines a mock vehicle.

    Attributes:
        sysid: MAVLink system id (1..255); component is always 1 (autopilot).
        persona: autopilot behaviour.
        home_lat_deg, home_lon_deg, home_alt_m: home, degrees and metres AMSL.
        start_enu_m: initial position relative to home (east, north, up), metres.
        faults: injected faults.
        heartbeat_s: heartbeat period, seconds.
        position_s: GLOBAL_POSITION_INT period until changed by SET_MESSAGE_INTERVAL.
        position_fix_after_s: report (0, 0) for this long after start (ArduPilot's EKF).
        speed_h_mps, speed_v_mps: flight speeds, m/s.
        acceptance_m: distance at which a waypoint counts as reached, metres.
        max_items: more items than this gets ``MAV_MISSION_NO_SPACE``.
    """

    sysid: int = 1
    persona: Persona = field(default_factory=Persona.px4)
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    start_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    faults: Faults = field(default_factory=Faults)
    heartbeat_s: float = 1.0
    position_s: float = 0.5
    position_fix_after_s: float = 0.0
    speed_h_mps: float = 12.0
    speed_v_mps: float = 3.0
    acceptance_m: float = 1.0
    max_items: int = 700

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid must be 1..255, got {self.sysid}")
        if not (-90 <= self.home_lat_deg <= 90 and -180 <= self.home_lon_deg <= 180):
            raise ValueError("home latitude/longitude out of range")


@dataclass
class _Upload:
    gcs: tuple[int, int]
    count: int
    mission_type: int
    expected: int = 0
    received: list[MissionItem] = field(default_factory=list)
    last_activity: float = 0.0
    last_request: float = 0.0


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
        self.rng = random.Random(config.faults.seed)
        self.mav = codec(config.sysid, _M.MAV_COMP_ID_AUTOPILOT1)
        self.t0 = now
        lat, lon, alt = _offset(
            config.home_lat_deg, config.home_lon_deg, config.home_alt_m, config.start_enu_m
        )
        self.lat_deg, self.lon_deg, self.alt_m = lat, lon, alt
        self.mission: list[MissionItem] = self._initial_mission()
        self.upload: _Upload | None = None
        self.last_completed: tuple[tuple[int, int], int, int] | None = None
        self.current = 0
        self.flying = False
        self.armed = False
        self.custom_mode = 0
        self.intervals: dict[int, float] = {
            _M.MAVLINK_MSG_ID_HEARTBEAT: config.heartbeat_s,
            _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: config.position_s,
            _M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
            _M.MAVLINK_MSG_ID_HOME_POSITION: 5.0,
        }
        self._next_send: dict[int, float] = dict.fromkeys(self.intervals, now)
        self._outbox: list[tuple[float, Message]] = []
        self._last_tick = now
        self.uploads_completed = 0
        self.stats = {"requests_lost": 0, "items_lost": 0, "rerequests": 0}

    # -- geometry ---------------------------------------------------------------------------
    def _initial_mission(self) -> list[MissionItem]:
        return [self._home_item()] if self.persona.home_at_seq0 else []

    def _home_item(self) -> MissionItem:
        c = self.config
        return MissionItem(
            seq=0,
            frame=_M.MAV_FRAME_GLOBAL,
            command=_M.MAV_CMD_NAV_WAYPOINT,
            current=0,
            autocontinue=1,
            x=deg_to_e7(c.home_lat_deg),
            y=deg_to_e7(c.home_lon_deg),
            z=c.home_alt_m,
        )

    @property
    def user_items(self) -> list[MissionItem]:
        """The mission without ArduPilot's home item."""
        return self.mission[1:] if self.persona.home_at_seq0 else list(self.mission)

    def has_fix(self, now: float) -> bool:
        return now - self.t0 >= self.config.position_fix_after_s

    # -- sending ----------------------------------------------------------------------------
    def _reply(self, msg: Message, now: float) -> None:
        self._outbox.append((now + self.faults.delay_s, msg))

    def _now_msg(self, msg: Message, now: float) -> None:
        self._outbox.append((now, msg))

    def _request(self, up: _Upload, now: float) -> None:
        up.last_request = now
        if self.rng.random() < self.faults.lose_requests:
            self.stats["requests_lost"] += 1
            return
        sysid, compid = up.gcs
        if self.persona.legacy_requests:
            msg = self.mav.mission_request_encode(sysid, compid, up.expected, up.mission_type)
        else:
            msg = self.mav.mission_request_int_encode(sysid, compid, up.expected, up.mission_type)
        self._reply(msg, now)

    def _ack(self, gcs: tuple[int, int], result: int, mission_type: int, now: float) -> None:
        self._reply(self.mav.mission_ack_encode(gcs[0], gcs[1], result, mission_type), now)

    # -- receiving --------------------------------------------------------------------------
    def handle(self, msg: Message, now: float) -> None:
        """Process one message received from a GCS."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.config.sysid):
            return
        gcs = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "COMMAND_LONG":
            self._command(msg, gcs, now)
            return
        if not kind.startswith("MISSION_") or self.faults.no_answer:
            return
        mission_type = getattr(msg, "mission_type", _M.MAV_MISSION_TYPE_MISSION)
        if kind == "MISSION_COUNT":
            self._on_count(msg, gcs, mission_type, now)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(msg, gcs, now)
        elif kind == "MISSION_REQUEST_LIST":
            self._on_request_list(gcs, mission_type, now)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(msg, gcs, mission_type, now, legacy=kind == "MISSION_REQUEST")
        elif kind == "MISSION_CLEAR_ALL":
            self.mission = self._initial_mission()
            self.flying = False
            self._ack(gcs, _M.MAV_MISSION_ACCEPTED, mission_type, now)
        elif kind == "MISSION_SET_CURRENT":
            self.current = int(msg.seq)
        elif (
            kind == "MISSION_ACK"
            and self.upload is not None
            and self.upload.gcs == gcs
            and int(msg.type) == _M.MAV_MISSION_OPERATION_CANCELLED
        ):
            self.upload = None

    def _on_count(self, msg: Message, gcs: tuple[int, int], mission_type: int, now: float) -> None:
        if mission_type != _M.MAV_MISSION_TYPE_MISSION:
            self._ack(gcs, _M.MAV_MISSION_UNSUPPORTED, mission_type, now)
            return
        if self.upload is not None and self.upload.gcs != gcs:
            self._ack(gcs, _M.MAV_MISSION_DENIED, mission_type, now)  # one transfer at a time
            return
        count = int(msg.count)
        if self.faults.nack is not None:
            self._ack(gcs, self.faults.nack, mission_type, now)
            return
        if count > self.config.max_items:
            self._ack(gcs, _M.MAV_MISSION_NO_SPACE, mission_type, now)
            return
        if count == 0:
            self.mission = self._initial_mission()
            self.upload = None
            self._ack(gcs, _M.MAV_MISSION_ACCEPTED, mission_type, now)
            return
        self.upload = _Upload(gcs, count, mission_type, last_activity=now)
        self._request(self.upload, now)

    def _store(self, item: MissionItem) -> MissionItem:
        """How this autopilot keeps an item (frame number, altitude resolution)."""
        p = self.persona
        frame = canonical_frame(item.frame) if p.plain_frames_on_readback else item.frame
        z = item.z
        if p.z_quantum_m > 0:
            z = round(z / p.z_quantum_m) * p.z_quantum_m
        f32 = _float32
        return replace(
            item,
            frame=frame,
            z=z,
            current=0,
            param1=f32(item.param1),
            param2=f32(item.param2),
            param3=f32(item.param3),
            param4=f32(item.param4),
        )

    def _on_item(self, msg: Message, gcs: tuple[int, int], now: float) -> None:
        up = self.upload
        if up is None or up.gcs != gcs:
            done = self.last_completed
            if done is not None and done[0] == gcs and int(msg.seq) == done[1] - 1:
                self._ack(gcs, _M.MAV_MISSION_ACCEPTED, done[2], now)  # our ACK was lost
            return
        if self.rng.random() < self.faults.lose_items:
            self.stats["items_lost"] += 1
            return
        up.last_activity = now
        seq = int(msg.seq)
        if seq != up.expected:
            self._request(up, now)  # duplicate or out of order: ask for the one we need
            return
        item = MissionItem.from_message(msg)
        if self.persona.home_at_seq0 and seq == 0:
            item = self._home_item()  # ArduPilot overwrites item 0 with home
        up.received.append(self._store(item))
        up.expected += 1
        if up.expected < up.count:
            self._request(up, now)
            return
        self.mission = up.received
        self.current = 1 if self.persona.home_at_seq0 and len(self.mission) > 1 else 0
        self.flying = False
        self.upload = None
        self.last_completed = (gcs, up.count, up.mission_type)
        self.uploads_completed += 1
        self._ack(gcs, _M.MAV_MISSION_ACCEPTED, up.mission_type, now)

    def _on_request_list(self, gcs: tuple[int, int], mission_type: int, now: float) -> None:
        if mission_type != _M.MAV_MISSION_TYPE_MISSION:
            self._reply(self.mav.mission_count_encode(gcs[0], gcs[1], 0, mission_type), now)
            return
        if self.persona.home_at_seq0 and self.mission:
            self.mission[0] = self._home_item()  # read back reports the current home
        count = self.mav.mission_count_encode(gcs[0], gcs[1], len(self.mission), mission_type)
        self._reply(count, now)

    def _on_request(
        self, msg: Message, gcs: tuple[int, int], mission_type: int, now: float, *, legacy: bool
    ) -> None:
        if mission_type != _M.MAV_MISSION_TYPE_MISSION:
            return
        if self.rng.random() < self.faults.lose_requests:
            self.stats["requests_lost"] += 1
            return
        seq = int(msg.seq)
        if not 0 <= seq < len(self.mission):
            self._ack(gcs, _M.MAV_MISSION_INVALID_SEQUENCE, mission_type, now)
            return
        if self.rng.random() < self.faults.lose_items:
            self.stats["items_lost"] += 1
            return
        item = replace(self.mission[seq], current=int(seq == self.current))
        if legacy:
            out = item.to_legacy_message(self.mav, gcs[0], gcs[1])
        else:
            out = item.to_message(self.mav, gcs[0], gcs[1])
        self._reply(out, now)

    # -- commands ---------------------------------------------------------------------------
    def _command(self, msg: Message, gcs: tuple[int, int], now: float) -> None:
        cmd = int(msg.command)
        result = _M.MAV_RESULT_ACCEPTED
        follow: list[Message] = []
        if cmd == _M.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, interval_us = int(msg.param1), float(msg.param2)
            if interval_us < 0:
                self.intervals[msg_id] = math.inf
            elif interval_us == 0:
                self.intervals.pop(msg_id, None)
            else:
                self.intervals[msg_id] = interval_us / 1e6
                self._next_send[msg_id] = now
        elif cmd == _M.MAV_CMD_REQUEST_MESSAGE:
            one = self._message_by_id(int(msg.param1), now)
            if one is None:
                result = _M.MAV_RESULT_UNSUPPORTED
            else:
                follow.append(one)
        elif cmd == _M.MAV_CMD_GET_HOME_POSITION:
            follow.append(self._home_position())
        elif cmd == _M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            follow.append(self._autopilot_version())
        elif cmd == _M.MAV_CMD_MISSION_START:
            if not self.user_items:
                result = _M.MAV_RESULT_DENIED
            else:
                first = int(msg.param1)
                self.current = first if first > 0 else (1 if self.persona.home_at_seq0 else 0)
                self.custom_mode = (
                    self._ARDUPILOT_AUTO
                    if self.persona.autopilot is Autopilot.ARDUPILOT
                    else self._PX4_AUTO_MISSION
                )
                self.armed = True
                self.flying = True
        elif cmd == _M.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = bool(round(msg.param1))
            self.flying = self.armed and self.in_auto_mission and bool(self.user_items)
        elif cmd == _M.MAV_CMD_DO_SET_MODE:
            self._set_mode(msg)
            self.flying = self.armed and self.in_auto_mission and bool(self.user_items)
        elif cmd == _M.MAV_CMD_DO_SET_MISSION_CURRENT:
            self.current = int(msg.param1)
        else:
            result = _M.MAV_RESULT_UNSUPPORTED
        self._now_msg(self.mav.command_ack_encode(cmd, result, 0, 0, gcs[0], gcs[1]), now)
        for m in follow:
            self._now_msg(m, now)

    # Custom modes meaning "fly the mission": ArduPilot AUTO (3); PX4 main mode AUTO (4)
    # with sub mode MISSION (4), packed as main << 16 | sub << 24.
    _ARDUPILOT_AUTO = 3
    _PX4_AUTO_MISSION = (4 << 16) | (4 << 24)

    @property
    def in_auto_mission(self) -> bool:
        """True in the custom mode that flies the mission."""
        if self.persona.autopilot is Autopilot.ARDUPILOT:
            return self.custom_mode == self._ARDUPILOT_AUTO
        return self.custom_mode == self._PX4_AUTO_MISSION

    def _set_mode(self, msg: Message) -> None:
        p2 = 0 if math.isnan(msg.param2) else int(msg.param2)
        p3 = 0 if math.isnan(msg.param3) else int(msg.param3)
        if self.persona.autopilot is Autopilot.ARDUPILOT:
            self.custom_mode = p2
        else:
            self.custom_mode = (p2 << 16) | (p3 << 24)

    def _message_by_id(self, msg_id: int, now: float) -> Message | None:
        if msg_id == _M.MAVLINK_MSG_ID_HOME_POSITION:
            return self._home_position()
        if msg_id == _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self._autopilot_version()
        if msg_id == _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            return self._global_position(now)
        if msg_id == _M.MAVLINK_MSG_ID_HEARTBEAT:
            return self._heartbeat()
        return None

    # -- telemetry --------------------------------------------------------------------------
    def _heartbeat(self) -> Message:
        base = _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= _M.MAV_MODE_FLAG_SAFETY_ARMED
        if self.flying:
            base |= _M.MAV_MODE_FLAG_AUTO_ENABLED
        autopilot = (
            _M.MAV_AUTOPILOT_ARDUPILOTMEGA
            if self.persona.autopilot is Autopilot.ARDUPILOT
            else _M.MAV_AUTOPILOT_PX4
        )
        status = _M.MAV_STATE_ACTIVE if self.flying else _M.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(
            _M.MAV_TYPE_QUADROTOR, autopilot, base, self.custom_mode, status
        )

    def _global_position(self, now: float) -> Message:
        ms = int((now - self.t0) * 1000) & 0xFFFFFFFF
        if not self.has_fix(now):
            return self.mav.global_position_int_encode(ms, 0, 0, 0, 0, 0, 0, 0, 65535)
        rel = self.alt_m - self.config.home_alt_m
        return self.mav.global_position_int_encode(
            ms,
            deg_to_e7(self.lat_deg),
            deg_to_e7(self.lon_deg),
            round(self.alt_m * 1000),
            round(rel * 1000),
            0,
            0,
            0,
            65535,
        )

    def _home_position(self) -> Message:
        c = self.config
        return self.mav.home_position_encode(
            deg_to_e7(c.home_lat_deg),
            deg_to_e7(c.home_lon_deg),
            round(c.home_alt_m * 1000),
            0.0,
            0.0,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
        )

    def _autopilot_version(self) -> Message:
        caps = (
            _M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | _M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | _M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | _M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        )
        return self.mav.autopilot_version_encode(
            caps, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.config.sysid
        )

    def _periodic(self, msg_id: int, now: float) -> Message | None:
        if msg_id == _M.MAVLINK_MSG_ID_HEARTBEAT:
            return self._heartbeat()
        if msg_id == _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            return self._global_position(now)
        if msg_id == _M.MAVLINK_MSG_ID_HOME_POSITION:
            return self._home_position() if self.has_fix(now) else None
        if msg_id == _M.MAVLINK_MSG_ID_MISSION_CURRENT:
            return self.mav.mission_current_encode(self.current)
        return None

    # -- time -------------------------------------------------------------------------------
    def tick(self, now: float) -> list[Message]:
        """Advance to ``now``: fly, stream telemetry, time out transfers. Returns the
        messages to send now."""
        dt = max(0.0, now - self._last_tick)
        self._last_tick = now
        if self.flying:
            self._fly(dt, now)
        up = self.upload
        if up is not None:
            if now - up.last_activity > self.persona.idle_cancel_s:
                self.upload = None
                self._ack(up.gcs, _M.MAV_MISSION_OPERATION_CANCELLED, up.mission_type, now)
            elif self.persona.rerequest_s is not None and (
                now - up.last_request > self.persona.rerequest_s
            ):
                self.stats["rerequests"] += 1
                self._request(up, now)
        for msg_id, period in self.intervals.items():
            if not math.isfinite(period):
                continue
            if now >= self._next_send.get(msg_id, now):
                self._next_send[msg_id] = now + period
                msg = self._periodic(msg_id, now)
                if msg is not None:
                    self._now_msg(msg, now)
        due = [m for t, m in self._outbox if t <= now]
        self._outbox = [(t, m) for t, m in self._outbox if t > now]
        return due

    def _target(self, item: MissionItem) -> tuple[float, float, float]:
        lat, lon = item.lat_deg, item.lon_deg
        if item.x == 0 and item.y == 0:
            lat, lon = self.lat_deg, self.lon_deg
        frame = canonical_frame(item.frame)
        alt = item.z + (self.config.home_alt_m if frame == _M.MAV_FRAME_GLOBAL_RELATIVE_ALT else 0)
        return lat, lon, alt

    def _fly(self, dt: float, now: float) -> None:
        if not 0 <= self.current < len(self.mission):
            return
        item = self.mission[self.current]
        lat, lon, alt = self._target(item)
        east, north, up = _enu_between(self.lat_deg, self.lon_deg, self.alt_m, lat, lon, alt)
        horiz = math.hypot(east, north)
        step_h = min(horiz, self.config.speed_h_mps * dt)
        step_v = min(abs(up), self.config.speed_v_mps * dt)
        if horiz > 0:
            east, north = east * step_h / horiz, north * step_h / horiz
        else:
            east = north = 0.0
        self.lat_deg, self.lon_deg, self.alt_m = _offset(
            self.lat_deg, self.lon_deg, self.alt_m, (east, north, math.copysign(step_v, up))
        )
        left = math.hypot(horiz - step_h, abs(up) - step_v)
        if left <= self.config.acceptance_m and item.command != _M.MAV_CMD_NAV_LOITER_UNLIM:
            self._now_msg(self.mav.mission_item_reached_encode(self.current), now)
            if self.current + 1 < len(self.mission):
                self.current += 1
            else:
                self.flying = False

    def position(self) -> tuple[float, float, float]:
        """Current (lat_deg, lon_deg, alt_amsl_m)."""
        return self.lat_deg, self.lon_deg, self.alt_m


def _float32(value: float) -> float:
    import struct

    return struct.unpack("<f", struct.pack("<f", value))[0]


def _offset(
    lat_deg: float, lon_deg: float, alt_m: float, enu_m: tuple[float, float, float]
) -> tuple[float, float, float]:
    """Move by a small ENU offset on a local sphere (the mock's simple kinematics)."""
    east, north, up = enu_m
    lat = lat_deg + math.degrees(north / _EARTH_R_M)
    lon = lon_deg + math.degrees(east / (_EARTH_R_M * math.cos(math.radians(lat_deg))))
    return lat, lon, alt_m + up


def _enu_between(
    lat0: float, lon0: float, alt0: float, lat1: float, lon1: float, alt1: float
) -> tuple[float, float, float]:
    north = math.radians(lat1 - lat0) * _EARTH_R_M
    east = math.radians(lon1 - lon0) * _EARTH_R_M * math.cos(math.radians(lat0))
    return east, north, alt1 - alt0

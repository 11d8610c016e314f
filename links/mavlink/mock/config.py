"""What defines a mock vehicle: its persona (ArduPilot or PX4), its faults, its place.

The personas' behaviours are tabled in docs/mock-vehicle.md; ``Persona(...,
rerequest_s=None)`` makes a vehicle that never re-asks, so that only the client's timers
can recover a loss.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from links.mavlink.autopilots import Autopilot


@dataclass(frozen=True, slots=True)
class Persona:
    """Autopilot-specific behaviour of the mock.

    Attributes:
        autopilot: the family it claims in its heartbeat.
        legacy_requests: asks for items with ``MISSION_REQUEST`` (not ``_INT``).
        home_at_seq0: keeps home as mission item 0.
        plain_frames_on_readback: reports items with the non-INT frame number.
        rerequest_s: re-sends an item request after this long without an item, seconds
            (None: never).
        idle_cancel_s: cancels an upload after this long without an item, seconds.
        z_quantum_m: altitude resolution of stored items, metres (0: exact).
        keeps_nav_yaw: keeps (and flies) the yaw, param4, of navigation items; when
            false they read back 0 and a command without a position reads back in
            ``MAV_FRAME_GLOBAL``, as ArduPilot does.
        nacks_out_of_sequence: answers an uploaded item it did not ask for with
            ``MISSION_ACK(MAV_MISSION_INVALID_SEQUENCE)`` and goes on waiting for the one it
            asked for, as ArduPilot does; otherwise it asks again for the one it needs.
    """

    autopilot: Autopilot
    legacy_requests: bool
    home_at_seq0: bool
    plain_frames_on_readback: bool
    rerequest_s: float | None
    idle_cancel_s: float
    z_quantum_m: float
    keeps_nav_yaw: bool = True
    nacks_out_of_sequence: bool = False

    @classmethod
    def ardupilot(cls) -> Persona:
        """Legacy requests, home at seq 0, plain frames and centimetres on read-back,
        re-asks after 1 s, cancels after 8 s idle, drops the yaw of navigation items, NACKs
        an item it did not ask for (INVALID_SEQUENCE) without ending the upload."""
        return cls(
            Autopilot.ARDUPILOT,
            True,
            True,
            True,
            1.0,
            8.0,
            0.01,
            keeps_nav_yaw=False,
            nacks_out_of_sequence=True,
        )

    @classmethod
    def px4(cls) -> Persona:
        """``MISSION_REQUEST_INT``, no home item, re-asks after 250 ms, cancels after 5 s."""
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


REQUEST_PATTERNS = ("normal", "repeat", "cycle")
"""How the mock asks for items: in order, item 0 forever, or 0, 1, 0, 1, …"""
HANG_UPS = ("eof", "reset")
"""How the mock ends a TCP link: close it (EOF), or reset it (RST)."""


@dataclass(frozen=True, slots=True)
class Faults:
    """Injected faults of the mission protocol, drawn from a seeded RNG.

    Attributes:
        lose_requests: probability that an item request is lost (0..1): one the mock
            sends during an upload, or one it receives during a read-back.
        lose_items: probability that a mission item is lost (0..1): one the mock
            receives during an upload, or one it sends during a read-back.
        nack: ``MAV_MISSION_RESULT`` sent instead of accepting an upload (None: accept).
        delay_s: delay added to every mission-protocol reply, seconds.
        no_answer: ignore the mission protocol entirely (silence; heartbeats go on).
        requests: ``"normal"``; ``"repeat"``: ask for item 0 forever; ``"cycle"``: ask
            0, 1, 0, 1, … and never finish.
        readback_count: claim this many items on read-back (answering each request with
            a made-up item), None: the truth.
        hang_up: end the link (``"eof"`` or ``"reset"``; TCP and memory links) when a
            transfer begins (MISSION_COUNT or MISSION_REQUEST_LIST), None: never.
        seed: RNG seed.
    """

    lose_requests: float = 0.0
    lose_items: float = 0.0
    nack: int | None = None
    delay_s: float = 0.0
    no_answer: bool = False
    requests: str = "normal"
    readback_count: int | None = None
    hang_up: str | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("lose_requests", "lose_items"):
            p = getattr(self, name)
            if not 0.0 <= p < 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {p}")
        if self.delay_s < 0:
            raise ValueError(f"delay_s must be >= 0, got {self.delay_s}")
        if self.requests not in REQUEST_PATTERNS:
            raise ValueError(f"requests must be one of {REQUEST_PATTERNS}, got {self.requests!r}")
        if self.hang_up is not None and self.hang_up not in HANG_UPS:
            raise ValueError(f"hang_up must be one of {HANG_UPS}, got {self.hang_up!r}")
        if self.readback_count is not None and not 0 <= self.readback_count <= 65535:
            raise ValueError(f"readback_count must be 0..65535, got {self.readback_count}")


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
        position_fix_after_s: no fix for this long after start: no GPS fix, no home,
            position (0, 0) (ArduPilot's EKF) or drifting near it (``drift_before_fix``).
        drift_before_fix: before the fix, report a position drifting away from (0, 0),
            as ArduPlane does.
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
    drift_before_fix: bool = False
    speed_h_mps: float = 12.0
    speed_v_mps: float = 3.0
    acceptance_m: float = 1.0
    max_items: int = 700

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid must be 1..255, got {self.sysid}")
        if not (-90 <= self.home_lat_deg <= 90 and -180 <= self.home_lon_deg <= 180):
            raise ValueError("home latitude/longitude out of range")

"""The mission protocol, vehicle side: upload, read-back and clear, with injected faults.

:class:`MissionServer` is handed the ``send`` function it replies through (``send(msg,
at_s)``: send ``msg`` at time ``at_s``), so it never touches a socket. Upload follows
the protocol (``MISSION_COUNT`` → a request per item → ``MISSION_ACK``) as the persona
does it (legacy requests, home at seq 0, re-asking, idle cancel, one transfer at a
time); read-back answers ``MISSION_REQUEST_LIST`` and each item request. Faults come
from :class:`~links.mavlink.mock.config.Faults` and a RNG seeded with ``faults.seed``.
"""

from __future__ import annotations

import random
import struct
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from links.mavlink.codec import Message, codec, dialect
from links.mavlink.items import MissionItem, canonical_frame, deg_to_e7
from links.mavlink.mock.config import MockConfig

_M = dialect

Send = Callable[[Message, float], None]
"""``send(msg, at_s)``: send ``msg`` at time ``at_s`` (seconds, the autopilot's clock)."""

Gcs = tuple[int, int]
"""A ground station: (system id, component id)."""

_NAV_WITH_YAW = frozenset(
    (_M.MAV_CMD_NAV_WAYPOINT, _M.MAV_CMD_NAV_TAKEOFF, _M.MAV_CMD_NAV_LOITER_UNLIM)
)


@dataclass
class Upload:
    """An upload in progress."""

    gcs: Gcs
    count: int
    mission_type: int
    expected: int = 0
    received: list[MissionItem] = field(default_factory=list)
    last_activity: float = 0.0
    last_request: float = 0.0


class MissionServer:
    """The mock's mission and the protocol that changes it.

    Args:
        config: the vehicle (persona, faults, home, item limit).
        send: how replies leave (see :data:`Send`); a reply is sent ``faults.delay_s``
            after the message it answers.
        on_new_mission: called whenever the mission is replaced or cleared.

    Attributes:
        mission: the items as stored (ArduPilot: home first).
        current: the item being flown (MISSION_CURRENT).
        upload: the upload in progress, if any.
        stats: faults that happened (``requests_lost``, ``items_lost``), re-requests and
            items NACKed as out of sequence.
    """

    def __init__(
        self, config: MockConfig, send: Send, on_new_mission: Callable[[], None] = lambda: None
    ) -> None:
        self.config = config
        self.persona = config.persona
        self.faults = config.faults
        self.mav = codec(config.sysid, _M.MAV_COMP_ID_AUTOPILOT1)
        self.rng = random.Random(config.faults.seed)
        self._send = send
        self._on_new_mission = on_new_mission
        self.mission: list[MissionItem] = self._initial_mission()
        self.current = 0
        self.upload: Upload | None = None
        self.last_completed: tuple[Gcs, int, int] | None = None
        self.uploads_completed = 0
        self.hang_up: str | None = None
        self.stats = {"requests_lost": 0, "items_lost": 0, "rerequests": 0, "out_of_sequence": 0}

    # -- the mission ----------------------------------------------------------------------
    def _initial_mission(self) -> list[MissionItem]:
        return [self.home_item()] if self.persona.home_at_seq0 else []

    def home_item(self) -> MissionItem:
        """ArduPilot's item 0: home, AMSL."""
        c = self.config
        return MissionItem(
            seq=0,
            frame=_M.MAV_FRAME_GLOBAL,
            command=_M.MAV_CMD_NAV_WAYPOINT,
            x=deg_to_e7(c.home_lat_deg),
            y=deg_to_e7(c.home_lon_deg),
            z=c.home_alt_m,
        )

    @property
    def user_items(self) -> list[MissionItem]:
        """The mission without ArduPilot's home item."""
        return self.mission[1:] if self.persona.home_at_seq0 else list(self.mission)

    @property
    def first_seq(self) -> int:
        """The first item flown: 1 past ArduPilot's home, else 0."""
        return 1 if self.persona.home_at_seq0 else 0

    def _replace(self, items: list[MissionItem]) -> None:
        self.mission = items
        self._on_new_mission()

    def _store(self, item: MissionItem) -> MissionItem:
        """How this autopilot keeps an item (frame number, altitude resolution, float32)."""
        p = self.persona
        frame = canonical_frame(item.frame) if p.plain_frames_on_readback else item.frame
        z = item.z
        if p.z_quantum_m > 0:
            z = round(z / p.z_quantum_m) * p.z_quantum_m
        param4 = item.param4
        if not p.keeps_nav_yaw:
            if item.command in _NAV_WITH_YAW:
                param4 = 0.0
            elif item.command > _M.MAV_CMD_NAV_LAST:
                frame = _M.MAV_FRAME_GLOBAL
        return replace(
            item,
            frame=frame,
            z=z,
            current=0,
            param1=_float32(item.param1),
            param2=_float32(item.param2),
            param3=_float32(item.param3),
            param4=_float32(param4),
        )

    # -- sending --------------------------------------------------------------------------
    def _reply(self, msg: Message, now: float) -> None:
        self._send(msg, now + self.faults.delay_s)

    def _ack(self, gcs: Gcs, result: int, mission_type: int, now: float) -> None:
        self._reply(self.mav.mission_ack_encode(gcs[0], gcs[1], result, mission_type), now)

    def _lost(self, what: str, probability: float) -> bool:
        """Draw a loss; count it in ``stats[what]``."""
        if self.rng.random() < probability:
            self.stats[what] += 1
            return True
        return False

    def _request(self, up: Upload, now: float) -> None:
        up.last_request = now
        if self._lost("requests_lost", self.faults.lose_requests):
            return
        sysid, compid = up.gcs
        encode = (
            self.mav.mission_request_encode
            if self.persona.legacy_requests
            else self.mav.mission_request_int_encode
        )
        self._reply(encode(sysid, compid, up.expected, up.mission_type), now)

    # -- receiving ------------------------------------------------------------------------
    def handle(self, msg: Message, gcs: Gcs, now: float) -> None:
        """Process one ``MISSION_*`` message from ``gcs``."""
        if self.faults.no_answer:
            return
        kind = msg.get_type()
        mission_type = getattr(msg, "mission_type", _M.MAV_MISSION_TYPE_MISSION)
        if self.faults.hang_up is not None and kind in ("MISSION_COUNT", "MISSION_REQUEST_LIST"):
            self.hang_up = self.faults.hang_up  # the runner ends the link
            return
        if kind == "MISSION_COUNT":
            self._on_count(int(msg.count), gcs, mission_type, now)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(msg, gcs, now)
        elif kind == "MISSION_REQUEST_LIST":
            self._on_request_list(gcs, mission_type, now)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(int(msg.seq), gcs, mission_type, now, legacy=kind == "MISSION_REQUEST")
        elif kind == "MISSION_CLEAR_ALL":
            self._replace(self._initial_mission())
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

    def _on_count(self, count: int, gcs: Gcs, mission_type: int, now: float) -> None:
        if mission_type != _M.MAV_MISSION_TYPE_MISSION:
            self._ack(gcs, _M.MAV_MISSION_UNSUPPORTED, mission_type, now)
            return
        if self.upload is not None and self.upload.gcs != gcs:
            self._ack(gcs, _M.MAV_MISSION_DENIED, mission_type, now)  # one transfer at a time
            return
        if self.faults.nack is not None:
            self._ack(gcs, self.faults.nack, mission_type, now)
            return
        if count > self.config.max_items:
            self._ack(gcs, _M.MAV_MISSION_NO_SPACE, mission_type, now)
            return
        if count == 0:
            self._replace(self._initial_mission())
            self.upload = None
            self._ack(gcs, _M.MAV_MISSION_ACCEPTED, mission_type, now)
            return
        self.upload = Upload(gcs, count, mission_type, last_activity=now)
        self._request(self.upload, now)

    def _on_item(self, msg: Message, gcs: Gcs, now: float) -> None:
        up = self.upload
        if up is None or up.gcs != gcs:
            done = self.last_completed
            if done is not None and done[0] == gcs and int(msg.seq) == done[1] - 1:
                self._ack(gcs, _M.MAV_MISSION_ACCEPTED, done[2], now)  # our ACK was lost
            return
        if self._lost("items_lost", self.faults.lose_items):
            return
        up.last_activity = now
        seq = int(msg.seq)
        if seq != up.expected:  # a duplicate or out of order
            if self.persona.nacks_out_of_sequence:
                self.stats["out_of_sequence"] += 1
                self._ack(gcs, _M.MAV_MISSION_INVALID_SEQUENCE, up.mission_type, now)
            else:
                self._request(up, now)  # ask for the one we need
            return
        item = MissionItem.from_message(msg)
        if self.persona.home_at_seq0 and seq == 0:
            item = self.home_item()  # ArduPilot overwrites item 0 with home
        if self.faults.requests != "normal":
            self._misbehave(up, item, now)
            return
        up.received.append(self._store(item))
        up.expected += 1
        if up.expected < up.count:
            self._request(up, now)
            return
        self._replace(up.received)
        self.current = self.first_seq if len(self.mission) > self.first_seq else 0
        self.upload = None
        self.last_completed = (gcs, up.count, up.mission_type)
        self.uploads_completed += 1
        self._ack(gcs, _M.MAV_MISSION_ACCEPTED, up.mission_type, now)

    def _misbehave(self, up: Upload, item: MissionItem, now: float) -> None:
        """Ask for the wrong item: item 0 again (``repeat``), or the other of 0 and 1
        (``cycle``); never finish."""
        if self.faults.requests == "cycle" and up.count > 1:
            up.expected = 1 - up.expected if up.expected in (0, 1) else 0
        else:
            up.expected = 0
        up.received = [self._store(item)]
        self._request(up, now)

    def _on_request_list(self, gcs: Gcs, mission_type: int, now: float) -> None:
        if mission_type != _M.MAV_MISSION_TYPE_MISSION:
            self._reply(self.mav.mission_count_encode(gcs[0], gcs[1], 0, mission_type), now)
            return
        if self.persona.home_at_seq0 and self.mission:
            self.mission[0] = self.home_item()  # read back reports the current home
        n = len(self.mission) if self.faults.readback_count is None else self.faults.readback_count
        self._reply(self.mav.mission_count_encode(gcs[0], gcs[1], n, mission_type), now)

    def _on_request(
        self, seq: int, gcs: Gcs, mission_type: int, now: float, *, legacy: bool
    ) -> None:
        if mission_type != _M.MAV_MISSION_TYPE_MISSION:
            return
        if self._lost("requests_lost", self.faults.lose_requests):
            return
        claimed = self.faults.readback_count
        if claimed is not None and len(self.mission) <= seq < claimed:
            item = replace(self.home_item(), seq=seq)  # made up: the count was a lie
        elif not 0 <= seq < len(self.mission):
            self._ack(gcs, _M.MAV_MISSION_INVALID_SEQUENCE, mission_type, now)
            return
        else:
            item = self.mission[seq]
        if self._lost("items_lost", self.faults.lose_items):
            return
        item = replace(item, current=int(seq == self.current))
        encode = item.to_legacy_message if legacy else item.to_message
        self._reply(encode(self.mav, gcs[0], gcs[1]), now)

    # -- time -----------------------------------------------------------------------------
    def tick(self, now: float) -> None:
        """Cancel an idle upload, or re-ask for the item awaited, as the persona does."""
        up = self.upload
        if up is None:
            return
        if now - up.last_activity > self.persona.idle_cancel_s:
            self.upload = None
            self._ack(up.gcs, _M.MAV_MISSION_OPERATION_CANCELLED, up.mission_type, now)
        elif self.persona.rerequest_s is not None and (
            now - up.last_request > self.persona.rerequest_s
        ):
            self.stats["rerequests"] += 1
            self._request(up, now)


def _float32(value: float) -> float:
    """``value`` as a float32 would store it."""
    return struct.unpack("<f", struct.pack("<f", value))[0]

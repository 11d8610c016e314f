"""The mission protocol state machines against the mock autopilot, in memory.

Real MAVLink 2 bytes (the in-memory link: packed by one codec, parsed by the other) but
no sockets and a manual clock, so losses, NACKs and silence are deterministic and fast.
"""

from __future__ import annotations

import dataclasses

import pytest

from links.mavlink.autopilots import Autopilot, from_wire, to_wire
from links.mavlink.codec import codec, dialect
from links.mavlink.errors import MavlinkTimeoutError, MissionNackError, MissionProtocolError
from links.mavlink.items import MissionItem, compare_missions
from links.mavlink.mock.autopilot import MockAutopilot
from links.mavlink.mock.config import Faults, MockConfig, Persona
from links.mavlink.mock.memory import ManualClock, MemoryConnection
from links.mavlink.protocol import (
    DEFAULT_TIMEOUTS,
    DownloadTransfer,
    Timeouts,
    UploadTransfer,
    run_transfer,
)

M = dialect


class Wire:
    """GCS ↔ mock over the in-memory link (real MAVLink 2 frames) on a manual clock."""

    def __init__(self, mock: MockAutopilot) -> None:
        self.mock = mock
        self.clock = ManualClock()
        self.conn = MemoryConnection(mock, self.clock)
        self.gcs = self.conn.mav  # the codec the transfers build their messages with
        self.sent: list[str] = []

    @property
    def t(self) -> float:
        return self.clock()

    def send(self, msg) -> None:
        self.sent.append(msg.get_type())
        self.conn.mav.send(msg)

    def receive(self, timeout_s: float):
        self.conn.select(timeout_s)
        return self.conn.recv_msg()

    def run(self, transfer):
        return run_transfer(transfer, send=self.send, receive=self.receive, clock=self.clock)


def mission(n: int = 4) -> list[MissionItem]:
    return [
        MissionItem(
            i,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_WAYPOINT,
            x=473977420 + 1000 * i,
            y=85455940 - 700 * i,
            z=60.0 + 0.333 * i,
            param1=1.5,
        )
        for i in range(n)
    ]


def upload(wire: Wire, items, timeouts=DEFAULT_TIMEOUTS):
    wire_items = to_wire(items, wire.mock.persona.autopilot)
    return wire.run(
        UploadTransfer(wire_items, wire.gcs, wire.mock.config.sysid, 1, timeouts=timeouts)
    )


def download(wire: Wire, timeouts=DEFAULT_TIMEOUTS):
    raw = wire.run(DownloadTransfer(wire.gcs, wire.mock.config.sysid, 1, timeouts=timeouts))
    return raw, from_wire(raw, wire.mock.persona.autopilot)


@pytest.mark.parametrize("persona", [Persona.px4(), Persona.ardupilot()], ids=["px4", "ardupilot"])
def test_upload_and_read_back_match(persona: Persona) -> None:
    wire = Wire(MockAutopilot(MockConfig(persona=persona)))
    items = mission(6)
    upload(wire, items)
    raw, got = download(wire)
    assert compare_missions(items, list(got)) == []
    assert wire.mock.user_items and len(wire.mock.user_items) == 6
    if persona.autopilot is Autopilot.ARDUPILOT:
        # home at seq 0, AMSL, and the items came back with the non-INT frame number
        assert raw[0].frame == M.MAV_FRAME_GLOBAL and raw[0].z == pytest.approx(488.0)
        assert {it.frame for it in got} == {M.MAV_FRAME_GLOBAL_RELATIVE_ALT}
        assert "MISSION_REQUEST" not in wire.sent  # we never send legacy messages
    else:
        assert len(raw) == 6 and {it.frame for it in got} == {M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


def test_ardupilot_gets_a_placeholder_at_seq0() -> None:
    items = mission(2)
    wire_items = to_wire(items, Autopilot.ARDUPILOT)
    assert [it.seq for it in wire_items] == [0, 1, 2]
    assert wire_items[1:] == tuple(it.with_seq(i + 1) for i, it in enumerate(items))
    assert to_wire(items, Autopilot.PX4) == tuple(items)


@pytest.mark.parametrize("fault", ["lose_requests", "lose_items"])
@pytest.mark.parametrize(
    "persona",
    [Persona.px4(), Persona.ardupilot(), dataclasses.replace(Persona.px4(), rerequest_s=None)],
    ids=["px4", "ardupilot", "never-re-asks"],
)
def test_thirty_percent_loss_is_recovered(fault: str, persona: Persona) -> None:
    faults = Faults(**{fault: 0.3, "seed": 7})
    wire = Wire(MockAutopilot(MockConfig(persona=persona, faults=faults)))
    items = mission(20)
    upload(wire, items)
    _, got = download(wire)
    assert compare_missions(items, list(got)) == []
    lost = wire.mock.stats["requests_lost"] + wire.mock.stats["items_lost"]
    assert lost > 5  # the faults really happened


def test_without_retries_the_same_loss_fails() -> None:
    """The client's retries are what makes the loss test pass (it could fail): against a
    vehicle that never re-asks, the same losses without retries end in a timeout."""
    faults = Faults(lose_requests=0.3, seed=7)
    never_re_asks = dataclasses.replace(Persona.px4(), rerequest_s=None)
    wire = Wire(MockAutopilot(MockConfig(persona=never_re_asks, faults=faults)))
    with pytest.raises(MavlinkTimeoutError):
        upload(wire, mission(20), Timeouts(retries=0))


def test_nack_names_the_result() -> None:
    faults = Faults(nack=M.MAV_MISSION_NO_SPACE)
    wire = Wire(MockAutopilot(MockConfig(faults=faults)))
    with pytest.raises(MissionNackError) as info:
        upload(wire, mission(3))
    assert info.value.result_name == "MAV_MISSION_NO_SPACE"
    assert "MAV_MISSION_NO_SPACE" in str(info.value)


def test_silent_vehicle_times_out_after_the_retries() -> None:
    wire = Wire(MockAutopilot(MockConfig(faults=Faults(no_answer=True))))
    t = Timeouts(count_s=1.5, item_s=0.25, retries=5)
    with pytest.raises(MavlinkTimeoutError) as info:
        upload(wire, mission(3), t)
    # 1 send + 5 resends of MISSION_COUNT, 1.5 s apart, then a cancel
    assert wire.sent.count("MISSION_COUNT") == 6
    assert wire.sent[-1] == "MISSION_ACK"
    assert wire.t == pytest.approx(t.worst_case_silence_s, abs=0.05)
    assert "MISSION_REQUEST for item 0" in str(info.value)


def test_download_of_silent_vehicle_times_out() -> None:
    wire = Wire(MockAutopilot(MockConfig(faults=Faults(no_answer=True))))
    with pytest.raises(MavlinkTimeoutError, match="MISSION_COUNT"):
        download(wire, Timeouts(count_s=0.2, item_s=0.1, retries=2))
    assert wire.t == pytest.approx(0.6, abs=0.05)


def test_too_many_items_is_refused_with_no_space() -> None:
    wire = Wire(MockAutopilot(MockConfig(max_items=5)))
    with pytest.raises(MissionNackError, match="MAV_MISSION_NO_SPACE"):
        upload(wire, mission(6))


def test_delay_is_tolerated_when_below_the_timeout() -> None:
    wire = Wire(MockAutopilot(MockConfig(faults=Faults(delay_s=0.2))))
    upload(wire, mission(3))
    assert wire.t > 0.2 * 4  # every reply was late


def test_empty_mission_clears() -> None:
    wire = Wire(MockAutopilot(MockConfig()))
    upload(wire, mission(3))
    upload(wire, [])
    _, got = download(wire)
    assert got == ()


def test_premature_accept_is_a_protocol_error() -> None:
    gcs = codec(255, 190)
    veh = codec(1, 1)
    rx = codec(255, 190)
    t = UploadTransfer(mission(3), gcs, 1, 1)
    t.start(0.0)
    ack = rx.parse_buffer(veh.mission_ack_encode(255, 190, M.MAV_MISSION_ACCEPTED, 0).pack(veh))[0]
    t.handle(ack, 0.01)
    assert not t.done  # before any request: a stale ACK of an earlier upload, ignored
    req = rx.parse_buffer(veh.mission_request_int_encode(255, 190, 0, 0).pack(veh))[0]
    t.handle(req, 0.02)
    t.handle(ack, 0.03)
    assert t.done and isinstance(t.error, MissionProtocolError)  # accepted after 1 of 3


def test_messages_from_other_systems_are_ignored() -> None:
    gcs = codec(255, 190)
    other = codec(7, 1)
    rx = codec(255, 190)
    t = UploadTransfer(mission(3), gcs, 1, 1)
    t.start(0.0)
    req = rx.parse_buffer(other.mission_request_int_encode(255, 190, 0, 0).pack(other))[0]
    assert t.handle(req, 0.01) == []
    assert t.highest_requested == -1


def test_ardupilot_nacks_a_crossed_resend_and_the_upload_goes_on() -> None:
    """ArduPilot answers an item it did not ask for with INVALID_SEQUENCE and keeps
    waiting for the one it asked for (measured on SITL under load: our resend of item k
    crossed its request for k + 1). Lost requests make the client resend; the upload must
    take those NACKs as "not that one" and finish."""
    faults = Faults(lose_requests=0.3, seed=7)
    wire = Wire(MockAutopilot(MockConfig(persona=Persona.ardupilot(), faults=faults)))
    items = mission(20)
    sysid = wire.mock.config.sysid
    transfer = UploadTransfer(to_wire(items, Autopilot.ARDUPILOT), wire.gcs, sysid, 1)
    wire.run(transfer)
    assert wire.mock.stats["out_of_sequence"] > 0  # the NACKs really came
    assert transfer.out_of_sequence == wire.mock.stats["out_of_sequence"]
    _, got = download(wire)
    assert compare_missions(items, list(got)) == []


def test_invalid_sequence_before_any_request_still_ends_the_upload() -> None:
    wire = Wire(MockAutopilot(MockConfig(faults=Faults(nack=M.MAV_MISSION_INVALID_SEQUENCE))))
    with pytest.raises(MissionNackError) as info:
        upload(wire, mission(3))
    assert info.value.result_name == "MAV_MISSION_INVALID_SEQUENCE"

"""The in-memory vehicle: the pymavlink backend and the mock autopilot joined by byte
pipes, on a manual clock. Real MAVLink 2 frames, no sockets, no wall-clock time."""

from __future__ import annotations

import asyncio
import dataclasses
import math

import pytest

from links.mavlink.autopilots import Autopilot
from links.mavlink.codec import dialect
from links.mavlink.errors import MavlinkConnectionError, MavlinkTimeoutError, NoPositionError
from links.mavlink.items import MissionItem, compare_missions
from links.mavlink.link import upload_and_verify
from links.mavlink.mock.config import Faults, MockConfig, Persona
from links.mavlink.mock.memory import ManualClock, MemoryConnection, MemoryVehicle
from links.mavlink.protocol import Timeouts

M = dialect
PERSONAS = pytest.mark.parametrize(
    "persona", [Persona.px4(), Persona.ardupilot()], ids=["px4", "ardupilot"]
)
NEVER_RE_ASKS = dataclasses.replace(Persona.px4(), rerequest_s=None)


def items(n: int = 5) -> list[MissionItem]:
    return [
        MissionItem(
            i,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_WAYPOINT,
            x=473977420 + 1500 * i,
            y=85455940 - 900 * i,
            z=60.25 + i,
            param1=0.5,
        )
        for i in range(n)
    ]


@PERSONAS
def test_upload_and_read_back_through_the_memory_link(persona: Persona) -> None:
    clock = ManualClock()
    v = MemoryVehicle(MockConfig(sysid=4, persona=persona), clock=clock)
    assert (v.info.system_id, v.info.component_id) == (4, M.MAV_COMP_ID_AUTOPILOT1)
    assert v.info.autopilot is persona.autopilot  # read from the mock's heartbeat
    sent = items(6)
    got = upload_and_verify(v, sent)
    assert compare_missions(sent, list(got)) == []
    stored = [it.with_seq(i) for i, it in enumerate(v.autopilot.user_items)]
    assert compare_missions(sent, stored) == []  # what the mock stored
    home_items = 1 if persona.autopilot is Autopilot.ARDUPILOT else 0
    assert len(v.autopilot.mission) == 6 + home_items
    # count, 6 (+1) items and the read-back's list, 6 (+1) requests and ACK went to the mock
    assert v.connection.frames_to_vehicle >= 2 * (6 + home_items) + 3
    v.close()


def test_a_lost_request_is_retried_by_the_client() -> None:
    """A vehicle that never re-asks loses 30 % of its item requests: the client's item
    timer resends, the upload completes, and it took virtual time, not wall time."""
    clock = ManualClock()
    fast = Timeouts(count_s=0.3, item_s=0.1, retries=5)
    config = MockConfig(persona=NEVER_RE_ASKS, faults=Faults(lose_requests=0.3, seed=7))
    v = MemoryVehicle(config, clock=clock, timeouts=fast)
    upload_and_verify(v, items(12))
    lost = v.autopilot.stats["requests_lost"]
    assert lost > 0 and v.autopilot.stats["rerequests"] == 0
    assert clock() >= lost * fast.item_s - 1e-9  # each loss cost one item timeout
    # the same losses without the client's retries end in a timeout
    config_again = MockConfig(persona=NEVER_RE_ASKS, faults=Faults(lose_requests=0.3, seed=7))
    strict = MemoryVehicle(config_again, timeouts=dataclasses.replace(fast, retries=0))
    with pytest.raises(MavlinkTimeoutError):
        strict.upload_mission(items(12))


def test_runs_are_deterministic() -> None:
    def run() -> tuple[float, dict[str, int], int]:
        clock = ManualClock()
        config = MockConfig(persona=Persona.ardupilot(), faults=Faults(lose_items=0.3, seed=5))
        v = MemoryVehicle(config, clock=clock, timeouts=Timeouts(item_s=0.1))
        upload_and_verify(v, items(10))
        return clock(), dict(v.autopilot.stats), v.connection.frames_to_gcs

    first = run()
    assert first == run()
    assert first[1]["items_lost"] > 0


def test_silent_vehicle_times_out_after_exactly_the_retries() -> None:
    clock = ManualClock(100.0)
    t = Timeouts(count_s=0.3, item_s=0.1, retries=5)
    v = MemoryVehicle(MockConfig(faults=Faults(no_answer=True)), clock=clock, timeouts=t)
    with pytest.raises(MavlinkTimeoutError, match="MISSION_REQUEST for item 0"):
        v.upload_mission(items(3))
    assert clock() - 100.0 == pytest.approx(t.worst_case_silence_s, abs=0.01)


def test_no_heartbeat_is_a_timeout_after_the_heartbeat_timeout() -> None:
    clock = ManualClock()
    with pytest.raises(MavlinkTimeoutError, match="heartbeat"):
        MemoryVehicle(MockConfig(heartbeat_s=math.inf), clock=clock, heartbeat_timeout_s=2.5)
    assert clock() == pytest.approx(2.5, abs=0.01)


def test_wrong_target_system_is_not_accepted() -> None:
    with pytest.raises(MavlinkTimeoutError, match="system 4"):
        MemoryVehicle(MockConfig(sysid=3), target_system=4, heartbeat_timeout_s=0.5)
    assert MemoryVehicle(MockConfig(sysid=3), target_system=3).info.system_id == 3


def test_position_waits_for_the_fix_in_virtual_time() -> None:
    clock = ManualClock()
    config = MockConfig(
        persona=Persona.ardupilot(),
        position_fix_after_s=20.0,
        home_lat_deg=-35.363261,
        home_lon_deg=149.165230,
        home_alt_m=584.0,
        start_enu_m=(10.0, 0.0, 20.0),
    )
    v = MemoryVehicle(config, clock=clock)
    with pytest.raises(NoPositionError, match="estimator to know its position"):
        v.position(timeout_s=5.0)  # (0, 0) until the EKF uses GPS
    pos = v.position(timeout_s=30.0)
    assert 20.0 <= clock() < 21.0
    home = v.home(timeout_s=1.0)
    assert (home.lat_deg, home.lon_deg, home.alt_amsl_m) == pytest.approx(
        (-35.363261, 149.16523, 584.0)
    )
    assert pos.relative_alt_m == pytest.approx(20.0, abs=1e-3)
    assert pos.lon_deg > home.lon_deg  # 10 m east


def test_mission_start_flies_to_the_loiter_in_virtual_time() -> None:
    clock = ManualClock()
    v = MemoryVehicle(MockConfig(persona=Persona.ardupilot(), speed_h_mps=10.0), clock=clock)
    target = MissionItem(
        1,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        M.MAV_CMD_NAV_LOITER_UNLIM,
        x=473986413,
        y=85455940,
        z=9.0,
    )  # ≈ 100 m north, 9 m up: 10 s horizontally, 3 s vertically
    takeoff = MissionItem(0, target.frame, M.MAV_CMD_NAV_TAKEOFF, x=0, y=0, z=9.0)
    upload_and_verify(v, [takeoff, target])
    v.start_mission()
    t_start = clock()
    while clock() - t_start < 60.0:
        clock.sleep(0.1)  # a position request restarts the stream: it answers at once
        pos = v.position(1.0)
        if abs(pos.lat_deg - target.lat_deg) < 1e-7 and v.autopilot.current == 2:
            break
    assert clock() - t_start == pytest.approx(3.0 + 10.0, abs=1.0)  # up, then north
    assert pos.relative_alt_m == pytest.approx(9.0, abs=0.01)
    assert v.autopilot.flying  # holding at the loiter


def test_reconnecting_finds_the_mission_and_a_closed_link_refuses() -> None:
    clock = ManualClock()
    first = MemoryVehicle(MockConfig(persona=Persona.ardupilot()), clock=clock)
    first.upload_mission(items(3))
    conn = first.connection
    first.close()
    with pytest.raises(MavlinkConnectionError, match="closed"):
        conn.recv_msg()
    again = MemoryVehicle(first.autopilot, clock=clock)
    assert compare_missions(items(3), list(again.download_mission())) == []


def test_works_from_a_worker_thread_as_the_node_calls_it() -> None:
    v = MemoryVehicle(MockConfig(sysid=9))

    async def main() -> tuple:
        position = await asyncio.to_thread(v.position, 2.0)
        home = await asyncio.to_thread(v.home, 2.0)
        got = await asyncio.to_thread(upload_and_verify, v, items(4))
        await asyncio.to_thread(v.close)
        return position, home, got

    position, home, got = asyncio.run(main())
    assert (position.lat_deg, home.alt_amsl_m) == pytest.approx((47.397742, 488.0))
    assert len(got) == 4


def test_connection_validates_its_step() -> None:
    with pytest.raises(ValueError, match="step_s"):
        MemoryConnection(MemoryVehicle().autopilot, ManualClock(), step_s=0.0)
    with pytest.raises(ValueError, match="back"):
        ManualClock().advance(-1.0)

"""A serial link: ``parallax upload`` over a pseudo-terminal pair to the mock vehicle.

The mock talks on one end (``/dev/pts/N``, opened by pyserial as a UART) and the
upload on the other, in pymavlink's ``DEVICE,BAUD`` form and in MAVSDK's
``serial://DEVICE:BAUD``; the mission read back by the upload and the mission the mock
stored must both be the one built.
"""

from __future__ import annotations

import pytest
from ptypair import PtyPair

from links.mavlink.codec import dialect
from links.mavlink.errors import LinkClosedError
from links.mavlink.items import compare_missions
from links.mavlink.mock.config import MockConfig, Persona
from links.mavlink.mock.endpoint import MockVehicle
from links.mavlink.vehicle import PymavlinkVehicle
from planner.cli import main

M = dialect


@pytest.mark.parametrize(
    ("backend", "persona", "spelling"),
    [
        ("pymavlink", "ardupilot", "{device},115200"),
        ("pymavlink", "px4", "serial:{device}:57600"),
        ("mavsdk", "px4", "serial://{device}:115200"),
    ],
)
def test_a_full_upload_over_a_serial_line(capsys, plan_file, backend, persona, spelling) -> None:
    with PtyPair() as line:
        mock = MockVehicle(f"{line.a},115200", MockConfig(persona=Persona.named(persona)))
        with mock:
            url = spelling.format(device=line.b)
            rc = main(
                [
                    "upload",
                    "--vehicle",
                    url,
                    "--plan",
                    str(plan_file()),
                    "--id",
                    "2",
                    "--backend",
                    backend,
                    "--timeout",
                    "10",
                ]
            )
            out = capsys.readouterr()
            assert rc == 0, out.err
            assert "3 items uploaded and read back identical" in out.out
            stored = list(mock.autopilot.user_items)
        assert line.bytes_relayed > 500  # the whole exchange went over the line
    assert len(stored) == 3
    assert stored[2].command == M.MAV_CMD_NAV_LOITER_UNLIM


def test_a_serial_device_that_fails_ends_the_link(plan_file) -> None:
    """Closing the line under an open link: one LinkClosedError, not a traceback loop."""
    with PtyPair() as line:
        mock = MockVehicle(f"{line.a},57600", MockConfig(persona=Persona.px4()))
        with mock:
            vehicle = PymavlinkVehicle.connect(f"{line.b},57600", heartbeat_timeout_s=10)
            try:
                vehicle._conn.port.close()  # the device goes away under the link
                with pytest.raises(LinkClosedError, match="serial device"):
                    vehicle.download_mission()
            finally:
                vehicle.close()


def test_items_read_back_over_serial_are_what_was_sent() -> None:
    """The same comparison as over UDP: frames, centimetres and float32 by meaning."""
    from links.mavlink.items import MissionItem
    from links.mavlink.link import upload_and_verify

    items = [
        MissionItem(
            0,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_TAKEOFF,
            x=473977420,
            y=85455940,
            z=30.0,
        ),
        MissionItem(
            1,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_LOITER_UNLIM,
            x=473987420,
            y=85465940,
            z=30.0,
            param3=40.0,
        ),
    ]
    with (
        PtyPair() as line,
        MockVehicle(f"{line.a},57600", MockConfig(persona=Persona.ardupilot())) as mock,
    ):
        with PymavlinkVehicle.connect(f"{line.b},57600", heartbeat_timeout_s=10) as v:
            got = upload_and_verify(v, items)
        assert compare_missions(items, list(got)) == []
        assert len(mock.autopilot.mission) == 3  # home first, as ArduPilot keeps it

"""Vehicles that misbehave: every case ends ``parallax upload`` within its deadline,
with one clear line on stderr and exit status 1, for both backends.

The mock (in a thread, on loopback) re-requests item 0 forever, cycles 0, 1, 0, 1,
claims 65 535 items on read-back, closes or resets the TCP link when the transfer
begins, stays silent, or refuses with each ``MAV_MISSION_RESULT`` code. The command runs
in process (``planner.cli.main``), so its exit status and stderr are the user's.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest

from links.mavlink.codec import dialect, enum_name
from links.mavlink.errors import UrlError
from links.mavlink.mock.config import Faults, MockConfig, Persona
from links.mavlink.mock.endpoint import MockVehicle
from links.mavlink.timing import Timeouts
from links.mavlink.urls import check_bind, parse_url
from planner.cli import main

M = dialect
TIMING = Timeouts(count_s=0.3, item_s=0.1, retries=5)
FLAGS = ["--count-timeout", "0.3", "--item-timeout", "0.1", "--retries", "5", "--timeout", "5"]
CONNECT_AND_READY_S = 5.0
"""Allowance for connecting, waiting for the fix and building the mission, seconds."""
NACK_CODES = sorted(
    v
    for v, e in M.enums["MAV_MISSION_RESULT"].items()
    if v != M.MAV_MISSION_ACCEPTED and not e.name.endswith("_ENUM_END")
)


def run_upload(
    capsys, mock: MockVehicle, plan, backend: str, *, mavsdk: bool
) -> tuple[int, list[str], float]:
    url = mock.mavsdk_url if mavsdk else mock.client_url
    t0 = time.monotonic()
    rc = main(
        ["upload", "--vehicle", url, "--plan", str(plan), "--id", "1", "--backend", backend, *FLAGS]
    )
    elapsed = time.monotonic() - t0
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    return rc, err, elapsed


def both_deadlines_s(items: int) -> float:
    """Upload and read-back deadlines of an ``items``-item mission with :data:`TIMING`."""
    return TIMING.deadline_for(items) * 2


CASES: dict[str, tuple[str, Faults, dict[str, str]]] = {
    # name: (listen scheme, fault, the words the one line must hold, per backend)
    "re-requests item 0 forever": (
        "udpin",
        Faults(requests="repeat"),
        {"pymavlink": "asked for item 0", "mavsdk": "mission upload"},
    ),
    "cycles requests 0,1,0,1": (
        "udpin",
        Faults(requests="cycle"),
        {"pymavlink": "upload makes no progress", "mavsdk": "deadline passed"},
    ),
    "claims 65535 items on read-back": (
        "udpin",
        Faults(readback_count=65535),
        {"pymavlink": "65535 mission items", "mavsdk": "mission download"},
    ),
    "closes the TCP link": (
        "tcpin",
        Faults(hang_up="eof"),
        {"pymavlink": "closed the link (EOF", "mavsdk": "mission upload"},
    ),
    "resets the TCP link": (
        "tcpin",
        Faults(hang_up="reset"),
        {"pymavlink": "reset the link", "mavsdk": "mission upload"},
    ),
    "is silent": (
        "udpin",
        Faults(no_answer=True),
        {"pymavlink": "MISSION_REQUEST for item 0", "mavsdk": "mission upload"},
    ),
}


@pytest.fixture
def started() -> Callable[..., MockVehicle]:
    mocks: list[MockVehicle] = []

    def start(scheme: str, **config) -> MockVehicle:
        mock = MockVehicle(f"{scheme}:127.0.0.1:0", MockConfig(**config)).start()
        mocks.append(mock)
        return mock

    try:
        yield start
    finally:
        for m in mocks:
            m.stop()


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("persona", ["ardupilot", "px4"])
def test_a_misbehaving_vehicle_ends_the_upload_in_time(
    capsys, plan_file, started, case, backend, persona
) -> None:
    scheme, faults, words = CASES[case]
    mock = started(scheme, persona=Persona.named(persona), faults=faults)
    rc, err, elapsed = run_upload(capsys, mock, plan_file(), backend, mavsdk=backend == "mavsdk")
    assert rc == 1
    assert len(err) == 1, err
    assert err[0].startswith("parallax upload: error: UAV 1 at ")
    assert words[backend] in err[0], err[0]
    assert "Traceback" not in err[0]
    assert elapsed < both_deadlines_s(4) + CONNECT_AND_READY_S, (elapsed, err[0])


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
@pytest.mark.parametrize("code", NACK_CODES, ids=lambda c: enum_name("MAV_MISSION_RESULT", c))
def test_each_nack_code_is_named_exactly(capsys, plan_file, started, backend, code) -> None:
    """MAVSDK folds several codes into one result; the vehicle's own ACK names it."""
    mock = started("udpin", persona=Persona.px4(), faults=Faults(nack=code))
    rc, err, elapsed = run_upload(capsys, mock, plan_file(), backend, mavsdk=backend == "mavsdk")
    name = enum_name("MAV_MISSION_RESULT", code)
    assert rc == 1
    assert len(err) == 1, err
    assert f"refused by the vehicle: {name} ({code})" in err[0], err[0]
    assert elapsed < CONNECT_AND_READY_S


def test_a_bad_url_or_an_all_interfaces_bind_is_bad_input(capsys, plan_file) -> None:
    plan = str(plan_file())
    for url, words in [
        ("udpin:0.0.0.0:14550", "listens on every interface"),
        ("udpin://:14540", "listens on every interface"),
        ("/dev/ttyUSB0,12345", "baud rate '12345'"),
        ("udpbcast:10.0.0.255:14550", "no UDP broadcast"),
    ]:
        backend = "mavsdk" if url.startswith("udpbcast") else "pymavlink"
        rc = main(["upload", "--vehicle", url, "--plan", plan, "--id", "1", "--backend", backend])
        err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
        assert rc in (1, 2) and len(err) == 1 and words in err[0], (url, err)
        if url != "udpbcast:10.0.0.255:14550":
            assert rc == 2  # refused before anything is opened


def test_the_all_interfaces_opt_in() -> None:
    """The guard itself (no socket on every interface is opened in the tests)."""
    url = parse_url("udpin:0.0.0.0:14550")
    with pytest.raises(UrlError, match="every interface"):
        check_bind(url)
    assert check_bind(url, allow_all_interfaces=True) is url
    assert check_bind(parse_url("udpin:127.0.0.1:14550")).host == "127.0.0.1"

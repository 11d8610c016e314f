"""Shared fixtures. MAVLink part: mock vehicles on loopback and hand-written plan files."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pymap3d
import pytest

from links.mavlink.mock.config import MockConfig
from links.mavlink.mock.endpoint import MockVehicle
from links.mavlink.protocol import Timeouts

# The PX4 SITL home: the origin and home of the hand-written plans.
SITL_ORIGIN = {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0}

FAST = Timeouts(count_s=0.3, item_s=0.1, retries=5)
"""Short protocol timers for tests on loopback (the defaults are 1.5 s / 250 ms)."""


@pytest.fixture
def mock_vehicle() -> Iterator[Callable[..., MockVehicle]]:
    """Factory: ``mock_vehicle(scheme="udpin", **MockConfig fields)`` → a started mock on
    127.0.0.1 (free port). Every mock is stopped at teardown, even after a failure."""
    started: list[MockVehicle] = []

    def make(scheme: str = "udpin", **config: Any) -> MockVehicle:
        mock = MockVehicle(f"{scheme}:127.0.0.1:0", MockConfig(**config))
        started.append(mock)
        return mock.start()

    try:
        yield make
    finally:
        for mock in started:
            mock.stop()


def plan_uav(uid: int, enu_m: tuple[float, float, float], layer: int = 0) -> dict[str, Any]:
    """A plan UAV entry whose geodetic slot is computed from ``enu_m`` with pymap3d."""
    o = SITL_ORIGIN
    lat, lon, alt = pymap3d.enu2geodetic(*enu_m, o["lat_deg"], o["lon_deg"], o["alt_m"])
    return {
        "id": uid,
        "layer": layer,
        "enu_m": [float(v) for v in enu_m],
        "lat_deg": float(lat),
        "lon_deg": float(lon),
        "alt_m": float(alt),
        "sigma_rad": 0.01,
    }


@pytest.fixture
def plan_file(tmp_path: Path) -> Callable[..., Path]:
    """Factory: ``plan_file(doc=None, name="plan.json")`` writes a plan JSON (default: three
    UAVs on two layers 60 m and 120 m above the origin, ``parallax plan`` shape)."""

    def write(doc: dict[str, Any] | None = None, name: str = "plan.json") -> Path:
        if doc is None:
            doc = {
                "origin": dict(SITL_ORIGIN),
                "uavs": [
                    plan_uav(1, (150.0, 300.0, 60.0), 0),
                    plan_uav(2, (-250.0, 120.0, 60.0), 0),
                    plan_uav(3, (40.0, -400.0, 120.0), 1),
                ],
            }
        path = tmp_path / name
        path.write_text(json.dumps(doc, indent=1), encoding="utf-8")
        return path

    return write


@pytest.fixture
def fast() -> Timeouts:
    """:data:`FAST` protocol timers."""
    return FAST


@pytest.fixture(name="plan_uav")
def plan_uav_fixture() -> Callable[..., dict[str, Any]]:
    """:func:`plan_uav` for tests (conftest is not importable under importlib mode)."""
    return plan_uav

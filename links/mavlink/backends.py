"""Choosing a backend per vehicle: ``"pymavlink"`` or ``"mavsdk"``."""

from __future__ import annotations

from typing import Any

from links.mavlink.link import VehicleLink
from links.mavlink.protocol import DEFAULT_TIMEOUTS, Timeouts

BACKENDS = ("pymavlink", "mavsdk")


def open_vehicle(
    url: str,
    backend: str = "pymavlink",
    *,
    heartbeat_timeout_s: float = 5.0,
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
    target_system: int | None = None,
    **options: Any,
) -> VehicleLink:
    """Connect to the vehicle at ``url`` with the named backend.

    ``timeouts`` apply to the pymavlink backend (MAVSDK runs its own mission protocol
    timers); ``heartbeat_timeout_s`` bounds the wait for the vehicle in both.

    Raises:
        ValueError: unknown backend.
        MavlinkError: the connection failed.
    """
    if backend == "pymavlink":
        from links.mavlink.vehicle import PymavlinkVehicle

        return PymavlinkVehicle.connect(
            url,
            target_system=target_system,
            heartbeat_timeout_s=heartbeat_timeout_s,
            timeouts=timeouts,
            **options,
        )
    if backend == "mavsdk":
        from links.mavlink.mavsdk_backend import MavsdkVehicle

        return MavsdkVehicle.connect(
            url, target_system=target_system, heartbeat_timeout_s=heartbeat_timeout_s, **options
        )
    raise ValueError(f"unknown backend {backend!r} (one of {', '.join(BACKENDS)})")

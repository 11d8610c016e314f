"""Choosing a backend per vehicle: ``"pymavlink"`` or ``"mavsdk"``."""

from __future__ import annotations

from typing import Any

from links.mavlink.identity import COMPANION, Identity
from links.mavlink.link import VehicleLink
from links.mavlink.timing import DEFAULT_TIMEOUTS, Timeouts

BACKENDS = ("pymavlink", "mavsdk")


def open_vehicle(
    url: str,
    backend: str = "pymavlink",
    *,
    heartbeat_timeout_s: float = 5.0,
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
    target_system: int | None = None,
    identity: Identity = COMPANION,
    allow_all_interfaces: bool = False,
    **options: Any,
) -> VehicleLink:
    """Connect to the vehicle at ``url`` with the named backend, speaking as ``identity``
    (default: the vehicle's companion computer).

    ``timeouts`` apply in full to the pymavlink backend; MAVSDK runs its own protocol
    timers but keeps the same overall deadline. ``heartbeat_timeout_s`` bounds the wait
    for the vehicle in both; a listening URL on every interface needs
    ``allow_all_interfaces``.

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
            identity=identity,
            allow_all_interfaces=allow_all_interfaces,
            **options,
        )
    if backend == "mavsdk":
        from links.mavlink.mavsdk_backend import MavsdkVehicle

        return MavsdkVehicle.connect(
            url,
            target_system=target_system,
            heartbeat_timeout_s=heartbeat_timeout_s,
            timeouts=timeouts,
            identity=identity,
            allow_all_interfaces=allow_all_interfaces,
            **options,
        )
    raise ValueError(f"unknown backend {backend!r} (one of {', '.join(BACKENDS)})")

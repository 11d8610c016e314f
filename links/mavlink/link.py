"""What a vehicle link offers, whichever backend carries it.

:class:`VehicleLink` is the interface both backends implement
(:class:`~links.mavlink.vehicle.PymavlinkVehicle`,
:class:`~links.mavlink.mavsdk_backend.MavsdkVehicle`); :func:`upload_and_verify` is the
operation the planner uses: upload, read back, compare by meaning.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from links.mavlink.autopilots import Autopilot
from links.mavlink.errors import MissionMismatchError
from links.mavlink.items import DEFAULT_TOLERANCE, MissionItem, Tolerance, compare_missions


@dataclass(frozen=True, slots=True)
class GlobalPosition:
    """A vehicle's position (from GLOBAL_POSITION_INT or MAVSDK telemetry).

    Attributes:
        lat_deg, lon_deg: WGS84 degrees.
        alt_amsl_m: altitude above mean sea level, metres.
        relative_alt_m: altitude above home, metres.
    """

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    relative_alt_m: float


@dataclass(frozen=True, slots=True)
class HomePosition:
    """A vehicle's home (HOME_POSITION): WGS84 degrees, metres AMSL."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


@dataclass(frozen=True, slots=True)
class VehicleInfo:
    """Who answered: target system and component, autopilot family."""

    system_id: int
    component_id: int
    autopilot: Autopilot


def valid_position(lat_deg: float, lon_deg: float) -> bool:
    """False for (0, 0) — what ArduPilot reports before its EKF origin is set — and for
    non-finite or out-of-range values."""
    if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
        return False
    if lat_deg == 0.0 and lon_deg == 0.0:
        return False
    return -90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0


class VehicleLink(Protocol):
    """One connected vehicle."""

    info: VehicleInfo

    def position(self, timeout_s: float = ...) -> GlobalPosition: ...

    def home(self, timeout_s: float = ...) -> HomePosition: ...

    def upload_mission(self, items: Sequence[MissionItem]) -> None: ...

    def download_mission(self) -> tuple[MissionItem, ...]: ...

    def start_mission(self, timeout_s: float = ...) -> None: ...

    def close(self) -> None: ...


def upload_and_verify(
    link: VehicleLink, items: Sequence[MissionItem], tolerance: Tolerance = DEFAULT_TOLERANCE
) -> tuple[MissionItem, ...]:
    """Upload ``items``, read the mission back and compare it by meaning.

    Returns:
        the items read back (ArduPilot's home item removed).

    Raises:
        MissionMismatchError: the read-back differs (the differences are listed).
        MavlinkError: the upload or the download failed.
    """
    sent = [it.with_seq(i) for i, it in enumerate(items)]
    link.upload_mission(sent)
    got = link.download_mission()
    diffs = compare_missions(sent, list(got), tolerance)
    if diffs:
        raise MissionMismatchError(diffs)
    return got

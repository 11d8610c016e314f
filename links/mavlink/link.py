"""What a vehicle link offers, whichever backend carries it.

:class:`VehicleLink` is the interface both backends implement
(:class:`~links.mavlink.vehicle.PymavlinkVehicle`,
:class:`~links.mavlink.mavsdk_backend.MavsdkVehicle`); :func:`upload_and_verify` is the
operation the planner uses: upload, read back, compare by meaning.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from links.mavlink.autopilots import Autopilot, as_stored
from links.mavlink.errors import MissionMismatchError, MissionTooLongError
from links.mavlink.items import DEFAULT_TOLERANCE, MissionItem, Tolerance, compare_missions

Progress = Callable[[str], None]
"""Called with one line saying what a long wait still waits for."""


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
    non-finite or out-of-range values. (A position fit to use needs more: a fix and a
    home, see :mod:`links.mavlink.readiness`.)"""
    if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
        return False
    if lat_deg == 0.0 and lon_deg == 0.0:
        return False
    return -90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0


class VehicleLink(Protocol):
    """One connected vehicle."""

    info: VehicleInfo

    def wait_ready(
        self, timeout_s: float = ..., progress: Progress | None = ...
    ) -> tuple[GlobalPosition, HomePosition]: ...

    def position(self, timeout_s: float = ...) -> GlobalPosition: ...

    def home(self, timeout_s: float = ...) -> HomePosition: ...

    def upload_mission(self, items: Sequence[MissionItem]) -> None: ...

    def download_mission(self, max_items: int | None = ...) -> tuple[MissionItem, ...]: ...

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
    got = link.download_mission(max_items=len(sent))
    diffs = compare_missions(as_stored(sent, link.info.autopilot), list(got), tolerance)
    if diffs:
        raise MissionMismatchError(diffs)
    return got


@dataclass(frozen=True, slots=True)
class MissionCheck:
    """What :func:`check_mission` found.

    Attributes:
        matches: the vehicle holds exactly the expected mission (by meaning).
        differences: one line per difference (empty when it matches).
        items: the items read back (empty when the vehicle held too many to read).
    """

    matches: bool
    differences: tuple[str, ...]
    items: tuple[MissionItem, ...]


def mission_check(
    expected: Sequence[MissionItem],
    got: Sequence[MissionItem],
    tolerance: Tolerance = DEFAULT_TOLERANCE,
) -> MissionCheck:
    """Whether the items read back (``got``) are ``expected`` (both as the autopilot
    stores them), by meaning."""
    want = [it.with_seq(i) for i, it in enumerate(expected)]
    diffs = compare_missions(want, list(got), tolerance)
    return MissionCheck(not diffs, tuple(diffs), tuple(got))


def check_mission(
    link: VehicleLink,
    expected: Sequence[MissionItem],
    tolerance: Tolerance = DEFAULT_TOLERANCE,
) -> MissionCheck:
    """Read the vehicle's mission back and compare it with ``expected`` (nothing is
    uploaded: a mission being flown is left alone).

    A vehicle holding more items than ``expected`` (plus a margin) is reported as a
    difference without reading them all.

    Raises:
        MavlinkError: the read-back failed (timeout, NACK, link closed).
    """
    want = as_stored([it.with_seq(i) for i, it in enumerate(expected)], link.info.autopilot)
    try:
        got = link.download_mission(max_items=len(want) + _CHECK_MARGIN_ITEMS)
    except MissionTooLongError as exc:
        return MissionCheck(False, (f"the vehicle holds {exc.count} items",), ())
    return mission_check(want, got, tolerance)


_CHECK_MARGIN_ITEMS = 16
"""How many items more than expected :func:`check_mission` still reads back."""

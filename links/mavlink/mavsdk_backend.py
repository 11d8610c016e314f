"""The MAVSDK backend: the same vehicle operations over MAVSDK-Python 4 (native binding).

MAVSDK 4 (``from mavsdk.asyncio import Mavsdk, Configuration``) runs the MAVLink
connection and the mission protocol in its C++ core; this backend uses its
``mission_raw`` plugin (items exactly as ``MISSION_ITEM_INT``) and ``telemetry`` for the
position and home. The link is synchronous like the pymavlink backend: each call runs
on a private asyncio event loop (:class:`asyncio.Runner`) owned by the object, closed by
:meth:`MavsdkVehicle.close`.

MAVSDK needs the vehicle's heartbeat from component 1 and answers only
``MISSION_REQUEST_INT``; URLs are converted to its spelling (``udpin://``, ``tcpout://``).
ArduPilot's home item is handled by :mod:`links.mavlink.autopilots`, as in the other
backend. MAVSDK's mission results are mapped back to ``MAV_MISSION_RESULT`` names where
one exists.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

from links.mavlink.autopilots import Autopilot, from_wire, to_wire
from links.mavlink.codec import dialect
from links.mavlink.errors import (
    BackendError,
    CommandError,
    MavlinkConnectionError,
    MavlinkTimeoutError,
    MissionNackError,
    NoPositionError,
)
from links.mavlink.items import MissionItem
from links.mavlink.link import GlobalPosition, HomePosition, VehicleInfo, valid_position
from links.mavlink.urls import LinkUrl, parse_url

_M = dialect

# MAVSDK MissionRawResult name -> the MAV_MISSION_RESULT it stands for.
_RESULT_TO_MAV: dict[str, int] = {
    "TOO_MANY_MISSION_ITEMS": _M.MAV_MISSION_NO_SPACE,
    "DENIED": _M.MAV_MISSION_DENIED,
    "UNSUPPORTED": _M.MAV_MISSION_UNSUPPORTED,
    "INVALID_SEQUENCE": _M.MAV_MISSION_INVALID_SEQUENCE,
    "TRANSFER_CANCELLED": _M.MAV_MISSION_OPERATION_CANCELLED,
    "INVALID_ARGUMENT": _M.MAV_MISSION_INVALID,
    "MISSION_TYPE_NOT_CONSISTENT": _M.MAV_MISSION_INVALID,
    "ERROR": _M.MAV_MISSION_ERROR,
}


_log = logging.getLogger("links.mavlink.mavsdk")
_logs_routed: list[bool] = []


def _route_logs() -> None:
    """Send MAVSDK's C++ log lines to Python logging instead of stdout (once)."""
    if _logs_routed:
        return
    from mavsdk.logging import log_subscribe

    def on_log(level: Any, message: str, _file: str | None, _line: int) -> bool:
        _log.debug("%s %s", getattr(level, "name", level), message)
        return True

    log_subscribe(on_log)
    _logs_routed.append(True)


def _import_mavsdk() -> Any:
    try:
        import mavsdk.asyncio as sdk
    except ImportError as exc:  # pragma: no cover - mavsdk is a dependency
        raise BackendError(f"the mavsdk package (4.x) is not available: {exc}") from exc
    _route_logs()
    return sdk


def _to_sdk(item: MissionItem) -> Any:
    from mavsdk.plugins.mission_raw import MissionItem as SdkItem

    return SdkItem(**item.fields())  # mission_raw's items have MISSION_ITEM_INT's fields


def _mission_error(exc: Any, operation: str, elapsed_s: float = math.nan) -> Exception:
    name = getattr(getattr(exc, "result", None), "name", "UNKNOWN")
    if name == "TIMEOUT":
        return MavlinkTimeoutError(
            f"the vehicle during the mission {operation} (MAVSDK)", elapsed_s
        )
    if name in _RESULT_TO_MAV:
        value = _RESULT_TO_MAV[name]
        mav_name = _M.enums["MAV_MISSION_RESULT"][value].name
        err = MissionNackError(value, f"{mav_name} (MAVSDK {name})", operation)
        return err
    return BackendError(f"MAVSDK mission {operation} failed: {name}")


class MavsdkVehicle:
    """A vehicle connected through MAVSDK (use :meth:`connect`)."""

    def __init__(self, runner: asyncio.Runner, sdk: Any, system: Any, info: VehicleInfo) -> None:
        self._runner: asyncio.Runner | None = runner
        self._sdk = sdk
        self._system = system
        self.info = info
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        self._mission = MissionRawAsync(system)
        self._telemetry = TelemetryAsync(system)

    @classmethod
    def connect(
        cls,
        url: str | LinkUrl,
        *,
        target_system: int | None = None,
        heartbeat_timeout_s: float = 5.0,
        autopilot: Autopilot | None = None,
    ) -> MavsdkVehicle:
        """Add the connection and wait for an autopilot (component 1's heartbeat).

        Raises:
            UrlError, MavlinkConnectionError, MavlinkTimeoutError.
        """
        link_url = parse_url(url) if isinstance(url, str) else url
        sdk_mod = _import_mavsdk()
        runner = asyncio.Runner()
        sdk = None
        try:
            config = sdk_mod.Configuration.create_with_component_type(
                sdk_mod.ComponentType.GROUND_STATION
            )
            sdk = sdk_mod.Mavsdk(config)
            system = runner.run(
                cls._find(sdk, sdk_mod, link_url.mavsdk(), target_system, heartbeat_timeout_s)
            )
            sysid = runner.run(system.get_system_id())
            family = autopilot or {
                "ARDUPILOT": Autopilot.ARDUPILOT,
                "PX4": Autopilot.PX4,
            }.get(runner.run(system.autopilot_type()).name, Autopilot.GENERIC)
            return cls(
                runner, sdk, system, VehicleInfo(int(sysid), _M.MAV_COMP_ID_AUTOPILOT1, family)
            )
        except BaseException:
            if sdk is not None:
                sdk.destroy()
            runner.close()
            raise

    @staticmethod
    async def _find(
        sdk: Any, sdk_mod: Any, url: str, target_system: int | None, timeout_s: float
    ) -> Any:
        try:
            await sdk.add_any_connection(url)
        except sdk_mod.MavsdkConnectionError as exc:
            raise MavlinkConnectionError(f"MAVSDK cannot open {url}: {exc}") from exc
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            system = await sdk.first_autopilot(timeout_s=min(left, 0.5))
            if system is None:
                continue
            if target_system is None:
                return system
            for s in await sdk.get_systems():
                if await s.has_autopilot() and await s.get_system_id() == target_system:
                    return s
            await asyncio.sleep(0.1)
        who = f"system {target_system}" if target_system else "any vehicle"
        raise MavlinkTimeoutError(f"an autopilot heartbeat from {who} (MAVSDK)", timeout_s)

    def _run(self, coro: Any) -> Any:
        if self._runner is None:
            coro.close()
            raise BackendError("MAVSDK vehicle is closed")
        return self._runner.run(coro)

    def close(self) -> None:
        """Destroy the MAVSDK instance and close the event loop. Idempotent."""
        if self._runner is None:
            return
        try:
            self._mission.destroy()
            self._telemetry.destroy()
            self._sdk.destroy()
        finally:
            self._runner.close()
            self._runner = None

    def __enter__(self) -> MavsdkVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- telemetry ------------------------------------------------------------------------
    async def _poll(self, getter: Any, valid: Any, timeout_s: float) -> Any:
        end = time.monotonic() + timeout_s
        while True:
            value = await getter()
            if valid(value):
                return value
            if time.monotonic() >= end:
                return None
            await asyncio.sleep(0.05)

    def position(self, timeout_s: float = 5.0) -> GlobalPosition:
        """Latest valid position from MAVSDK telemetry (never (0, 0) or NaN).

        Raises:
            NoPositionError: none within ``timeout_s``.
        """

        async def go() -> Any:
            from mavsdk.plugins.telemetry import TelemetryError

            with contextlib.suppress(TelemetryError, TimeoutError):  # it may stream anyway
                await asyncio.wait_for(self._telemetry.set_rate_position(5.0), 1.0)
            return await self._poll(
                self._telemetry.position,
                lambda p: valid_position(p.latitude_deg, p.longitude_deg),
                timeout_s,
            )

        p = self._run(go())
        if p is None:
            raise NoPositionError("a valid position (MAVSDK telemetry)", timeout_s)
        return GlobalPosition(
            p.latitude_deg, p.longitude_deg, p.absolute_altitude_m, p.relative_altitude_m
        )

    def home(self, timeout_s: float = 5.0) -> HomePosition:
        """Home from MAVSDK telemetry (HOME_POSITION).

        Raises:
            MavlinkTimeoutError: no valid home within ``timeout_s``.
        """
        h = self._run(
            self._poll(
                self._telemetry.home,
                lambda h: (
                    valid_position(h.latitude_deg, h.longitude_deg)
                    and math.isfinite(h.absolute_altitude_m)
                ),
                timeout_s,
            )
        )
        if h is None:
            raise MavlinkTimeoutError("a valid home position (MAVSDK telemetry)", timeout_s)
        return HomePosition(h.latitude_deg, h.longitude_deg, h.absolute_altitude_m)

    # -- missions -------------------------------------------------------------------------
    def upload_mission(self, items: Sequence[MissionItem]) -> None:
        """Upload through ``mission_raw.upload_mission`` (ArduPilot: home placeholder)."""
        from mavsdk.plugins.mission_raw import MissionRawError

        wire_items = list(to_wire(items, self.info.autopilot))
        if wire_items and not any(it.current for it in wire_items):
            # MAVSDK refuses a mission without exactly one current item (CURRENT_INVALID)
            wire_items[0] = replace(wire_items[0], current=1)
        wire = [_to_sdk(it) for it in wire_items]
        t0 = time.monotonic()
        try:
            self._run(self._mission.upload_mission(wire))
        except MissionRawError as exc:
            raise _mission_error(exc, "upload", time.monotonic() - t0) from exc

    def download_mission(self) -> tuple[MissionItem, ...]:
        """Read back through ``mission_raw.download_mission`` (ArduPilot's home dropped)."""
        from mavsdk.plugins.mission_raw import MissionRawError

        t0 = time.monotonic()
        try:
            raw = self._run(self._mission.download_mission())
        except MissionRawError as exc:
            raise _mission_error(exc, "download", time.monotonic() - t0) from exc
        return from_wire([MissionItem.from_fields(it) for it in raw], self.info.autopilot)

    def start_mission(self, timeout_s: float = 5.0) -> None:
        """Arm (``action.arm``), then ``mission_raw.start_mission`` (MAVSDK sets the
        autopilot's mission mode and, for ArduPilot, sends MAV_CMD_MISSION_START).

        Raises:
            CommandError: arming refused. MissionNackError/BackendError: start refused.
        """
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.plugins.action import ActionError
        from mavsdk.plugins.mission_raw import MissionRawError

        action = ActionAsync(self._system)
        try:
            self._run(asyncio.wait_for(action.arm(), timeout_s))
            self._run(asyncio.wait_for(self._mission.start_mission(), timeout_s))
        except ActionError as exc:
            name = getattr(getattr(exc, "result", None), "name", "UNKNOWN")
            raise CommandError("MAV_CMD_COMPONENT_ARM_DISARM (MAVSDK)", name) from exc
        except MissionRawError as exc:
            raise _mission_error(exc, "start") from exc
        except TimeoutError as exc:
            raise MavlinkTimeoutError("mission start (MAVSDK)", timeout_s) from exc
        finally:
            action.destroy()

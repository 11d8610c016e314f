"""The MAVSDK backend: the same vehicle operations over MAVSDK-Python 4 (native binding).

MAVSDK 4 (``from mavsdk.asyncio import Mavsdk, Configuration``) runs the MAVLink
connection and the mission protocol in its C++ core; this backend uses its
``mission_raw`` plugin (items exactly as ``MISSION_ITEM_INT``) and ``telemetry`` for the
position, fix, health and home. The link is synchronous like the pymavlink backend: each
call runs on a private asyncio event loop (:class:`asyncio.Runner`) owned by the object,
closed by :meth:`MavsdkVehicle.close`.

It speaks as ``ComponentType.COMPANION_COMPUTER`` with the ids of
:class:`~links.mavlink.identity.Identity` (by default the vehicle's system id and
component 191; heartbeat ``MAV_TYPE_ONBOARD_CONTROLLER``): MAVSDK fixes its ids when it
is created, so when the vehicle turns out to have another system id than the
provisional one, the connection is made again with the vehicle's. MAVSDK needs the
vehicle's heartbeat from component 1 and answers only ``MISSION_REQUEST_INT``; URLs are
converted to its spelling (``udpin://``, ``tcpout://``). Every transfer ends by the same
overall deadline as the pymavlink backend's (:meth:`Timeouts.deadline_for`), after which
MAVSDK's transfer is cancelled: MAVSDK alone waits for ever on a vehicle that cycles its
requests, and reads back all of a 65 535-item count. Refusals are named by the vehicle's
own ``MISSION_ACK`` (:mod:`links.mavlink.mavsdk_support`).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import threading
import time
from collections.abc import Coroutine, Sequence
from dataclasses import replace
from typing import Any

from links.mavlink.autopilots import Autopilot, from_wire, to_wire
from links.mavlink.codec import dialect
from links.mavlink.errors import (
    BackendError,
    CommandError,
    MavlinkConnectionError,
    MavlinkTimeoutError,
    MissionTooLongError,
    NoPositionError,
)
from links.mavlink.identity import COMPANION, Identity
from links.mavlink.items import MissionItem
from links.mavlink.link import GlobalPosition, HomePosition, Progress, VehicleInfo
from links.mavlink.mavsdk_support import DirectFeed, import_mavsdk, mission_error
from links.mavlink.readiness import Readiness
from links.mavlink.timing import DEFAULT_TIMEOUTS, Timeouts
from links.mavlink.urls import LinkUrl, check_bind, parse_url

_M = dialect
_POLL_S = 0.1
_FEED = (
    "MISSION_ACK",
    "GPS_RAW_INT",
    "EKF_STATUS_REPORT",
    "ESTIMATOR_STATUS",
    "HOME_POSITION",
    "GLOBAL_POSITION_INT",
)
_ASK_AGAIN_S = 2.0
_CANCEL_WAIT_S = 5.0


def _to_sdk(item: MissionItem) -> Any:
    from mavsdk.plugins.mission_raw import MissionItem as SdkItem

    return SdkItem(**item.fields())  # mission_raw's items have MISSION_ITEM_INT's fields


class MavsdkVehicle:
    """A vehicle connected through MAVSDK (use :meth:`connect`)."""

    def __init__(
        self,
        runner: asyncio.Runner,
        sdk: Any,
        system: Any,
        info: VehicleInfo,
        timeouts: Timeouts = DEFAULT_TIMEOUTS,
    ) -> None:
        self._runner: asyncio.Runner | None = runner
        self._sdk = sdk
        self._system = system
        self.info = info
        self.timeouts = timeouts
        self.readiness = Readiness()
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        self._mission = MissionRawAsync(system)
        self._telemetry = TelemetryAsync(system)
        self._feed = DirectFeed(system, info.system_id, _FEED)

    @classmethod
    def connect(
        cls,
        url: str | LinkUrl,
        *,
        target_system: int | None = None,
        heartbeat_timeout_s: float = 5.0,
        timeouts: Timeouts = DEFAULT_TIMEOUTS,
        identity: Identity = COMPANION,
        autopilot: Autopilot | None = None,
        allow_all_interfaces: bool = False,
    ) -> MavsdkVehicle:
        """Add the connection and wait for an autopilot (component 1's heartbeat).

        Raises:
            UrlError, MavlinkConnectionError, MavlinkTimeoutError.
        """
        link_url = parse_url(url) if isinstance(url, str) else url
        check_bind(link_url, allow_all_interfaces=allow_all_interfaces)
        sdk_url = link_url.mavsdk()
        end = time.monotonic() + heartbeat_timeout_s
        source = identity.system_for(target_system)
        runner, sdk, system, sysid = cls._open(sdk_url, source, identity, target_system, end)
        if identity.system_id is None and sysid != source:  # speak with the vehicle's id
            sdk.destroy()
            runner.close()
            runner, sdk, system, sysid = cls._open(sdk_url, sysid, identity, sysid, end + 5.0)
        try:
            family = autopilot or {
                "ARDUPILOT": Autopilot.ARDUPILOT,
                "PX4": Autopilot.PX4,
            }.get(runner.run(system.autopilot_type()).name, Autopilot.GENERIC)
            info = VehicleInfo(int(sysid), _M.MAV_COMP_ID_AUTOPILOT1, family)
            return cls(runner, sdk, system, info, timeouts)
        except BaseException:
            sdk.destroy()
            runner.close()
            raise

    @classmethod
    def _open(
        cls, url: str, source: int, identity: Identity, target: int | None, end: float
    ) -> tuple[asyncio.Runner, Any, Any, int]:
        """A runner, a Mavsdk speaking as ``source``, the system found, its id."""
        sdk_mod = import_mavsdk()
        runner = asyncio.Runner()
        sdk = None
        try:
            config = sdk_mod.Configuration.create_with_component_type(
                sdk_mod.ComponentType.COMPANION_COMPUTER
            )
            config.system_id = source
            config.component_id = identity.component_id
            sdk = sdk_mod.Mavsdk(config)
            system = runner.run(cls._find(sdk, sdk_mod, url, target, end))
            return runner, sdk, system, int(runner.run(system.get_system_id()))
        except BaseException:
            if sdk is not None:
                sdk.destroy()
            runner.close()
            raise

    @staticmethod
    async def _find(sdk: Any, sdk_mod: Any, url: str, target_system: int | None, end: float) -> Any:
        try:
            await sdk.add_any_connection(url)
        except sdk_mod.MavsdkConnectionError as exc:
            raise MavlinkConnectionError(f"MAVSDK cannot open {url}: {exc}") from exc
        timeout_s = max(0.0, end - time.monotonic())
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

    def _run(self, coro: Coroutine[Any, Any, Any]) -> Any:
        if self._runner is None:
            coro.close()
            raise BackendError("MAVSDK vehicle is closed")
        return self._runner.run(coro)

    def close(self) -> None:
        """Destroy the MAVSDK instance and close the event loop. Idempotent."""
        if self._runner is None:
            return
        try:
            self._feed.destroy()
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
    def _ask_streams(self) -> None:
        """Ask for what readiness needs (best effort, as the pymavlink backend does)."""
        rates = {_M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0, _M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0}
        if self.info.autopilot is Autopilot.ARDUPILOT:
            rates[_M.MAVLINK_MSG_ID_EKF_STATUS_REPORT] = 2.0
        comp = self.info.component_id
        for msg_id, rate_hz in rates.items():
            self._feed.command(comp, _M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz)
        self._feed.command(comp, _M.MAV_CMD_REQUEST_MESSAGE, _M.MAVLINK_MSG_ID_HOME_POSITION)

    def wait_ready(
        self,
        timeout_s: float = 120.0,
        progress: Progress | None = None,
        progress_every_s: float = 5.0,
    ) -> tuple[GlobalPosition, HomePosition]:
        """Wait for a position fit to use and the home it agrees with, by the rule of
        :mod:`links.mavlink.readiness` (the messages come through MAVSDK's
        ``mavlink_direct``).

        Raises:
            NoPositionError: not ready within ``timeout_s``; says what was missing.
        """
        ready = self.readiness
        ready.position = ready.home = None

        async def go() -> tuple[GlobalPosition, HomePosition] | None:
            start = time.monotonic()
            next_report, next_ask = start + progress_every_s, start
            while (now := time.monotonic()) - start < timeout_s:
                if now >= next_ask:
                    await asyncio.to_thread(self._ask_streams)
                    next_ask = now + _ASK_AGAIN_S
                for msg in self._feed.drain():
                    ready.update(msg)
                    if (got := ready.ready()) is not None:
                        return got
                if progress is not None and now >= next_report:
                    waited = f"{now - start:.0f} s of {timeout_s:.0f} s"
                    progress(f"waiting for {ready.waiting_for()} ({waited})")
                    next_report = now + progress_every_s
                await asyncio.sleep(_POLL_S)
            return None

        got = self._run(go())
        if got is None:
            raise NoPositionError(
                "a position fit to use (MAVSDK)",
                timeout_s,
                f"still waiting for {ready.waiting_for()}",
            )
        return got

    def position(self, timeout_s: float = 120.0) -> GlobalPosition:
        """The vehicle's position, once it is fit to use (:meth:`wait_ready`)."""
        return self.wait_ready(timeout_s)[0]

    def home(self, timeout_s: float = 120.0) -> HomePosition:
        """The vehicle's home (HOME_POSITION), with a position fit to use."""
        return self.wait_ready(timeout_s)[1]

    # -- missions -------------------------------------------------------------------------
    def _bounded(self, call: Any, cancel: Any, operation: str, budget_s: float) -> Any:
        """Run MAVSDK's blocking transfer ``call()`` within ``budget_s``; when the
        deadline passes, ``cancel()`` it (MAVSDK then returns TRANSFER_CANCELLED at once)
        and fail, whatever MAVSDK would still be waiting for.

        The call runs in its own thread; the plugins' ``…_async`` forms are not used (the
        download's callback of mavsdk 4.1 frees memory it does not own: a crash).
        """
        from mavsdk.plugins.mission_raw import MissionRawError

        self._feed.drain()
        outcome: dict[str, Any] = {}

        def work() -> None:
            try:
                outcome["value"] = call()
            except MissionRawError as exc:
                outcome["error"] = exc

        t0 = time.monotonic()
        worker = threading.Thread(target=work, name=f"mavsdk-{operation}", daemon=True)
        worker.start()
        worker.join(budget_s)
        if worker.is_alive():
            with contextlib.suppress(MissionRawError):
                cancel()
            worker.join(_CANCEL_WAIT_S)
            raise MavlinkTimeoutError(
                f"the mission {operation} to end", budget_s, "its deadline passed (MAVSDK)"
            )
        if "error" in outcome:
            raise mission_error(
                outcome["error"], operation, time.monotonic() - t0, self._feed.last_nack()
            )
        return outcome["value"]

    def upload_mission(self, items: Sequence[MissionItem]) -> None:
        """Upload through ``mission_raw`` (ArduPilot: home placeholder)."""
        wire_items = list(to_wire(items, self.info.autopilot))
        if wire_items and not any(it.current for it in wire_items):
            # MAVSDK refuses a mission without exactly one current item (CURRENT_INVALID)
            wire_items[0] = replace(wire_items[0], current=1)
        wire = [_to_sdk(it) for it in wire_items]
        plugin = self._mission._plugin
        self._bounded(
            lambda: plugin.upload_mission(wire),
            plugin.cancel_mission_upload,
            "upload",
            self.timeouts.deadline_for(len(wire)),
        )

    def download_mission(self, max_items: int | None = None) -> tuple[MissionItem, ...]:
        """Read back through ``mission_raw`` (ArduPilot's home dropped), within the
        deadline of a ``max_items`` mission (None: ``timeouts.max_items``)."""
        most = self.timeouts.max_items if max_items is None else max_items
        most += int(self.info.autopilot.home_at_seq0)
        plugin = self._mission._plugin
        raw = self._bounded(
            plugin.download_mission,
            plugin.cancel_mission_download,
            "download",
            self.timeouts.deadline_for(most),
        )
        if len(raw) > most:
            raise MissionTooLongError(len(raw), most)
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
            raise mission_error(exc, "start", math.nan, self._feed.last_nack()) from exc
        except TimeoutError as exc:
            raise MavlinkTimeoutError("mission start (MAVSDK)", timeout_s) from exc
        finally:
            action.destroy()

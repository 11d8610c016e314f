"""The node's vehicle: connecting, waiting until its position is fit to use, uploading
its mission, checking the mission it holds; and where the others are, when the plan
starts from the vehicles' own positions.

Every MAVLink call blocks, with its own timeout or deadline, and runs in a worker
thread.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from links.mavlink.errors import MavlinkError, MissionTooLongError
from links.mavlink.items import Tolerance
from links.mavlink.link import MissionCheck, mission_check
from links.mesh.bus import Bus
from links.mesh.errors import MeshError
from planner.errors import PlannerError
from planner.plan.document import Plan
from planner.runtime.node.options import NodeOptions
from planner.runtime.node.timing import pause
from planner.scenario import Scenario

log = logging.getLogger("parallax.node")

INFO_TIMEOUT_S = 1.0
"""How long one info query for a peer's start position waits."""
INFO_RETRY_S = 0.1
"""Pause between two such queries."""
CHECK_MARGIN_ITEMS = 16
"""How many items more than the plan's mission a check still reads back."""
CHECK_TOLERANCE = Tolerance(z_m=1.0)
"""A check's tolerance: altitudes within 1 m (an autopilot re-sets home when it arms:
ArduCopter 4.7 SITL moved it by 3 cm, which shifts every relative altitude read back),
positions and parameters as at the upload's verification."""


class VehicleAdapter:
    """One vehicle link, opened by ``factory`` (e.g. ``links.mavlink.backends.open_vehicle``).

    Attributes:
        link: the open link, or None before :meth:`connect`.
        info: what the node tells about its vehicle (autopilot, ids, home, position).
        home: the vehicle's home, as read at connection.
    """

    def __init__(self, factory: Callable[[], Any], options: NodeOptions, scenario: Scenario):
        self._factory = factory
        self.options = options
        self.scenario = scenario
        self.me = options.node_id
        self.link: Any = None
        self.info: dict[str, Any] | None = None
        self.lock = asyncio.Lock()  # one exchange at a time on the link
        self.home: Any = None

    def _progress(self, line: str) -> None:
        log.info("UAV %d: vehicle: %s", self.me, line)

    async def _ready(self) -> tuple[Any, Any]:
        """(position, home) once the vehicle's position is fit to use."""
        try:
            return await asyncio.to_thread(
                self.link.wait_ready, self.options.ready_timeout_s, self._progress
            )
        except MavlinkError as exc:
            raise PlannerError(f"vehicle not ready: {exc}") from exc

    async def connect(self) -> np.ndarray:
        """Open the link, wait for a fix and home; return the position in ENU (m)."""
        try:
            self.link = await asyncio.to_thread(self._factory)
        except MavlinkError as exc:
            raise PlannerError(f"vehicle {self.options.vehicle}: {exc}") from exc
        ids = self.link.info
        source = getattr(self.link, "source", None)
        log.info(
            "UAV %d: vehicle %s: system %d component %d (%s) via %s%s",
            self.me,
            self.options.vehicle,
            ids.system_id,
            ids.component_id,
            ids.autopilot.value,
            self.options.backend,
            f", we speak as system {source[0]} component {source[1]}" if source else "",
        )
        position, home = await self._ready()
        self.home = home
        from planner.core.frames import geodetic_to_enu

        enu = geodetic_to_enu(
            position.lat_deg, position.lon_deg, position.alt_amsl_m, self.scenario.origin
        )
        log.info("UAV %d: vehicle at ENU %s m", self.me, np.round(enu, 1).tolist())
        self.info = {
            "autopilot": ids.autopilot.value,
            "system_id": ids.system_id,
            "home": {
                "lat_deg": home.lat_deg,
                "lon_deg": home.lon_deg,
                "alt_amsl_m": home.alt_amsl_m,
            },
            "position": {
                "lat_deg": position.lat_deg,
                "lon_deg": position.lon_deg,
                "alt_amsl_m": position.alt_amsl_m,
                "relative_alt_m": position.relative_alt_m,
            },
        }
        return np.asarray(enu, float)

    def mission_options(self, plan: Plan) -> dict[str, Any]:
        """How this node builds missions from ``plan`` (frame, heading, target, autopilot)."""
        from planner.plan.mission import Heading, resolve_altitude_frame, target_geodetic

        autopilot = self.link.info.autopilot
        return {
            "altitude_frame": resolve_altitude_frame(self.options.altitude_frame, autopilot),
            "heading": Heading.parse(self.options.heading, self.options.boresight_deg),
            "target": target_geodetic(plan.target_enu_m, plan.origin),
            "autopilot": autopilot,
        }

    async def upload(self, plan: Plan) -> int:
        """Build this UAV's mission from the plan, upload it, read it back; return the
        number of items verified.

        Raises:
            PlannerError: the upload or its verification failed.
        """
        from links.mavlink.link import upload_and_verify
        from planner.plan.mission import build_mission

        uav = plan.uav(self.me)
        position, home = await self._ready()
        self.home = home
        items = build_mission(uav, position, home, **self.mission_options(plan))
        try:
            async with self.lock:
                got = await asyncio.to_thread(upload_and_verify, self.link, items)
        except Exception as exc:
            raise PlannerError(f"mission upload failed: {exc}") from exc
        return len(got)

    async def check_mission(self, plan: Plan) -> MissionCheck:
        """Read the vehicle's mission back (uploading nothing) and compare it with what
        ``plan`` prescribes for this UAV: the same mission, climbing where the one on
        the vehicle climbs (the vehicle's position when it was uploaded), within
        :data:`CHECK_TOLERANCE`. A restarted node calls it to leave a mission being
        flown alone when it matches.

        Raises:
            PlannerError: the read-back failed (timeout, link closed, no home).
        """
        from links.mavlink.autopilots import as_stored
        from planner.plan.mission import MissionBuildError, expected_mission

        uav = plan.uav(self.me)
        options = self.mission_options(plan)
        try:
            async with self.lock:
                home = await asyncio.to_thread(self.link.home, self.options.ready_timeout_s)
                got = await asyncio.to_thread(self.link.download_mission, 4 + CHECK_MARGIN_ITEMS)
        except MissionTooLongError as exc:
            return MissionCheck(False, (f"the vehicle holds {exc.count} items",), ())
        except MavlinkError as exc:
            raise PlannerError(f"reading the vehicle's mission failed: {exc}") from exc
        try:
            want = expected_mission(uav, got, home, **options)
        except MissionBuildError as exc:
            return MissionCheck(False, (str(exc),), tuple(got))
        return mission_check(as_stored(want, options["autopilot"]), got, CHECK_TOLERANCE)

    async def read_position(self, timeout_s: float = 2.0) -> Any:
        """The vehicle's position now (``lat_deg``, ``lon_deg``, ``alt_amsl_m``,
        ``relative_alt_m``), also kept in :attr:`info` for the ground station.

        Raises:
            MavlinkError: the vehicle did not tell it within ``timeout_s``.
        """
        assert self.link is not None
        async with self.lock:
            p = await asyncio.to_thread(self.link.position, timeout_s)
        if self.info is not None:
            self.info["position"] = {
                "lat_deg": p.lat_deg,
                "lon_deg": p.lon_deg,
                "alt_amsl_m": p.alt_amsl_m,
                "relative_alt_m": p.relative_alt_m,
            }
        return p

    async def close(self) -> None:
        if self.link is not None:
            try:
                await asyncio.to_thread(self.link.close)
            except Exception:
                log.debug("UAV %d: closing the vehicle link failed", self.me, exc_info=True)


async def follow_position(
    vehicle: VehicleAdapter | None,
    verified: Callable[[], bool],
    stop: asyncio.Event,
    period_s: float,
) -> None:
    """Once its mission is verified, read the vehicle's position every ``period_s``
    (into its info, for the ground station: flying, on station); a missed answer is
    tried again the next period. Returns when ``stop`` is set."""
    while not stop.is_set():
        await pause(stop, period_s)
        if vehicle is None or vehicle.link is None or not verified() or stop.is_set():
            continue
        try:
            await vehicle.read_position(min(2.0, period_s))
        except MavlinkError as exc:
            log.debug("UAV %d: no vehicle position this time: %s", vehicle.me, exc)


async def start_positions(
    bus: Bus,
    me: int,
    own_enu: list[float],
    peers: Iterable[int],
    *,
    timeout_s: float,
    clock: Callable[[], float],
    stop: asyncio.Event,
) -> dict[int, np.ndarray]:
    """Every member's vehicle position, asked over the info queryables.

    With ``position_source = "vehicle"`` the problem depends on where every UAV is now,
    and every node must build the same problem: each asks all the others (the answers
    are the numbers they publish, so all nodes hold the same floats).

    Raises:
        PlannerError: a peer did not tell its position within ``timeout_s``.
    """
    current = {me: np.array(own_enu)}
    deadline = clock() + timeout_s
    for peer in sorted(peers):
        while True:
            try:
                info = await asyncio.to_thread(bus.get_info, peer, INFO_TIMEOUT_S)
            except MeshError:
                info = {}
            start = info.get("start_enu_m")
            if isinstance(start, list) and len(start) == 3:
                current[peer] = np.array([float(v) for v in start])
                break
            if clock() > deadline or stop.is_set():
                raise PlannerError(f"UAV {peer} did not tell its start position in time")
            await pause(stop, INFO_RETRY_S)
    log.info("UAV %d: planning from the vehicles' own positions", me)
    return current

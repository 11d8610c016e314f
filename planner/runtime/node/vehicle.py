"""The node's vehicle: connecting, where it is, uploading its mission; and where the
others are, when the plan starts from the vehicles' own positions.

Every MAVLink call blocks, with its own timeout, and runs in a worker thread.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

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


class VehicleAdapter:
    """One vehicle link, opened by ``factory`` (e.g. ``links.mavlink.backends.open_vehicle``).

    Attributes:
        link: the open link, or None before :meth:`connect`.
        info: what the node tells about its vehicle (autopilot, system id, home, position).
        home: the vehicle's home, as read at connection.
    """

    def __init__(self, factory: Callable[[], Any], options: NodeOptions, scenario: Scenario):
        self._factory = factory
        self.options = options
        self.scenario = scenario
        self.me = options.node_id
        self.link: Any = None
        self.info: dict[str, Any] | None = None
        self.home: Any = None

    async def connect(self) -> np.ndarray:
        """Open the link, read position and home; return the position in ENU (m)."""
        self.link = await asyncio.to_thread(self._factory)
        timeout = self.options.join_timeout_s
        position = await asyncio.to_thread(self.link.position, timeout)
        self.home = home = await asyncio.to_thread(self.link.home, timeout)
        from planner.core.frames import geodetic_to_enu

        enu = geodetic_to_enu(
            position.lat_deg, position.lon_deg, position.alt_amsl_m, self.scenario.origin
        )
        log.info("UAV %d: vehicle at ENU %s m", self.me, np.round(enu, 1).tolist())
        self.info = {
            "autopilot": self.link.info.autopilot.value,
            "system_id": self.link.info.system_id,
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

    async def upload(self, plan: Plan) -> int:
        """Build this UAV's mission from the plan, upload it, read it back; return the
        number of items verified.

        Raises:
            PlannerError: the upload or its verification failed.
        """
        from links.mavlink.link import upload_and_verify
        from planner.plan.mission import build_mission

        uav = plan.uav(self.me)
        position = await asyncio.to_thread(self.link.position, self.options.join_timeout_s)
        items = build_mission(uav, position, self.home, altitude_frame=self.options.altitude_frame)
        try:
            got = await asyncio.to_thread(upload_and_verify, self.link, items)
        except Exception as exc:
            raise PlannerError(f"mission upload failed: {exc}") from exc
        return len(got)

    async def close(self) -> None:
        if self.link is not None:
            try:
                await asyncio.to_thread(self.link.close)
            except Exception:
                log.debug("UAV %d: closing the vehicle link failed", self.me, exc_info=True)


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

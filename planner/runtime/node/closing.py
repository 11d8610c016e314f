"""A node's hooks into the closed loop (docs/localisation.md): its localiser and loop
attached at join, its vehicle's position read, a re-plan's mission stored, uploaded and
started. Only imported for a scenario with ``[localisation]`` (and to start missions).
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

import numpy as np

from links.mesh.bus import Bus
from planner.errors import PlannerError
from planner.plan.document import Plan, store_plan
from planner.runtime.node.localiser import Localiser
from planner.runtime.node.loop import ClosedLoop
from planner.runtime.node.mesh import ScheduleLinks

log = logging.getLogger("parallax.node")


def attach_loop(node: Any, bus: Bus, links: ScheduleLinks) -> None:
    """Bearings in on the node's session, the estimate's consensus in its statuses (also
    during its epochs), the loop it runs after its first commit."""
    members = sorted(node.scenario.uav_ids)
    neighbours = frozenset(links.schedule.neighbours(node.me))
    degree = len([j for j in neighbours if j in members])
    assert node.runner is not None
    node.localiser = Localiser(node.scenario, node.me, members, degree, node._wall)
    bus.subscribe_sensor(node.localiser.key, node.localiser.on_bearing)

    async def position() -> np.ndarray | None:
        return await vehicle_position(node)

    async def upload(plan: Plan) -> None:
        await upload_replan(node, plan)

    node.loop = ClosedLoop(
        node.scenario,
        node.me,
        node.status,
        bus,
        node.localiser,
        node.options.overrides,
        node._wall,
        position,
        upload,
        node.runner,
        node.membership,
        neighbours=neighbours,
    )
    node.runner.on_status = node.loop.on_status


async def vehicle_position(node: Any) -> np.ndarray | None:
    """The vehicle's position in ENU (None without a vehicle).

    Raises:
        PlannerError: the vehicle did not tell it in time.
    """
    if node.vehicle is None or node.vehicle.link is None:
        return None
    from planner.core.frames import geodetic_to_enu

    try:
        p = await node.vehicle.read_position(2.0)
    except Exception as exc:
        raise PlannerError(str(exc)) from exc
    return geodetic_to_enu(p.lat_deg, p.lon_deg, p.alt_amsl_m, node.scenario.origin)


async def upload_replan(node: Any, plan: Plan) -> None:
    """A re-plan's mission: stored (with its session file), uploaded, verified, started
    (with start_missions); a failed upload is logged and the node keeps running."""
    node.plan = plan
    node.plan_path = store_plan(node.options.state_dir, node.scenario.name, node.me, plan)
    node._session(plan, uploaded=False)
    if node.vehicle is None:
        node.status.phase = "committed"
        return
    try:
        items = await node._upload(plan)
    except PlannerError as exc:
        log.error("UAV %d: re-plan upload failed: %s", node.me, exc)
        return
    if items:
        log.info("UAV %d: re-plan mission of %d items uploaded and verified", node.me, items)
    await start_mission(node)


async def start_mission(node: Any) -> None:
    """Start the uploaded mission, when the node is told to (``start_missions``)."""
    if not node.options.start_missions or node.vehicle is None or node.vehicle.link is None:
        return
    try:
        async with node.vehicle.lock:
            await asyncio.to_thread(node.vehicle.link.start_mission, 2.0)
    except Exception as exc:
        log.warning("UAV %d: could not start the mission: %s", node.me, exc)

"""The ground-station preview: watch the consensus, see the plan before it flies.

Live (``--connect EP``): join the mission's mesh as an observer, show the consensus (in
place on a terminal, changes only on a pipe) and, once every member has committed the
same plan, ask a node for it over the info queryable. Offline (``--plan FILE``): the
same views from a plan file. ``--out DIR`` writes the pictures and one QGroundControl
``.plan`` per vehicle; ``--serve`` serves the web page (:mod:`planner.apps.web`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from links.mavlink.autopilots import Autopilot
from links.mavlink.link import GlobalPosition, HomePosition
from links.mesh.errors import MeshError
from planner.apps import plots
from planner.apps.terminal import LiveStatus
from planner.core.frames import enu_to_geodetic
from planner.errors import PlannerError, ScenarioError
from planner.plan.document import Plan
from planner.plan.mission import build_mission
from planner.plan.qgc import plan_document
from planner.plan.read import parse_plan
from planner.runtime.groundstation import TABLE_HEADER, Observer, observer_config
from planner.scenario import Scenario


@dataclass(frozen=True)
class WebOptions:
    """``--serve HOST:PORT`` parsed, and the operator's tile URL (None: the grid)."""

    host: str
    port: int
    tiles: str | None = None
    attribution: str = ""


def committed_everywhere(obs: Observer) -> bool:
    """Every member of the newest epoch has committed, all to the same plan."""
    if not obs.statuses:
        return False
    members = max(
        (tuple(s.get("members") or ()) for s in obs.statuses.values()), key=lambda m: (-len(m), m)
    )
    mine = [obs.statuses.get(i, {}) for i in members]
    digests = {s.get("plan_digest") for s in mine}
    return bool(members) and all(s.get("committed") for s in mine) and len(digests) == 1


def fetch_plan(obs: Observer, timeout: float = 5.0) -> tuple[Plan, dict[int, Any]]:
    """The committed plan (from a node's info queryable) and each member's vehicle state."""
    plan: Plan | None = None
    vehicles: dict[int, Any] = {}
    for uid in sorted(obs.statuses):
        if not obs.statuses[uid].get("committed"):
            continue
        try:
            info = obs.bus.get_info(uid, timeout)
        except MeshError:
            continue
        vehicles[uid] = info.get("vehicle_state")
        obs.backfill(uid, info)  # the rounds from before the observer attached
        if plan is None and info.get("plan"):
            plan = parse_plan(info["plan"])
    if plan is None:
        raise PlannerError("no node answered with its committed plan")
    return plan, vehicles


REQUIRED_FOR_PREVIEW = ("gdop_m", "gdop_bound_m", "target_enu_m", "layer_axis", "layers")
"""What a plan must say, beside its slots, for the preview to draw it."""


def check_previewable(plan: Plan) -> Plan:
    """The plan, if it has every field the preview draws; else one clear error."""
    for name in REQUIRED_FOR_PREVIEW:
        if getattr(plan, name) is None:
            raise ScenarioError(name, "is required to preview a plan but the plan has none")
    return plan


def describe_plan(plan: Plan) -> str:
    lines = [
        f"plan ({plan.objective}): network GDOP {plan.gdop_m:.3f} m, physical bound "
        f"{plan.gdop_bound_m:.3f} m, {len(plan.uavs)} UAVs",
        " uav  layer      East [m]     North [m]        Up [m]   lat [deg]    lon [deg]  "
        "alt AMSL [m]",
    ]
    for u in plan.uavs:
        e, n, up = u.enu_m
        lines.append(
            f" {u.id:>3}  {u.layer:>5}  {e:>12.1f}  {n:>12.1f}  {up:>12.1f}  "
            f"{u.lat_deg:>10.6f}  {u.lon_deg:>11.6f}  {u.alt_m:>12.1f}"
        )
    return "\n".join(lines)


def _nominal_vehicle(
    scenario: Scenario | None, plan: Plan, uid: int
) -> tuple[GlobalPosition, HomePosition]:
    """Where a vehicle is assumed to be when it did not say: on the ground below its start
    (below its slot when there is no scenario)."""
    alt = plan.origin.alt_m
    if scenario is not None:
        lat, lon, _ = enu_to_geodetic(scenario.uav(uid).initial_enu_m, scenario.origin)
    else:
        u = plan.uav(uid)
        lat, lon = u.lat_deg, u.lon_deg
    return (
        GlobalPosition(float(lat), float(lon), alt, 0.0),
        HomePosition(float(lat), float(lon), alt),
    )


def qgc_documents(
    scenario: Scenario | None, plan: Plan, vehicles: Mapping[int, Any] | None = None
) -> dict[int, dict[str, Any]]:
    """One QGroundControl ``.plan`` document per vehicle: built from the vehicle's own home
    and position where the node reported them, else from :func:`_nominal_vehicle`."""
    docs = {}
    for uid in plan.uav_ids:
        state = (vehicles or {}).get(uid)
        if state:
            position = GlobalPosition(**state["position"])
            home = HomePosition(**state["home"])
            autopilot = Autopilot(state["autopilot"])
        else:
            position, home = _nominal_vehicle(scenario, plan, uid)
            autopilot = Autopilot.PX4
        items = build_mission(plan.uav(uid), position, home)
        docs[uid] = plan_document(items, home, autopilot=autopilot)
    return docs


def write_outputs(
    scenario: Scenario | None,
    plan: Plan,
    out: Path,
    *,
    vehicles: dict[int, Any] | None = None,
    history: Any = None,
) -> list[Path]:
    """Pictures and one QGroundControl ``.plan`` per vehicle; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    written = [
        plots.plot_formation_3d(plan, out / "formation-3d.png", scenario=scenario),
        plots.plot_formation_top(plan, out / "formation-top.png", scenario=scenario),
        plots.plot_side(plan, out / "formation-side.png"),
    ]
    if history:
        written.append(plots.plot_consensus(list(history), out / "consensus.png"))
    for uid, doc in qgc_documents(scenario, plan, vehicles).items():
        path = out / f"uav{uid}.plan"
        path.write_text(json.dumps(doc, indent=4, allow_nan=False) + "\n", encoding="utf-8")
        written.append(path)
    (out / "plan.json").write_text(json.dumps(plan.to_json(), indent=2) + "\n", encoding="utf-8")
    written.append(out / "plan.json")
    return written


def run_live(
    scenario: Scenario,
    *,
    connect: list[str],
    key: bytes | None,
    timeout_s: float,
    out: Path | None,
    show: Callable[[str], None] = print,
    web: WebOptions | None = None,
) -> int:
    """Watch a running formation; 0 once a plan is committed everywhere (and written).
    With ``web``, serve the page until SIGINT/SIGTERM instead."""
    from links.mesh.zenoh_bus import ZenohBus, zenoh_config

    with ZenohBus(observer_config(scenario, key), zenoh_config(connect=connect)) as bus:
        if web is not None:
            return _serve_live(scenario, bus, out, web, show)
        obs = Observer(scenario, bus)
        with LiveStatus() as status:

            def tick(o: Observer) -> None:
                if o.statuses:
                    status.show(o.summary_line(), o.rows(), TABLE_HEADER)

            done = obs.wait_until(committed_everywhere, timeout_s, every=0.5, show=tick)
            tick(obs)
        if not done:
            show(f"no plan committed by every member within {timeout_s:g} s")
            show(obs.table())
            return 1
        show(obs.table())
        plan, vehicles = fetch_plan(obs)
        check_previewable(plan)
        show(describe_plan(plan))
        if out is not None:
            for path in write_outputs(scenario, plan, out, vehicles=vehicles, history=obs.history):
                show(f"wrote {path}")
    return 0


def _serve_live(
    scenario: Scenario, bus: Any, out: Path | None, web: WebOptions, show: Callable[[str], None]
) -> int:
    from planner.apps.web.live import MeshFeeder, serve
    from planner.apps.web.server import PreviewServer
    from planner.apps.web.state import LiveState
    from planner.apps.web.view import scenario_frame

    state = LiveState(mission=scenario.name, members=scenario.uav_ids)
    state.frame = scenario_frame(scenario)
    state.origin = scenario.origin
    feeder: MeshFeeder | None = None

    def on_plan(plan: Plan, vehicles: dict[int, Any]) -> dict[int, dict[str, Any]]:
        show(f"plan committed by every member: {describe_plan(plan).splitlines()[0]}")
        if out is not None:
            history = feeder.observer.history if feeder is not None else None
            for path in write_outputs(scenario, plan, out, vehicles=vehicles, history=history):
                show(f"wrote {path}")
        return qgc_documents(scenario, plan, vehicles)

    feeder = MeshFeeder(
        state, scenario, bus, on_plan=on_plan, fetch=fetch_plan, committed=committed_everywhere
    )
    server = PreviewServer(state, tiles=web.tiles, attribution=web.attribution)
    return serve(server, web.host, web.port, show=show, background=feeder.run)


def serve_offline(
    plan: Plan,
    scenario: Scenario | None,
    web: WebOptions,
    *,
    note: str,
    show: Callable[[str], None],
) -> int:
    """Serve the page of a plan file until SIGINT/SIGTERM."""
    from planner.apps.web.live import publish_plan, serve
    from planner.apps.web.server import PreviewServer
    from planner.apps.web.state import LiveState

    state = LiveState(mission=plan.mission, members=plan.uav_ids)
    state.source, state.note = "plan", note
    publish_plan(state, plan, scenario, qgc_documents(scenario, plan))
    server = PreviewServer(state, tiles=web.tiles, attribution=web.attribution)
    return serve(server, web.host, web.port, show=show)

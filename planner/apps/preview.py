"""The ground-station preview: watch the consensus, see the plan before it flies.

Live (``parallax preview --scenario FILE --connect EP``): join the mission's mesh as an
observer, print the consensus (round, each node's local and global objective,
disagreement, members) every second, and once every member has committed the same plan,
ask a node for it over the info queryable and print it. Offline (``--plan PLAN.json``):
the same views from a plan file. With ``--out DIR`` both write the plan's pictures (3-D,
along the layer axis, the consensus curves when live) and one QGroundControl ``.plan``
file per vehicle.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from links.mavlink.autopilots import Autopilot
from links.mavlink.link import GlobalPosition, HomePosition
from links.mesh.errors import MeshError
from planner.apps import plots
from planner.core.frames import enu_to_geodetic
from planner.errors import PlannerError, ScenarioError
from planner.plan.document import Plan
from planner.plan.mission import build_mission
from planner.plan.qgc import write_plan
from planner.plan.read import parse_plan
from planner.runtime.groundstation import Observer, observer_config
from planner.scenario import Scenario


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
        " uav  layer      East [m]     North [m]        Up [m]   lat [deg]    lon [deg]  alt [m]",
    ]
    for u in plan.uavs:
        e, n, up = u.enu_m
        lines.append(
            f" {u.id:>3}  {u.layer:>5}  {e:>12.1f}  {n:>12.1f}  {up:>12.1f}  "
            f"{u.lat_deg:>10.6f}  {u.lon_deg:>11.6f}  {u.alt_m:>7.1f}"
        )
    return "\n".join(lines)


def _nominal_vehicle(scenario: Scenario, uid: int) -> tuple[GlobalPosition, HomePosition]:
    """Where a vehicle is assumed to be when it did not say: on the ground below its start."""
    lat, lon, _ = enu_to_geodetic(scenario.uav(uid).initial_enu_m, scenario.origin)
    alt = scenario.origin.alt_m
    return (
        GlobalPosition(float(lat), float(lon), alt, 0.0),
        HomePosition(float(lat), float(lon), alt),
    )


def write_outputs(
    scenario: Scenario,
    plan: Plan,
    out: Path,
    *,
    vehicles: dict[int, Any] | None = None,
    history: list[Any] | None = None,
) -> list[Path]:
    """Pictures and one QGroundControl ``.plan`` per vehicle; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    doc = plan.to_json()
    written = [
        plots.plot_formation_3d(doc, out / "formation-3d.png"),
        plots.plot_formation_top(
            doc, out / "formation-top.png", min_separation_m=scenario.min_separation_m
        ),
    ]
    if history:
        written.append(plots.plot_consensus(history, out / "consensus.png"))
    for uid in plan.uav_ids:
        state = (vehicles or {}).get(uid)
        if state:
            position = GlobalPosition(**state["position"])
            home = HomePosition(**state["home"])
            autopilot = Autopilot(state["autopilot"])
        else:
            position, home = _nominal_vehicle(scenario, uid)
            autopilot = Autopilot.PX4
        items = build_mission(plan.uav(uid), position, home)
        written.append(write_plan(out / f"uav{uid}.plan", items, home, autopilot=autopilot))
    (out / "plan.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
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
) -> int:
    """Watch a running formation; 0 once a plan is committed everywhere (and written)."""
    from links.mesh.zenoh_bus import ZenohBus, zenoh_config

    with ZenohBus(observer_config(scenario, key), zenoh_config(connect=connect)) as bus:
        obs = Observer(scenario, bus)
        last = 0.0

        def tick(o: Observer) -> None:
            nonlocal last
            if time.monotonic() - last >= 1.0 and o.statuses:
                show(o.summary_line())
                show(o.table())
                last = time.monotonic()

        if not obs.wait_until(committed_everywhere, timeout_s, every=0.2, show=tick):
            show(f"no plan committed by every member within {timeout_s} s")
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

"""A plan checked against the scenario it is said to belong to: the mission's name, the
UAV ids and the number of layers must agree (one clear error naming what differs)."""

from __future__ import annotations

from planner.errors import ScenarioError
from planner.plan.document import Plan
from planner.scenario import Scenario


def check_plan_matches(plan: Plan, scenario: Scenario, *, field: str = "--plan") -> Plan:
    """``plan`` if it belongs to ``scenario``; else :class:`ScenarioError` on ``field``.

    A plan that does not name its mission (a hand-made one) is checked on its UAVs and
    layers only.
    """
    if plan.mission is not None and plan.mission != scenario.name:
        raise ScenarioError(
            field, f"the plan is of mission {plan.mission!r} but the scenario is {scenario.name!r}"
        )
    ids, want = set(plan.uav_ids), set(scenario.uav_ids)
    if ids != want:
        parts = []
        if want - ids:
            parts.append(f"no slot for UAVs {_ids(want - ids)}")
        if ids - want:
            parts.append(f"UAVs {_ids(ids - want)} are not in the scenario")
        raise ScenarioError(
            field,
            f"the plan's {len(ids)} UAVs do not match the scenario's {len(want)} "
            f"({'; '.join(parts)})",
        )
    if plan.layers is not None and len(plan.layers) != len(scenario.layers):
        raise ScenarioError(
            field,
            f"the plan has {len(plan.layers)} layers but the scenario {scenario.name!r} "
            f"has {len(scenario.layers)}",
        )
    return plan


def _ids(ids: set[int], most: int = 8) -> str:
    shown = sorted(ids)
    text = ", ".join(str(i) for i in shown[:most])
    return text + (f" … ({len(shown)} in all)" if len(shown) > most else "")

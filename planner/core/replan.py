"""When the formation re-plans around what it has learned: a pure rule of its state and the
present moment.

The predicted gain of a new plan is g = 1 − GDOP_new / GDOP_now, both network GDOPs
(√trace of the CRLB of one bearing per UAV, :func:`planner.core.localisation.snapshot_fisher`)
about the current estimate: GDOP_now of the geometry flown now, GDOP_new of the plan a
new epoch would make around the estimate. The rule re-plans when

- g ≥ ``gain`` (the threshold), and
- the rule is armed: it disarms at each re-plan and re-arms once g has fallen below
  ``gain − hysteresis`` (a plan that sits on the threshold does not chatter), and
- at least ``min_interval_s`` have passed since the last re-plan, and
- the estimate has moved significantly: the plan's centre would move by more than
  ``significance`` times the estimate's √trace (an estimate still made of a handful of
  bearings does not move the formation), and
- the estimate has settled: it moved by less than its √trace since the previous
  judgement (Gauss–Newton and the consensus have caught up with the bearings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from planner.core import localisation as loc


@dataclass(frozen=True)
class ReplanRule:
    gain: float = 0.10
    hysteresis: float = 0.03
    min_interval_s: float = 30.0
    significance: float = 3.0


@dataclass(frozen=True)
class ReplanState:
    """Attributes: armed; last_s the time of the last re-plan (−inf: none); count."""

    armed: bool = True
    last_s: float = -math.inf
    count: int = 0


def predicted_gain(
    now_sensors_enu: np.ndarray,
    new_sensors_enu: np.ndarray,
    estimate_enu: np.ndarray,
    sigma_az_rad: float,
    sigma_el_rad: float,
) -> float:
    """g = 1 − GDOP_new / GDOP_now about the estimate (−inf … 1; 0 if both unobservable)."""
    now = loc.crlb_sqrt_trace(
        loc.snapshot_fisher(now_sensors_enu, estimate_enu, sigma_az_rad, sigma_el_rad)
    )
    new = loc.crlb_sqrt_trace(
        loc.snapshot_fisher(new_sensors_enu, estimate_enu, sigma_az_rad, sigma_el_rad)
    )
    if not math.isfinite(new):
        return -math.inf
    if not math.isfinite(now):
        return 1.0
    return 1.0 - new / now


def decide(
    state: ReplanState,
    now_s: float,
    gain: float,
    rule: ReplanRule,
    *,
    shift_m: float = math.inf,
    sigma_m: float = 0.0,
    settled: bool = True,
) -> tuple[bool, ReplanState]:
    """(re-plan now?, the next state); ``shift_m`` how far the plan's centre would move,
    ``sigma_m`` the estimate's √trace, ``settled`` whether it has settled."""
    armed = state.armed or gain < rule.gain - rule.hysteresis
    moved = settled and shift_m > rule.significance * sigma_m
    if armed and moved and gain >= rule.gain and now_s - state.last_s >= rule.min_interval_s:
        return True, ReplanState(armed=False, last_s=float(now_s), count=state.count + 1)
    return False, replace(state, armed=armed)


def horizontal_shift(
    plan_target_enu: np.ndarray, estimate_enu: np.ndarray, axis: np.ndarray
) -> np.ndarray:
    """The move of the plan's centre in the layer planes (the layers stay in space)."""
    shift = np.asarray(estimate_enu, float) - np.asarray(plan_target_enu, float)
    n = np.asarray(axis, float)
    return shift - float(shift @ n) * n


def recentred_gain(
    slots_enu: np.ndarray,
    plan_target_enu: np.ndarray,
    estimate_enu: np.ndarray,
    axis: np.ndarray,
    sigma_az_rad: float,
    sigma_el_rad: float,
) -> float:
    """The predicted gain of re-planning the formation flown now (``slots``, planned about
    ``plan_target``) around ``estimate``: the new plan is predicted to be the same rings
    moved in their layer planes under the estimate (what a plan around it is for the
    ``paper`` objective; the layers stay where they are), the UAVs in the same slots."""
    shift = horizontal_shift(plan_target_enu, estimate_enu, axis)
    slots = np.asarray(slots_enu, float)
    return predicted_gain(slots, slots + shift, estimate_enu, sigma_az_rad, sigma_el_rad)


def settled(previous: np.ndarray | None, now: np.ndarray, sigma_m: float) -> bool:
    """The estimate moved by less than its √trace since the previous judgement."""
    if previous is None:
        return False
    return float(np.linalg.norm(np.asarray(now) - np.asarray(previous))) < sigma_m


def judge(
    state: ReplanState,
    now_s: float,
    rule: ReplanRule,
    *,
    slots_enu: np.ndarray,
    plan_target_enu: np.ndarray,
    estimate_enu: np.ndarray,
    sigma_m: float,
    previous_enu: np.ndarray | None,
    axis: np.ndarray,
    sigma_az_rad: float,
    sigma_el_rad: float,
) -> tuple[bool, ReplanState, float]:
    """The whole rule on one estimate (position ``estimate_enu``, √trace ``sigma_m``;
    ``previous_enu`` the last judged one predicted to now): (re-plan now?, the next state,
    the predicted gain). The in-process loop and the node both judge with it."""
    gain = recentred_gain(
        slots_enu, plan_target_enu, estimate_enu, axis, sigma_az_rad, sigma_el_rad
    )
    shift = horizontal_shift(plan_target_enu, estimate_enu, axis)
    go, state = decide(
        state,
        now_s,
        gain,
        rule,
        shift_m=float(np.linalg.norm(shift)),
        sigma_m=sigma_m,
        settled=settled(previous_enu, estimate_enu, sigma_m),
    )
    return go, state, gain

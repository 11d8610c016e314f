"""The leader's re-plan announcement: what it says, and each member's check of it.

The leader (the lowest member id) announces re-plan k in its status (``emitter.replan``)
when the re-plan rule fires: only *that* re-plan k starts, around which estimate, and
from which current positions. Every member then runs the epoch over the mesh itself
(:mod:`.loop`). Before it does, it checks the announced estimate against its own
push-sum estimate of the emitter at the same moment: both are copies of one consensus,
so they agree to a fraction of the estimate's √trace (docs/localisation.md). A member
refuses an announcement whose estimate lies more than :data:`ESTIMATE_TOLERANCE` of its
own √trace from its own estimate, or that it cannot check (no finite estimate of its
own): a compromised leader cannot move the formation around an emitter that is not where
the formation measured it.

Status field ``emitter.replan`` (the leader's)::

    {"number": k, "around_enu_m": [e, n, u], "gain": float, "at_s": float,
     "members": [ids], "current": {"<id>": [e, n, u], ...}, "reason": str}
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.core.estimator import Estimate

ESTIMATE_TOLERANCE = 3.0
"""How far (in the member's own estimate's √trace) the announced estimate may lie from
the member's own before it is refused. The consensus copies agree to under 0.2 √trace
for a static emitter and under 0.75 √trace while a moving one is tracked, in process
(docs/localisation.md), and to under 0.6 √trace over 19 processes on 2 cores; the rule
re-plans only on a settled estimate (moved by less than its √trace since the last
judgement), so an honest leader stays well inside 3 √trace."""


@dataclass(frozen=True)
class Announcement:
    """Re-plan ``number``: around ``around``, from the ``current`` positions of the
    ``members`` (as the leader knows them), judged at the leader's ``at_s``."""

    number: int
    around: np.ndarray
    members: tuple[int, ...]
    current: dict[int, np.ndarray]
    at_s: float
    gain: float
    reason: str


def _vector(v: Any) -> bool:
    return (
        isinstance(v, list)
        and len(v) == 3
        and all(type(c) in (int, float) and math.isfinite(c) for c in v)
    )


def parse(emitter_field: Any) -> Announcement | None:
    """The announcement in a status' ``emitter`` field, or None (none, or malformed)."""
    if not isinstance(emitter_field, dict) or not isinstance(emitter_field.get("replan"), dict):
        return None
    a = emitter_field["replan"]
    number, around, members = a.get("number"), a.get("around_enu_m"), a.get("members")
    current, at_s = a.get("current"), a.get("at_s")
    if type(number) is not int or number <= 0 or not _vector(around):
        return None
    if not isinstance(members, list) or not all(type(m) is int for m in members):
        return None
    if not isinstance(current, dict) or not all(
        isinstance(k, str) and k.isdigit() and _vector(v) for k, v in current.items()
    ):
        return None
    if type(at_s) not in (int, float) or not math.isfinite(at_s):
        return None
    gain = a.get("gain")
    return Announcement(
        number,
        np.array(around, float),
        tuple(sorted(set(members))),
        {int(k): np.array(v, float) for k, v in current.items()},
        float(at_s),
        float(gain) if type(gain) in (int, float) else math.nan,
        str(a.get("reason", "")),
    )


def distance(around: np.ndarray, own: Estimate) -> float:
    """How far the announced estimate lies from this member's own, in its own √trace
    (inf when this member has no finite estimate to check it with)."""
    sd = own.sqrt_trace_m
    pos = own.position_enu_m
    if not (math.isfinite(sd) and sd > 0.0 and np.all(np.isfinite(pos))):
        return math.inf
    return float(np.linalg.norm(np.asarray(around, float) - pos) / sd)


def refusal(a: Announcement, own: Estimate) -> str | None:
    """Why this member refuses ``a`` (its estimate is too far from the member's own), or
    None: it accepts."""
    d = distance(a.around, own)
    if d <= ESTIMATE_TOLERANCE:
        return None
    if not math.isfinite(d):
        return f"re-plan {a.number}: no estimate of its own to check the leader's with"
    return (
        f"re-plan {a.number}: the leader's estimate lies {d:.1f} sqrt(trace) from this "
        f"node's (more than {ESTIMATE_TOLERANCE:g})"
    )

"""Checks of a proposed plan before a node adopts it (pure).

The agreement (:mod:`planner.core.agreement`) floods the proposal of the smallest
proposer id. A proposal is taken as it is relayed, so a node checks every one itself
before it keeps it as ``best``, and again, at every round, the one it keeps (its own
iterate moves) and the one it commits:

1. ``proposer``: the proposer is a member of the epoch (a UAV of the problem);
2. ``constraints``: the plan is inside the constraint set X (radii within their bounds
   and rotations wrapped, up to the quantum of :func:`~planner.core.agreement.quantise`);
3. ``separation``: its UAV positions keep every pair at least the minimum separation
   apart;
4. ``distance``: the plan is near the node's own iterate in the decision vector, in the
   relative metric of :func:`planner.core.pushsum.distance` (radii relative to the radius,
   rotations wrapped on the circle), within :func:`near_tolerance`: the quantum of a plan
   plus the convergence tolerance, plus ``hold`` rounds of the node's own current spread
   (the larger of its disagreement with its neighbours and its own last step) if it has
   settled by the tolerance, never more than one round's largest move (``trust``; all
   of it for a node that has not settled, e.g. one converged only by the round budget
   under noisy estimates: what it sees this round does not bound how far the others'
   copies wander). An honest proposal is another node's
   copy when it converged; in the hold window (2·D·h rounds: the proposal crosses the
   graph, its news comes back) the copies differ by at most D hops of disagreement and
   move by at most one step a round each. This is what the objective does not see: a
   plan with the rings rotated scores the same where the objective ignores rotations, but
   moves the UAVs by hundreds of metres;
5. ``objective``: once the node has converged, the plan's global objective (true target,
   every term) is no worse than that of the node's own iterate by more than
   :data:`OBJECTIVE_TOLERANCE` relative. Before that the node's iterate may sit anywhere
   (the objectives are not convex: the start can even score better than the optimum
   the consensus reaches), so the comparison waits for the node's own convergence; the
   kept ``best`` is checked again every round, so a plan taken on trust early is
   dropped once the node knows better, before any commit of a converged node.

An honest proposal is a converged iterate, so it passes all five on every node, and a
clean run rejects nothing: the node-by-node simulation runs the same checks in the same
rounds as the onboard node; the vectorised one (``Fleet``), which has
no attacker to meet, does not run them, and commits the same plan. A proposal that
fails is not kept, and is counted by the reason's name.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from planner.core.agreement import Proposal
    from planner.core.objectives import Problem

OBJECTIVE_TOLERANCE = 0.1
"""How much worse (relative) than the node's own iterate a plan's objective may be: the
iterates of the nodes that do not own a radius's gradient approach it slowly, so a
converged node may still score a few per cent below the plan it is about to commit."""
RHO_SLACK_M = 1e-6
PHI_SLACK_RAD = 1e-9
REASONS = ("proposer", "constraints", "separation", "distance", "objective")
"""The names of the checks, in their order (the counters are ``plan_<name>``)."""
_MEMO_SIZE = 64


def static_check(problem: Problem, proposal: Proposal, min_separation_m: float) -> str | None:
    """The checks that do not depend on the node's iterate; the first failing name."""
    from planner.core import agreement as ag

    if proposal.proposer not in problem.sigma_by_id:
        return "proposer"
    if len(proposal.plan) != problem.dim:
        return "constraints"
    x = ag.dequantise(proposal.plan)
    c = problem.constraints
    rho, phi = x[0::2], x[1::2]
    if not (
        np.all(np.isfinite(x))
        and np.all(rho >= c.rho_lo - RHO_SLACK_M)
        and np.all(rho <= c.rho_hi + RHO_SLACK_M)
        and np.all(np.abs(phi) <= math.pi + PHI_SLACK_RAD)
    ):
        return "constraints"
    if min_separation_m > 0 and not ag.plan_is_separated(
        problem.formation, problem.current_by_id, x, min_separation_m
    ):
        return "separation"
    return None


def spread(step: float, disagreement: float, settled: bool) -> float:
    """A node's spread for :func:`near_tolerance`: the larger of its last step and its
    disagreement (NaN: no neighbour heard) if it has settled by the tolerance; infinite
    if not (converged only by the budget, or not at all): then what it sees of the
    neighbours heard this round does not bound how far the others' copies wander."""
    if not settled:
        return math.inf
    return max(step, 0.0 if math.isnan(disagreement) else disagreement)


def near_tolerance(
    problem: Problem, *, tolerance: float, hold: int, trust: float, spread: float
) -> float:
    """How far (relative, :func:`planner.core.pushsum.distance`) a plan may lie from the
    node's own iterate: the quantum of a plan at the smallest radius of the box and the
    convergence ``tolerance``, plus ``hold`` rounds of the node's ``spread`` (its current
    disagreement or step, the larger), at most ``trust`` (a copy's largest move in one
    round). A NaN ``spread`` (no neighbour heard) counts as 0, an infinite one (a node not
    settled) as ``trust``."""
    from planner.core import agreement as ag

    rho_lo = float(np.min(problem.constraints.rho_lo))
    quantum = max(ag.RHO_QUANTUM_M / max(rho_lo, ag.RHO_QUANTUM_M), ag.PHI_QUANTUM_RAD)
    spread = 0.0 if math.isnan(spread) else spread
    return quantum + tolerance + min(hold * max(spread, 0.0), trust)


def distance_check(proposal: Proposal, own_x: np.ndarray, near: float) -> str | None:
    """``"distance"`` if the plan is further than ``near`` from the node's own iterate."""
    from planner.core import agreement as ag
    from planner.core.pushsum import distance

    d = distance(ag.dequantise(proposal.plan), np.asarray(own_x, float))
    return None if d <= near else "distance"


def objective_check(problem: Problem, proposal: Proposal, own_x: np.ndarray) -> str | None:
    """``"objective"`` if the plan is clearly worse than the node's own iterate."""
    from planner.core import agreement as ag

    theirs = problem.global_cost(ag.dequantise(proposal.plan))
    ours = problem.global_cost(np.asarray(own_x, float))
    if not math.isfinite(theirs):
        return "objective"
    if math.isfinite(ours) and theirs > ours + OBJECTIVE_TOLERANCE * abs(ours):
        return "objective"
    return None


def check(
    problem: Problem,
    proposal: Proposal,
    own_x: np.ndarray,
    min_separation_m: float,
    converged: bool = True,
    near: float | None = None,
) -> str | None:
    """All five checks (the objective only once ``converged``; the distance when ``near``,
    :func:`near_tolerance`, is given); the first failing name.

    The static checks of a proposal are remembered per problem (a few dozen at most: a
    proposal is relayed by every neighbour in every round).
    """
    memo = problem.__dict__.setdefault("_validation_memo", {})  # a cache, as DsspaConfig's
    key = (proposal.proposer, proposal.plan, min_separation_m)
    if key not in memo:
        if len(memo) >= _MEMO_SIZE:
            memo.clear()
        memo[key] = static_check(problem, proposal, min_separation_m)
    if memo[key] is not None:
        return memo[key]
    if near is not None and (why := distance_check(proposal, own_x, near)) is not None:
        return why
    return objective_check(problem, proposal, own_x) if converged else None

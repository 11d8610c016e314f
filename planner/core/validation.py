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
4. ``objective``: once the node has converged, the plan's global objective (true target,
   every term) is no worse than that of the node's own iterate by more than
   :data:`OBJECTIVE_TOLERANCE` relative. Before that the node's iterate may sit anywhere
   (the objectives are not convex: the start can even score better than the optimum
   the consensus reaches), so the comparison waits for the node's own convergence; the
   kept ``best`` is checked again every round, so a plan taken on trust early is
   dropped once the node knows better, before any commit of a converged node.

An honest proposal is a converged iterate, so it passes all four on every node, and a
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
REASONS = ("proposer", "constraints", "separation", "objective")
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
) -> str | None:
    """All four checks (the objective only once ``converged``); the first failing name.

    The static checks of a proposal are remembered per problem (a few dozen at most: a
    proposal is relayed by every neighbour in every round).
    """
    memo = problem.__dict__.setdefault("_validation_memo", {})  # a cache, as DsspaConfig's
    key = (proposal.proposer, proposal.plan, min_separation_m)
    if key not in memo:
        if len(memo) >= _MEMO_SIZE:
            memo.clear()
        memo[key] = static_check(problem, proposal, min_separation_m)
    if memo[key] is not None or not converged:
        return memo[key]
    return objective_check(problem, proposal, own_x)

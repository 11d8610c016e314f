"""Agreement on one committed plan, bit for bit (pure functions on small frozen values).

Protocol (runs inside every DSSPA round, carried by the ``best`` field of each message):

1. A node that has converged, and has not yet heard of any proposal, *proposes* its own
   estimate, quantised canonically (:func:`quantise`: radii in integer micrometres,
   wrapped rotations in integer nanoradians). A proposal is fixed once made.
2. Every node keeps as ``best`` the proposal of the smallest proposer id it has seen (its
   own or any message's ``best``) and forwards it in every message (flooding) — among
   the proposals that pass its own checks (:mod:`planner.core.validation`: a member
   proposed it, it is inside the constraint set, separated, and not clearly worse than
   the node's own iterate). ``best`` is checked again every round until the commit, and
   a proposal that fails is dropped and counted (``rejected``).
3. A node *commits* ``best`` once it has stayed unchanged for ``hold`` rounds and the
   node has converged itself (or, if it has not, after 3·``hold`` rounds). With
   ``hold = 2·D·h`` (D the diameter of the communication graph, h the number of rounds
   within which every link delivers at least once: 1 without loss, else the window W;
   :func:`planner.core.graphs.commit_hold`) every proposal reaches every node within D·h
   rounds, and no node proposes once a proposal has reached it, so every competing
   proposal exists within D·h rounds of the first and has reached everyone D·h rounds
   later: all nodes commit the same one, at most D·h + 3·hold rounds after the first
   node converged. A committed node that later sees a different ``best`` records a conflict
   (never expected; tests assert it stays false).

The committed plan is the dequantised integers, so it is identical on every node; its
UAV positions keep every pair at least the minimum separation apart (checked before a node
proposes, :func:`plan_is_separated`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from planner.core import formation as fm

RHO_QUANTUM_M = 1e-6
"""Radius quantum of a committed plan (1 µm)."""
PHI_QUANTUM_RAD = 1e-9
"""Rotation quantum of a committed plan (1 nrad)."""


@dataclass(frozen=True)
class Proposal:
    """A quantised plan and who proposed it. ``plan`` alternates ρ (µm) and φ (nrad) ints."""

    proposer: int
    plan: tuple[int, ...]

    def x(self) -> np.ndarray:
        return dequantise(self.plan)


@dataclass(frozen=True)
class AgreementState:
    """One node's view of the agreement.

    Attributes:
        proposal: this node's own proposal, once made.
        best: the smallest-id proposal seen so far.
        best_since: round at which ``best`` last changed.
        committed: the committed proposal, once committed.
        commit_round: round of the commit.
        conflict: a different ``best`` arrived after the commit (never expected).
        rejected: proposals refused by the checks, by the name of the failed check.
    """

    proposal: Proposal | None = None
    best: Proposal | None = None
    best_since: int = -1
    committed: Proposal | None = None
    commit_round: int = -1
    conflict: bool = False
    rejected: Mapping[str, int] = field(default_factory=dict)


def quantise(x: np.ndarray) -> tuple[int, ...]:
    """Canonical integer form of x: ρ → round(ρ / 1 µm), φ → round(wrap(φ) / 1 nrad)."""
    x = np.asarray(x, float)
    out: list[int] = []
    for q in range(len(x) // 2):
        out.append(round(float(x[2 * q]) / RHO_QUANTUM_M))
        out.append(round(math.remainder(float(x[2 * q + 1]), 2.0 * math.pi) / PHI_QUANTUM_RAD))
    return tuple(out)


def dequantise(plan: tuple[int, ...]) -> np.ndarray:
    """The decision vector of a quantised plan (exactly reproducible on every node)."""
    x = np.empty(len(plan))
    x[0::2] = np.array(plan[0::2], dtype=float) * RHO_QUANTUM_M
    x[1::2] = np.array(plan[1::2], dtype=float) * PHI_QUANTUM_RAD
    return x


def plan_is_separated(
    formation: fm.Formation,
    current_by_id: dict[int, np.ndarray],
    x: np.ndarray,
    min_separation_m: float,
) -> bool:
    """True if the UAV positions of plan x keep every pair ≥ ``min_separation_m`` apart."""
    pos = fm.order_slots_for_uavs(formation, x, current_by_id)
    ids = tuple(sorted(pos))
    d, _, _ = fm.min_separation(np.array([pos[i] for i in ids]))
    return d >= min_separation_m


def update(
    state: AgreementState,
    heard: list[Proposal],
    own: Proposal | None,
    round: int,
    hold: int,
    *,
    converged: bool = True,
    check: Callable[[Proposal], str | None] | None = None,
) -> AgreementState:
    """One round of the agreement.

    Args:
        state: the node's agreement state after the previous round.
        heard: the ``best`` proposals of the messages absorbed this round.
        own: this node's proposal if it may propose now (converged, plan separated), else
            ``None``; ignored once the node has proposed or heard of a proposal.
        round: the current round.
        hold: rounds ``best`` must stay unchanged before committing.
        converged: whether this node has converged; a node that has not waits up to
            ``3·hold`` rounds (so that its own estimate is close to the plan it commits),
            then commits anyway.
        check: returns why a proposal of another node must not be kept (None: keep it);
            applied to every distinct proposal heard and, until the commit, to ``best``.
    """
    rejected = dict(state.rejected)
    best_before = state.best
    if check is not None and state.committed is None:
        verdicts: dict[Proposal, str | None] = {}
        for p in {*heard, *([best_before] if best_before is not None else [])}:
            if p != state.proposal:
                verdicts[p] = why = check(p)
                if why is not None:
                    rejected[why] = rejected.get(why, 0) + 1
        heard = [p for p in heard if verdicts.get(p) is None]
        if best_before is not None and verdicts.get(best_before) is not None:
            best_before = None
    proposal = state.proposal
    if proposal is None and own is not None and best_before is None and not heard:
        proposal = own
    candidates = [p for p in (best_before, proposal, *heard) if p is not None]
    best = min(candidates, key=lambda p: (p.proposer, p.plan)) if candidates else None
    best_since = state.best_since if best == state.best else round
    committed, commit_round, conflict = state.committed, state.commit_round, state.conflict
    waited = round - best_since
    if (
        committed is None
        and best is not None
        and ((waited >= hold and converged) or waited >= 3 * hold)
    ):
        committed, commit_round = best, round
    if committed is not None and best != committed:
        conflict = True
    return AgreementState(
        proposal, best, best_since, committed, commit_round, conflict, rejected
    )

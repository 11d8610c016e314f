"""Agreement on one committed plan, bit for bit (pure functions on small frozen values).

Protocol (runs inside every DSSPA round, carried by the ``best`` field of each message):

1. A node that has converged (or reached the round budget, :mod:`planner.core.dsspa`) and
   has not yet heard of any proposal may *propose* its own estimate, quantised canonically
   (:func:`quantise`: radii in integer micrometres, wrapped rotations in integer
   nanoradians), if its plan keeps the minimum separation (:func:`plan_is_separated`).
   Up to the budget round B only the *leader* (the epoch's smallest member id) may
   propose; after B everybody may. A proposal is fixed once made.
2. Every node keeps as ``best`` the proposal of the smallest proposer id it has seen (its
   own or any message's ``best``) and forwards it in every message (flooding) — among
   the proposals that pass its own checks (:mod:`planner.core.validation`: a member
   proposed it, it is inside the constraint set, separated, near the node's own iterate
   and not clearly worse than it). ``best`` is checked again every round until the
   commit, and a proposal that fails is dropped and counted (``rejected``).
3. A node that has converged itself commits ``best`` at once if it is the leader's, any
   other proposal once it has stayed unchanged for ``hold`` rounds; a node that has not
   converged commits ``best`` after 3·``hold`` rounds unchanged. So a proposal is
   committed only after it passed the checks against the node's own converged iterate
   (the distance check is tight only then), or after 3·``hold`` rounds of passing the
   looser one of a node still moving: the leader's claim alone is not enough. A node
   that has heard nobody for more than ``hold`` rounds commits nothing: it is cut off.

Why every node commits the same plan. The leader proposes, if at all, by round B and
nobody else before B + 1; its proposal reaches every node within D·h rounds (D the
diameter, h the rounds within which every link delivers once:
:func:`planner.core.graphs.commit_hold`). A later proposal p can make a node commit only
after hold = 2·D·h rounds, at round ≥ B + 1 + 2·D·h, when that node already holds the
leader's, whose id is the smallest of all: it commits the leader's, as everybody who
committed it (at once, or once converged). Without a leader's proposal (it failed, or its
plan was not separated) every competing proposal exists within D·h rounds of the first
and has reached everyone D·h rounds later, so the hold rule alone gives one plan. A
committed node that later sees a different ``best`` records a conflict (never expected;
tests assert it stays false).

The committed plan is the dequantised integers, so it is identical on every node.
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
    return tuple(int(v) for v in quantise_rows(np.asarray(x, float)[None])[0])


def quantise_rows(xs: np.ndarray) -> np.ndarray:
    """:func:`quantise` of every row of ``xs`` ``(M, n)`` → int64 ``(M, n)`` (half to even,
    elementwise: a row gives the same integers alone or in a stack)."""
    xs = np.asarray(xs, float)
    out = np.empty(xs.shape, dtype=np.int64)
    out[:, 0::2] = np.rint(xs[:, 0::2] / RHO_QUANTUM_M)
    out[:, 1::2] = np.rint(fm.wrap_angle(xs[:, 1::2]) / PHI_QUANTUM_RAD)
    return out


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
    """True if the UAV positions of plan x keep every pair ≥ ``min_separation_m`` apart.

    Closed form first: two UAVs of different layers are at least their layers' axial gap
    apart, and two of one ring at least min(l, 2ρ sin(g/2)) apart, g = 2π − (n − 1)Δ the
    gap that closes the ring (every other pair of slots is a whole number of steps Δ
    apart, no closer than one). Only when that bound is below the minimum are the
    positions compared pair by pair.
    """
    if min_separation_bound(formation, x) >= min_separation_m:
        return True
    slots = fm.slot_positions(np.asarray(x, float), formation)
    d, _, _ = fm.min_separation(slots)
    return d >= min_separation_m


def min_separation_bound(formation: fm.Formation, x: np.ndarray) -> float:
    """A lower bound on the closest pair of plan x (see :func:`plan_is_separated`)."""
    x = np.asarray(x, float)
    offsets = np.sort([layer.offset_m for layer in formation.layers])
    bound = float(np.min(np.diff(offsets))) if len(offsets) > 1 else math.inf
    base = formation.baseline_m
    for q, layer in enumerate(formation.layers):
        if layer.size < 2:
            continue
        rho = float(x[2 * q])
        step = fm.ring_step(rho, base)
        gap = 2.0 * math.pi - (layer.size - 1) * step
        if gap < 0.0:  # the ring overlaps itself by more than a turn: no cheap bound
            return 0.0
        bound = min(bound, base, 2.0 * rho * math.sin(min(gap, math.pi) / 2.0))
    return bound


def may_propose(node: int, round: int, *, leader: int | None, budget: int) -> bool:
    """Whether ``node`` may propose in ``round``: the leader up to the budget round, anyone
    after it (everyone at any time when there is no leader)."""
    return leader is None or (node == leader) == (round <= budget)


def update(
    state: AgreementState,
    heard: list[Proposal],
    own: Proposal | None,
    round: int,
    hold: int,
    *,
    converged: bool = True,
    leader: int | None = None,
    isolated: bool = False,
    check: Callable[[Proposal], str | None] | None = None,
) -> AgreementState:
    """One round of the agreement.

    Args:
        state: the node's agreement state after the previous round.
        heard: the ``best`` proposals of the messages absorbed this round.
        own: this node's proposal if it may propose now (converged, plan separated, its
            turn: :func:`may_propose`), else ``None``; ignored once the node has proposed
            or heard of a proposal.
        round: the current round.
        hold: rounds ``best`` must stay unchanged before committing.
        converged: whether this node has converged; a node that has not waits up to
            ``3·hold`` rounds (so that its own estimate is close to the plan it commits),
            then commits anyway.
        leader: the proposer whose proposal a converged node commits at once (None: none is).
        isolated: the node has heard nobody for more than ``hold`` rounds; it commits
            nothing then (cut off, it cannot know what the others committed).
        check: returns why a proposal of another node must not be kept (None: keep it);
            applied to every distinct proposal heard and, until the commit, to ``best``.
    """
    heard, best_before, rejected = _checked(state, heard, check)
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
        and not isolated
        and (((best.proposer == leader or waited >= hold) and converged) or waited >= 3 * hold)
    ):
        committed, commit_round = best, round
    if committed is not None and best != committed:
        conflict = True
    return AgreementState(proposal, best, best_since, committed, commit_round, conflict, rejected)


def _checked(
    state: AgreementState,
    heard: list[Proposal],
    check: Callable[[Proposal], str | None] | None,
) -> tuple[list[Proposal], Proposal | None, dict[str, int]]:
    """The proposals heard that pass ``check``, ``best`` if it still passes, and the
    counts of refusals (each distinct proposal once a round; none after the commit)."""
    rejected = dict(state.rejected)
    best = state.best
    if check is None or state.committed is not None:
        return heard, best, rejected
    verdicts: dict[Proposal, str | None] = {}
    for p in {*heard, *([best] if best is not None else [])}:
        if p != state.proposal:
            verdicts[p] = why = check(p)
            if why is not None:
                rejected[why] = rejected.get(why, 0) + 1
    kept = [p for p in heard if verdicts.get(p) is None]
    if best is not None and verdicts.get(best) is not None:
        best = None
    return kept, best, rejected

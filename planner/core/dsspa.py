"""The DSSPA node step: one pure function shared by every runtime (simulation, node).

``step(state, inbox, round, problem=..., config=...) -> (state, message)`` takes a node's
state, the messages it heard this round and the round number, and returns its new state
and the message to broadcast. No I/O, clocks or global random state: node i's noisy target
estimate of round t comes from ``np.random.default_rng([seed, i, t])`` and the inbox is
processed in sender order, so any runtime that delivers the same messages reproduces the
same plan.

The iteration is push-sum with gradient tracking (Push-DIGing: Nedić, Olshevsky & Shi
2017, "Achieving geometric convergence for distributed optimization over time-varying
graphs"), made robust to lost messages with running sums (Hadjicostis, Domínguez-García &
Vaidya 2016), plus a tracker of the network's Fisher information. Node i holds a weight
y_i and three masses: z_i (the decision), s_i (F = Σ_j F_j, 6 numbers) and h_i (the
gradient Σ_j g_j); its estimates are x_i = Ω_X(z_i/y_i), F̂_i = N s_i/y_i and N h_i/y_i.
Round t:

1. **Fuse** (:func:`fuse`): absorb every new running sum σ_{j→i} − ρ_{ij} into the masses
   (rotations unwrapped on the circle); v_i = Ω_X(z_i/y_i).
2. **Own terms** (:mod:`planner.core.terms`): F_i(v_i) and g_i(v_i) through F̂ with the
   node's target estimate T̂_i(t).
3. **Track and descend** (:func:`advance`): the trackers carry the residuals of the model
   made at the start (:mod:`planner.core.surrogate`): s_i += w_i(t) − w_i(t−1),
   h_i += u_i(t) − u_i(t−1), so Σ_i s_i = Σ_i w_i and Σ_i h_i = Σ_i u_i at the current
   copies whatever was lost in flight; ∇̂Φ_i = ∇Φ(x_a) + H (v_i − x_a) + N h_i/y_i; then
   z_i/y_i moves by −S ∇̂Φ_i (S the step matrix, :func:`planner.core.surrogate.descent_matrix`),
   shortened to at most ``trust`` and with its radii clipped to the box. A node whose copy
   has drifted more than ``refresh`` from where its model was made makes a new one there
   (O(N), rare: the preconditioner refreshed where it drifted).
4. **Split**: the out-neighbours are the nodes that said, within ``ack_window`` rounds,
   that they heard i; i keeps 1/(|S_i| + 1) of every mass and adds the same share to its
   running sums towards each of them.

Every node starts from the same global start x_s with the same model (``config``), so the
copies begin in agreement. At a fixed point every copy is equal, the trackers complete the
model to the true totals, and S ∇Φ = 0 on the free coordinates: the constrained optimum,
reached geometrically with the constant step (docs/dsspa.md).

**Stopping.** A node has converged when its own step and its disagreement with every
neighbour heard stay below ``tolerance`` (:func:`distance`) for ``patience`` rounds
(rounds without messages neither count nor reset), or once the round ``budget_rounds`` is
reached, whatever its state (noisy estimates keep the copies moving by their noise). Then
it proposes if :func:`planner.core.agreement.may_propose` lets it; the agreement commits.
The paper's weighted running average x̂_i(t) = Σ_{s=1}^{t−1} s x_i(s) / S(t) is kept
(``x_avg``) and reported, not used.

Driving a node (any runtime)::

    state = init_state(problem, node_id, config=config)
    state, msg = step(state, [], 0, problem=problem, config=config)   # round 0
    for t in 1, 2, ...:
        publish(msg)                          # msg.round == t − 1
        inbox = gather messages of round t − 1 from the others (timeout)
        state, msg = step(state, inbox, t, problem=problem, config=config)
        if state.agreement.committed: stop

Messages older than the newest already absorbed from the same sender, duplicates, and
messages from the future are ignored.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np

from planner.core import agreement as ag
from planner.core import validation
from planner.core.message import FISHER_SIZE, Message, Share
from planner.core.nodestate import (
    DsspaConfig,
    NodeState,
    init_state,
    node_target,
    target_estimate,
)
from planner.core.objectives import Problem
from planner.core.pushsum import descend, distance, distances, unwrap_shares
from planner.core.surrogate import LocalModel
from planner.core.terms import Terms, node_terms

__all__ = [
    "DsspaConfig",
    "Fused",
    "Message",
    "NodeState",
    "Share",
    "Terms",
    "advance",
    "distance",
    "distances",
    "fuse",
    "init_state",
    "node_target",
    "own_terms",
    "predicted_gain",
    "relinearise",
    "step",
    "target_estimate",
]


def own_terms(state: NodeState, v: np.ndarray, target: np.ndarray, *, problem: Problem) -> Terms:
    """The node's own terms at v with ``target``, F̂ = F₀ + D (v − x_a) + N r_F / y with
    the node's current residual w_i(v) in r_F."""
    n = problem.n_uavs
    v = np.asarray(v, float)
    if state.model is None:
        f_model = f_own = np.zeros(FISHER_SIZE)
    else:
        dv = state.model.offset(v)
        f_model, f_own = state.model.fisher(dv), state.model.own_fisher(dv)
    offset = f_model + n * (state.s - state.f_prev - f_own) / state.y
    return node_terms(
        problem,
        np.array([problem.owner_row[state.id]]),
        v[None],
        np.asarray(target, float)[None],
        offset[None],
        np.array([n / state.y]),
    )


# --- the step -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Fused:
    """Result of :func:`fuse`: the state after absorbing the inbox and v_i."""

    state: NodeState
    v: np.ndarray
    heard: tuple[int, ...]
    disagreement: float
    proposals: tuple[ag.Proposal, ...]


def fuse(state: NodeState, inbox: Iterable[Message], round: int, *, problem: Problem) -> Fused:
    """Phase 1 of :func:`step`: absorb the inbox (sorted by sender), return v_i."""
    latest: dict[int, Message] = {}
    for m in inbox:
        if m.sender == state.id or m.round >= round:
            continue
        prev = state.recv.get(m.sender)
        if prev is not None and m.round <= prev[1]:
            continue
        if m.sender not in latest or m.round > latest[m.sender].round:
            latest[m.sender] = m
    z, y = np.array(state.z, float), float(state.y)
    s, h = np.array(state.s, float), np.array(state.h, float)
    ref = z / y
    recv, acks = dict(state.recv), dict(state.last_ack)
    proposals = []
    for j in sorted(latest):
        m = latest[j]
        if state.id in m.heard:
            acks[j] = m.round
        share = m.shares.get(state.id)
        if share is not None:
            old = recv.get(j)
            o = old[0] if old is not None else Share(0.0 * z, 0.0, 0.0 * s, 0.0 * h)
            dy = share.y - o.y
            z += unwrap_shares(share.z - o.z, np.float64(dy), ref)
            y += dy
            s += share.f - o.f
            h += share.g - o.g
            recv[j] = (share, m.round)
        else:
            recv[j] = (recv[j][0], m.round) if j in recv else (Share(0.0 * z, 0.0), m.round)
        if m.best is not None:
            proposals.append(m.best)
    dis = distance(np.array([latest[j].x for j in sorted(latest)]), state.x) if latest else math.nan
    new = replace(state, z=z, y=y, s=s, h=h, recv=recv, last_ack=acks)
    return Fused(new, problem.project(z / y), tuple(sorted(latest)), dis, tuple(proposals))


def relinearise(fused: Fused, round: int, *, problem: Problem, config: DsspaConfig) -> Fused:
    """A new model at v_i in a refresh round if the copy has drifted more than
    ``config.refresh`` from the anchor of the node's model (else ``fused`` unchanged; also
    when the new model is not finite, :attr:`LocalModel.usable`)."""
    model = fused.state.model
    if (
        model is None
        or round % config.refresh_every
        or distance(fused.v, model.anchor) <= config.refresh
    ):
        return fused
    new = LocalModel.at(problem, fused.state.id, fused.v, scale=config.alpha0)
    if not new.usable:  # a degenerate point: keep descending with the model it has
        return fused
    state = replace(fused.state, model=new, refreshed=fused.state.refreshed + 1)
    return replace(fused, state=state)


def advance(
    fused: Fused, terms: Terms, round: int, *, problem: Problem, config: DsspaConfig
) -> tuple[NodeState, Message]:
    """Phase 2 of :func:`step`: track, descend, running average, convergence, agree, split.

    ``terms`` are the node's own terms at v_i with this round's target estimate (M = 1).
    """
    s = fused.state
    fisher, grad, move, g_hat, residuals = _track(s, fused.v, terms, problem=problem, config=config)
    z, ratio = descend(s.z, s.y, move, problem.constraints, config.trust)
    x = problem.project(ratio)
    step_len = distance(x, s.x) if s.round >= 0 else math.inf
    gain = predicted_gain(g_hat, s.z / s.y, ratio, problem.n_uavs * terms.cost[0])
    num, den = _running_average(s, ratio, round)
    stable, converged = _settle(s, (step_len, fused.disagreement, gain), round, config)
    spread = validation.spread(step_len, fused.disagreement, stable >= config.patience)
    agreement = _agree(fused, x, round, converged, spread, problem=problem, config=config)
    mass, sent, out = _split(s, (z, s.y, fisher, grad), round, config)
    new = replace(
        s,
        round=round,
        z=mass[0],
        y=mass[1],
        s=mass[2],
        h=mass[3],
        x=x,
        ratio=ratio,
        f_prev=residuals[0],
        g_prev=residuals[1],
        sent=sent,
        avg_num=num,
        avg_den=den,
        x_avg=problem.project(num / den),
        local_cost=float(terms.cost[0]),
        last_step=step_len,
        disagreement=fused.disagreement,
        stable=stable,
        converged=converged,
        heard_round=round if fused.heard else s.heard_round,
        agreement=agreement,
    )
    msg = Message(
        s.id,
        round,
        x,
        {j: sent[j] for j in out},
        fused.heard,
        converged,
        agreement.best,
        agreement.committed is not None,
    )
    return new, msg


def _running_average(s: NodeState, ratio: np.ndarray, round: int) -> tuple[np.ndarray, float]:
    """The paper's running average x̂(t+1) = Σ_{k=1}^{t} k x(k) / S(t+1) as (numerator,
    denominator); round r produces x(r + 1)."""
    k = round + 1
    if s.avg_num is None:
        return k * ratio, float(k)
    return s.avg_num + k * ratio, s.avg_den + k


def _track(
    s: NodeState, v: np.ndarray, terms: Terms, *, problem: Problem, config: DsspaConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Fisher tracker mass, gradient tracker mass, the ratio's step S ∇̂Φ, ∇̂Φ, (w_i, u_i))."""
    n = problem.n_uavs
    if s.model is None:
        w, u = terms.fisher[0], terms.grad[0]
        p = config.precond_array(problem.dim)
    else:
        dv = s.model.offset(v)
        w = terms.fisher[0] - s.model.own_fisher(dv)  # the residuals of the model
        u = terms.grad[0] - s.model.own_gradient(dv)
    fisher = s.s + (w - s.f_prev)  # Σ_i s_i = Σ_i w_i(t)
    grad = s.h + (u - s.g_prev)  # Σ_i h_i = Σ_i u_i(t)
    if s.model is None:
        return fisher, grad, config.alpha0 * p * grad / s.y, n * grad / s.y, (w, u)
    g_hat = s.model.gradient(dv) + n * grad / s.y  # ∇̂Φ at v
    return fisher, grad, s.model.step @ g_hat, g_hat, (w, u)


def predicted_gain(g_hat: np.ndarray, before: np.ndarray, after: np.ndarray, cost: float):
    """What the round's step predicts it gains, relative to the cost: ∇̂Φ · (before − after)
    / |Φ̂| (the step's first-order decrease; clipped radii do not count). Works on rows."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.sum(g_hat * (before - after), axis=-1) / np.abs(cost)


def _settle(
    s: NodeState, measures: tuple[float, float, float], round: int, config: DsspaConfig
) -> tuple[int, bool]:
    """(stable rounds, converged): the disagreement under the tolerance and either the own
    step under it or the gain the step predicts under ``ftol``, for ``patience`` rounds (a
    round without messages neither counts nor resets), or the budget reached."""
    step_len, dis, gain = measures
    stable = s.stable
    if not math.isnan(dis):
        ok = dis < config.tolerance and (step_len < config.tolerance or gain < config.ftol)
        stable = stable + 1 if ok else 0
    done = stable >= config.patience or round >= config.budget_rounds
    return stable, s.converged or done


def _agree(
    fused: Fused,
    x: np.ndarray,
    round: int,
    converged: bool,
    spread: float,
    *,
    problem: Problem,
    config: DsspaConfig,
) -> ag.AgreementState:
    """The agreement's round: propose (if converged, its turn, nothing heard), then update
    (the checks of :mod:`planner.core.validation`, the distance within ``spread``'s
    :func:`~planner.core.validation.near_tolerance`)."""
    s = fused.state
    own = None
    turn = ag.may_propose(s.id, round, leader=config.leader, budget=config.budget_rounds)
    fresh = s.agreement.proposal is None and s.agreement.best is None and not fused.proposals
    if converged and turn and fresh:
        plan = ag.quantise(x)
        if ag.plan_is_separated(
            problem.formation, problem.current_by_id, ag.dequantise(plan), config.min_separation_m
        ):
            own = ag.Proposal(s.id, plan)
    heard = round if fused.heard else s.heard_round
    near = validation.near_tolerance(
        problem,
        tolerance=config.tolerance,
        hold=config.hold_rounds,
        trust=config.trust,
        spread=spread,
    )
    return ag.update(
        s.agreement,
        list(fused.proposals),
        own,
        round,
        config.hold_rounds,
        converged=converged,
        leader=config.leader,
        isolated=round - heard > config.hold_rounds,
        check=lambda p: validation.check(problem, p, x, config.min_separation_m, converged, near),
    )


def _split(
    s: NodeState,
    masses: tuple[np.ndarray, float, np.ndarray, np.ndarray],
    round: int,
    config: DsspaConfig,
) -> tuple[tuple[np.ndarray, float, np.ndarray, np.ndarray], dict[int, Share], list[int]]:
    """Keep 1/(|S|+1) of every mass (z, y, s, h), add the same share to the running sums
    towards each acknowledged out-neighbour: (masses kept, running sums, out-neighbours)."""
    out = sorted(j for j, r in s.last_ack.items() if round - r <= config.ack_window)
    parts = len(out) + 1
    z, y, fisher, grad = masses
    share = Share(z / parts, y / parts, fisher / parts, grad / parts)
    sent = dict(s.sent)
    for j in out:
        prev = sent.get(j)
        sent[j] = (
            share
            if prev is None
            else Share(prev.z + share.z, prev.y + share.y, prev.f + share.f, prev.g + share.g)
        )
    assert share.g is not None
    return (share.z, share.y, share.f, share.g), sent, out


def step(
    state: NodeState,
    inbox: Iterable[Message],
    round: int,
    *,
    problem: Problem,
    config: DsspaConfig,
) -> tuple[NodeState, Message]:
    """One DSSPA round of one node: fuse, own terms, track, descend, split, agree.

    Args:
        state: the node's state after round ``round − 1`` (:func:`init_state` for round 0).
        inbox: messages heard this round (normally the others' round ``round − 1`` ones).
        round: t ≥ 0.
        problem: the planning problem (identical on every node).
        config: the shared DSSPA parameters.

    Returns:
        (new state, message to broadcast, stamped ``round``).
    """
    fused = fuse(state, inbox, round, problem=problem)
    fused = relinearise(fused, round, problem=problem, config=config)
    total = fused.state.target_sum + target_estimate(problem, config, state.id, round)
    fused = replace(fused, state=replace(fused.state, target_sum=total))
    terms = own_terms(fused.state, fused.v, total / (round + 1), problem=problem)
    return advance(fused, terms, round, problem=problem, config=config)

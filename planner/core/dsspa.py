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
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from planner.core import agreement as ag
from planner.core.message import FISHER_SIZE, Message, Share
from planner.core.objectives import Problem
from planner.core.pushsum import descend, distance, distances, unwrap_shares
from planner.core.surrogate import LocalModel, NetworkModel, node_model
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


@dataclass(frozen=True)
class DsspaConfig:
    """Parameters every node shares (derived from the scenario, identical on every node).

    Attributes:
        alpha0: scale of the step (``[dsspa].alpha0``; the step matrix already holds it).
        tolerance: convergence tolerance in the relative metric of :func:`distance`.
        ftol: a round whose step predicts a relative gain below ``ftol`` counts as settled
            even if the copy still moves (flat directions: the cost no longer changes).
        patience: rounds the tolerance must hold.
        estimate_sigma_m: standard deviation (m, per axis) of a node's target estimate.
        seed: seed of the target-estimate noise.
        ack_window: rounds an acknowledgement keeps a neighbour in the share set.
        hold_rounds: rounds a proposal other than the leader's must stay unchanged.
        min_separation_m: minimum distance between any two UAVs of a plan.
        precond: diagonal preconditioner P ``(n,)`` (empty: ones); used alone without a model.
        start: the common start x_s (empty: ``problem.x_init``).
        fisher0, fisher_jac, grad0, hessian, local_curvature, step: the network's model at
            x_s (:mod:`planner.core.surrogate`) flattened row-major: F₀ ``(6,)``, D
            ``(6, n)``, ∇Φ(x_s) ``(n,)``, H ``(n, n)``, Σ_i |K_i,kk| ``(n,)`` and the step
            matrix S ``(n, n)`` (empty: no model; the trackers carry the whole terms and the
            step is α0 P/N, plain Push-DIGing).
        trust: the largest relative move of a copy in one round.
        refresh, refresh_every: in rounds that are multiples of ``refresh_every`` a node
            whose copy has drifted more than ``refresh`` from its model's anchor makes a new
            model there (all nodes at the same rounds, so that their models stay alike).
        budget_rounds: the round from which every node counts as converged.
        leader: the node whose proposal is committed at once and who alone may propose
            up to ``budget_rounds`` (None: anyone, the hold rule for all).
        start_evaluations: what computing start, model and step cost every node, in
            evaluations of the global cost (N sensors each; reported, not used).
    """

    alpha0: float = 1.0
    tolerance: float = 1e-7
    ftol: float = 1e-11
    patience: int = 10
    estimate_sigma_m: float = 0.0
    seed: int = 0
    ack_window: int = 4
    hold_rounds: int = 40
    min_separation_m: float = 0.0
    precond: tuple[float, ...] = ()
    start: tuple[float, ...] = ()
    fisher0: tuple[float, ...] = ()
    fisher_jac: tuple[float, ...] = ()
    grad0: tuple[float, ...] = ()
    hessian: tuple[float, ...] = ()
    local_curvature: tuple[float, ...] = ()
    step: tuple[float, ...] = ()
    trust: float = 0.05
    refresh: float = 1e-4
    refresh_every: int = 1
    budget_rounds: int = 10**9
    leader: int | None = None
    start_evaluations: float = 0.0

    def precond_array(self, dim: int) -> np.ndarray:
        """P as an array (ones when ``precond`` is empty); cached, treat as read-only."""
        cached = self.__dict__.get("_precond_array")
        if cached is None or len(cached) != dim:
            cached = np.asarray(self.precond, float) if self.precond else np.ones(dim)
            object.__setattr__(self, "_precond_array", cached)
        return cached

    def network_model(self, dim: int) -> tuple[np.ndarray, NetworkModel, np.ndarray] | None:
        """(x_s, the network's model, S) as arrays, or None without a model; cached."""
        if not self.fisher0:
            return None
        cached = self.__dict__.get("_network_model")
        if cached is None:

            def arr(v: tuple[float, ...], *shape: int) -> np.ndarray:
                return np.asarray(v, float).reshape(shape)

            net = NetworkModel(
                arr(self.fisher0, FISHER_SIZE),
                arr(self.fisher_jac, FISHER_SIZE, dim),
                arr(self.grad0, dim),
                arr(self.hessian, dim, dim),
                arr(self.local_curvature, dim),
                0.0,
            )
            cached = (arr(self.start, dim), net, arr(self.step, dim, dim))
            object.__setattr__(self, "_network_model", cached)
        return cached


@dataclass(frozen=True)
class NodeState:
    """One node's DSSPA state (treat the arrays as read-only).

    Attributes:
        id: node (UAV) id.
        round: last round stepped (−1 before the first step).
        z, y: decision mass ``(n,)`` and weight.
        x: estimate Ω_X(z / y) after the last step (rotations wrapped).
        s, h: masses of the trackers of Σ_i w_i ``(6,)`` and Σ_i u_i ``(n,)``, the
            residuals of the model (:mod:`planner.core.surrogate`).
        f_prev, g_prev: the node's own residuals w_i, u_i of its last step.
        model: the model the node descends with (None: none, plain Push-DIGing).
        ratio: z / y after the last step (radii in the box, rotations not wrapped).
        sent: ``{j: Share}`` running sums sent to each out-neighbour so far.
        recv: ``{j: (Share, round)}`` last absorbed running sums from each in-neighbour.
        last_ack: ``{j: round}`` last round in which j said it heard this node.
        avg_num, avg_den: numerator Σ s·x(s) (unwrapped) and S(t) of the running average.
        x_avg: the weighted running average x̂ (rotations wrapped).
        local_cost: the node's cost share at v_i with this round's target estimate.
        last_step, disagreement: the convergence measures of the last round.
        stable: consecutive rounds with both under the tolerance.
        converged: ``stable ≥ patience`` or the budget was reached (sticky).
        refreshed: how many times the node made a new model.
        target_sum: the sum of the node's target estimates so far (ENU m); its terms use
            their mean (:func:`node_target`).
        agreement: the agreement state (:mod:`planner.core.agreement`).
    """

    id: int
    round: int
    z: np.ndarray
    y: float
    x: np.ndarray
    s: np.ndarray = field(default_factory=lambda: np.zeros(FISHER_SIZE))
    h: np.ndarray | None = None
    f_prev: np.ndarray = field(default_factory=lambda: np.zeros(FISHER_SIZE))
    g_prev: np.ndarray | None = None
    model: LocalModel | None = None
    ratio: np.ndarray | None = None
    sent: Mapping[int, Share] = field(default_factory=dict)
    recv: Mapping[int, tuple[Share, int]] = field(default_factory=dict)
    last_ack: Mapping[int, int] = field(default_factory=dict)
    avg_num: np.ndarray | None = None
    avg_den: float = 0.0
    x_avg: np.ndarray | None = None
    local_cost: float = math.nan
    last_step: float = math.inf
    disagreement: float = math.inf
    stable: int = 0
    converged: bool = False
    refreshed: int = 0
    target_sum: np.ndarray = field(default_factory=lambda: np.zeros(3))
    agreement: ag.AgreementState = field(default_factory=ag.AgreementState)

    def __post_init__(self) -> None:
        for name in ("h", "g_prev"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros_like(np.asarray(self.z, float)))


def target_estimate(problem: Problem, config: DsspaConfig, node_id: int, round: int) -> np.ndarray:
    """Node ``node_id``'s noisy target estimate for ``round`` (ENU m).

    T̂ = T + N(0, estimate_sigma_m² I), drawn from ``default_rng([seed, node_id, round])``.
    """
    t = problem.formation.target_enu_m
    if config.estimate_sigma_m <= 0.0:
        return t
    rng = np.random.default_rng([config.seed, node_id, round])
    return t + rng.normal(0.0, config.estimate_sigma_m, 3)


def node_target(state: NodeState) -> np.ndarray:
    """The target the node's terms use after its last step: the mean of its estimates of
    rounds 0 … ``state.round`` (T̄_i(t) = Σ_{s≤t} T̂_i(s) / (t + 1)); a node's knowledge of
    the target improves as its estimates accumulate, so the noise it feeds the trackers
    dies out instead of walking the copies."""
    return state.target_sum / max(1, state.round + 1)


def init_state(
    problem: Problem,
    node_id: int,
    x0: np.ndarray | None = None,
    *,
    config: DsspaConfig,
) -> NodeState:
    """Round −1 state of node ``node_id``: z = x0 (default ``config.start``, else
    ``problem.x_init``), y = 1, trackers at zero, and the config's model with the node's
    own linearisation (every node must then start at ``config.start``)."""
    cfg = config
    if x0 is None:
        x0 = np.array(cfg.start, float) if cfg.start else problem.x_init
    z = np.array(x0, float)
    state = NodeState(id=node_id, round=-1, z=z, y=1.0, x=problem.project(z))
    shared = cfg.network_model(problem.dim)
    if shared is None:
        return state
    anchor, net, step = shared
    rows = np.array([problem.owner_row[node_id]])
    own = node_model(problem, rows, anchor, net.fisher, net.fisher_jac)
    return replace(state, model=LocalModel(anchor, net, step, own))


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
    ``config.refresh`` from the anchor of the node's model (else ``fused`` unchanged)."""
    model = fused.state.model
    if (
        model is None
        or round % config.refresh_every
        or distance(fused.v, model.anchor) <= config.refresh
    ):
        return fused
    new = LocalModel.at(problem, fused.state.id, fused.v, scale=config.alpha0)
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
    # running average x̂(t+1) = Σ_{k=1}^{t} k x(k) / S(t+1); round r produces x(r + 1)
    k = round + 1
    num = k * ratio if s.avg_num is None else s.avg_num + k * ratio
    den = float(k) if s.avg_num is None else s.avg_den + k
    stable, converged = _settle(s, (step_len, fused.disagreement, gain), round, config)
    agreement = _agree(fused, x, round, converged, problem=problem, config=config)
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
    *,
    problem: Problem,
    config: DsspaConfig,
) -> ag.AgreementState:
    """The agreement's round: propose (if converged, its turn, nothing heard), then update."""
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
    return ag.update(
        s.agreement,
        list(fused.proposals),
        own,
        round,
        config.hold_rounds,
        converged=converged,
        leader=config.leader,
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

"""The DSSPA node step: one pure function shared by every runtime (simulation, node).

``step(state, inbox, round, problem=..., config=...) -> (state, message)`` takes a node's
state, the messages it heard this round and the round number, and returns its new state
and the message to broadcast. No I/O, clocks or global random state: the only randomness,
node i's noisy target estimate of round t, comes from ``np.random.default_rng([seed, i,
t])``, and the inbox is processed in sender order, so any runtime that delivers the same
messages reproduces the same plan.

The iteration (MODEL §6) is the projected stochastic subgradient method with consensus,
made unbiased on directed, lossy round graphs by *push-sum with running sums*
(Nedić & Olshevsky 2015, "Distributed optimization over time-varying directed graphs";
Hadjicostis, Domínguez-García & Vaidya 2016, "Robust distributed average consensus via
exchange of running sums"). Node i holds a mass z_i ∈ R^n and a weight y_i > 0; its
estimate is x_i = Ω_X(z_i / y_i). In round t:

1. **Fuse.** For each message from j (sorted by j) that carries a share for i:
   Δz = σ_{j→i} − ρ_{ij}, Δy likewise, z_i += Δz, y_i += Δy, ρ_{ij} = σ_{j→i}. σ_{j→i}
   is the running sum of everything j has ever sent to i, so a lost message's mass
   arrives with the next one that gets through. Rotations are fused on the circle: a
   received share whose angle Δz_φ/Δy is more than π from the own z_φ/y is unwrapped
   by 2π first. v_i = Ω_X(z_i / y_i).
2. **Step.** z_i −= α(t) P (∇f_i(v_i; T̂_i(t))), α(t) = α0 / sqrt(t + 1), P a fixed
   positive diagonal preconditioner (:func:`preconditioner`, the same on every node).
   The gradient enters the *mass*: Σ_i z_i moves by −α Σ_i P∇f_i, each node's gradient
   counted once however unbalanced the weights y are — the push-sum replacement for the
   paper's weight balancing, exact on directed graphs.
   x_i = Ω_X(z_i / y_i) (clip the radii, wrap the rotations). The mass itself is not
   clipped (lazy projection, as in push-sum dual averaging: Tsianos, Lawlor & Rabbat 2012).
3. **Split.** The out-neighbours S_i are the nodes whose messages said, within the last
   ``ack_window`` rounds, that they heard i (the ``heard`` field). i keeps z_i/(|S_i|+1)
   and adds the same share to σ_{i→j} for every j ∈ S_i. Mass is conserved except what
   is in flight to a node that never hears i again; a link down in one direction only is
   never acknowledged, so no mass leaks into it and the iteration stays unbiased.

The paper's weighted running average (eqs. 39–42), x̂_i(t) = Σ_{s=1}^{t−1} s x_i(s) / S(t),
S(t) = t(t − 1)/2, is kept in the state (``x_avg``) and reported. Convergence is judged
on the iterate x_i: own step and the disagreement with every neighbour heard this round,
both in the relative metric :func:`distance`, under ``tolerance`` for ``patience``
consecutive rounds (rounds in which nothing was heard neither count nor reset); a
radius held at a bound counts as settled only while the node's own step does not point
back inside (else a lazy copy that overshot a bound would look converged). The
mass ratio of a radius is held within [ρ_lo − b, ρ_hi + b] (``band``) so that it can come
back in a bounded number of rounds; that hold changes the mass only far outside X. The
running average lags the iterate by O((t₀/t)²) once the iterate has settled at round t₀,
which is why convergence and the plan use the iterate.

Driving a node (any runtime)::

    state = init_state(problem, node_id)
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
from planner.core import validation
from planner.core.message import Message, Share
from planner.core.objectives import Problem

__all__ = [
    "DsspaConfig",
    "Fused",
    "Message",
    "NodeState",
    "Share",
    "advance",
    "distance",
    "fuse",
    "init_state",
    "preconditioner",
    "step",
    "target_estimate",
]

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class DsspaConfig:
    """Parameters every node shares (derived from the scenario, identical on every node).

    Attributes:
        alpha0: α0 of the step α(t) = α0 / sqrt(t + 1) (dimensionless: see ``precond``).
        tolerance: convergence tolerance in the relative metric of :func:`distance`.
        patience: rounds the tolerance must hold.
        estimate_sigma_m: standard deviation (m, per axis) of a node's target estimate.
        seed: seed of the target-estimate noise.
        ack_window: rounds an acknowledgement keeps a neighbour in the share set.
        hold_rounds: rounds the best proposal must stay unchanged before committing.
        min_separation_m: minimum distance between any two UAVs of a plan.
        precond: diagonal preconditioner P ``(2(Q+1),)``.
        projection: ``"lazy"`` (default: the mass is never clipped, only the estimate,
            dual-averaging style) or ``"greedy"`` (the radii of the mass are clipped after
            each step, z_ρ = y Ω(z/y)_ρ). Greedy stalls where only some nodes have a
            gradient on a radius (``paper``: only a layer's own UAVs): the others' copies
            then approach the bound only by mixing, geometrically slowly.
        band: with ``lazy``, the mass ratio of a radius is held within
            [ρ_lo − b, ρ_hi + b], b = band·(ρ_hi − ρ_lo), so that it can come back.
    """

    alpha0: float = 1.0
    tolerance: float = 1e-7
    patience: int = 10
    estimate_sigma_m: float = 0.0
    seed: int = 0
    ack_window: int = 4
    hold_rounds: int = 40
    min_separation_m: float = 0.0
    precond: tuple[float, ...] = ()
    projection: str = "lazy"
    band: float = 10.0

    def precond_array(self, dim: int) -> np.ndarray:
        """P as an array (ones when ``precond`` is empty); cached, treat as read-only."""
        cached = self.__dict__.get("_precond_array")
        if cached is None or len(cached) != dim:
            cached = np.asarray(self.precond, float) if self.precond else np.ones(dim)
            object.__setattr__(self, "_precond_array", cached)
        return cached

    def alpha(self, round: int) -> float:
        """α(t) = α0 / sqrt(t + 1)."""
        return self.alpha0 / math.sqrt(round + 1.0)


@dataclass(frozen=True)
class NodeState:
    """One node's DSSPA state (treat the arrays as read-only).

    Attributes:
        id: node (UAV) id.
        round: last round stepped (−1 before the first step).
        z, y: push-sum mass ``(n,)`` and weight.
        x: estimate Ω_X(z / y) after the last step (rotations wrapped).
        ratio: z / y after the last step (radii not clipped, rotations not wrapped).
        sent: ``{j: Share}`` running sums sent to each out-neighbour so far.
        recv: ``{j: (Share, round)}`` last absorbed running sums from each in-neighbour.
        last_ack: ``{j: round}`` last round in which j said it heard this node.
        avg_num, avg_den: numerator Σ s·x(s) (unwrapped) and S(t) of the running average.
        x_avg: the weighted running average x̂ (rotations wrapped).
        local_cost: f_i at v_i with this round's target estimate.
        last_step, disagreement: the convergence measures of the last round.
        stable: consecutive rounds with both under the tolerance.
        converged: ``stable ≥ patience`` was reached (sticky).
        agreement: the agreement state (:mod:`planner.core.agreement`).
    """

    id: int
    round: int
    z: np.ndarray
    y: float
    x: np.ndarray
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
    agreement: ag.AgreementState = field(default_factory=ag.AgreementState)


# --- helpers ------------------------------------------------------------------------------


def distance(a: np.ndarray, b: np.ndarray) -> float:
    """Relative distance of two decision vectors: max_q max(|Δρ_q| / ρ_q, |wrap(Δφ_q)|).

    ρ_q is the larger of the two radii; an angle difference of ε rad moves a UAV by ερ,
    so both terms are relative displacements. ``a`` may be a stack ``(k, n)``: the
    largest distance of its rows to ``b``.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    ra, rb = a[..., 0::2], b[..., 0::2]
    d_rho = np.abs(ra - rb) / np.maximum(np.abs(ra), np.abs(rb))
    dphi = a[..., 1::2] - b[..., 1::2]
    d_phi = np.abs(dphi - _TWO_PI * np.round(dphi / _TWO_PI))
    return float(max(d_rho.max(initial=0.0), d_phi.max(initial=0.0)))


def preconditioner(
    problem: Problem, x0: np.ndarray | None = None, *, reach: float = 30.0
) -> np.ndarray:
    """The diagonal preconditioner P, a pure function of the problem (same on every node).

    Diagonal Newton, safeguarded: P_k = N / H_kk with H_kk = ∂²F/∂x_k² at x0 (default
    ``problem.x_init``, true target; central differences of the analytic gradient), so
    that with α0 = 1 the consensus' first step is a Newton step in each coordinate
    (push-sum moves the consensus by the *mean* of the N local steps). Where the
    curvature is small, negative or absent (a radius whose optimum is a bound, a
    direction with no gradient), P_k is capped at the metric step P̄_k = reach · κ / M_k,
    M = diag(1, ρ_0², 1, ρ_1², …) (a rotation dφ moves a UAV ρ dφ metres),
    κ = N l / sqrt(∇Fᵀ M⁻¹ ∇F): the first step then moves the formation by at most
    ``reach`` baselines l (if ∇F(x0) = 0, κ = N l² / F(x0)).
    """
    x0 = problem.x_init if x0 is None else np.asarray(x0, float)
    metric = np.ones(problem.dim)
    metric[1::2] = np.asarray(x0[0::2], float) ** 2
    g = problem.global_gradient(x0)
    norm = float(np.sqrt(np.sum(g * g / metric)))
    n, base = problem.n_uavs, problem.formation.baseline_m
    if norm > 0.0 and math.isfinite(norm):
        kappa = n * base / norm
    else:
        kappa = n * base**2 / max(abs(problem.global_cost(x0)), 1e-300)
    cap = reach * kappa / metric
    out = cap.copy()
    c = problem.constraints
    for k in range(problem.dim):
        h = 1e-4 * (1.0 if k % 2 else float(x0[k]))
        xp, xm = np.array(x0, float), np.array(x0, float)
        xp[k] += h
        xm[k] -= h
        if k % 2 == 0:
            xm[k] = max(xm[k], c.rho_lo[k // 2] * (1.0 + 1e-12))
        hkk = (problem.global_gradient(xp)[k] - problem.global_gradient(xm)[k]) / (xp[k] - xm[k])
        if hkk > 0.0 and math.isfinite(hkk):
            out[k] = min(cap[k], n / hkk)
    return out


def target_estimate(problem: Problem, config: DsspaConfig, node_id: int, round: int) -> np.ndarray:
    """Node ``node_id``'s noisy target estimate for ``round`` (ENU m).

    T̂ = T + N(0, estimate_sigma_m² I), drawn from ``default_rng([seed, node_id, round])``.
    """
    t = problem.formation.target_enu_m
    if config.estimate_sigma_m <= 0.0:
        return t
    rng = np.random.default_rng([config.seed, node_id, round])
    return t + rng.normal(0.0, config.estimate_sigma_m, 3)


def init_state(problem: Problem, node_id: int, x0: np.ndarray | None = None) -> NodeState:
    """Round −1 state of node ``node_id``: z = x0 (default ``problem.x_init``), y = 1."""
    x0 = np.array(problem.x_init if x0 is None else x0, float)
    return NodeState(id=node_id, round=-1, z=x0, y=1.0, x=problem.project(x0))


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
    z = np.array(state.z, float)
    y = float(state.y)
    ref = z / y
    recv = dict(state.recv)
    acks = dict(state.last_ack)
    dis = 0.0
    proposals = []
    for j in sorted(latest):
        m = latest[j]
        if state.id in m.heard:
            acks[j] = m.round
        share = m.shares.get(state.id)
        if share is not None:
            old = recv.get(j)
            oz = 0.0 if old is None else old[0].z
            oy = 0.0 if old is None else old[0].y
            dz = share.z - oz
            dy = share.y - oy
            if dy > 0.0:
                ang = dz[1::2] / dy
                off = ang - ref[1::2]
                bad = np.abs(off) > math.pi
                if np.any(bad):
                    fixed = ref[1::2] + np.remainder(off + math.pi, 2.0 * math.pi) - math.pi
                    ang = np.where(bad, fixed, ang)
                    dz[1::2] = ang * dy
            z += dz
            y += dy
            recv[j] = (share, m.round)
        else:
            recv[j] = (recv[j][0], m.round) if j in recv else (Share(0.0 * z, 0.0), m.round)
        if m.best is not None:
            proposals.append(m.best)
    if latest:
        dis = distance(np.array([latest[j].x for j in sorted(latest)]), state.x)
    v = problem.project(z / y)
    new = replace(state, z=z, y=y, recv=recv, last_ack=acks)
    return Fused(new, v, tuple(sorted(latest)), dis if latest else math.nan, tuple(proposals))


def advance(
    fused: Fused,
    gradient: np.ndarray,
    local_cost: float,
    round: int,
    *,
    problem: Problem,
    config: DsspaConfig,
) -> tuple[NodeState, Message]:
    """Phase 2 of :func:`step`: gradient step, running average, convergence, split, agree.

    ``gradient`` is ∇f_i(v_i) with this round's target estimate (``(n,)``).
    """
    s = fused.state
    p = config.precond_array(problem.dim)
    z = s.z - config.alpha(round) * p * np.asarray(gradient, float)
    y = s.y
    ratio = z / y
    c = problem.constraints
    band = 0.0 if config.projection == "greedy" else config.band * (c.rho_hi - c.rho_lo)
    held = np.minimum(np.maximum(ratio[0::2], c.rho_lo - band), c.rho_hi + band)
    if np.any(held != ratio[0::2]):
        z = np.array(z)
        z[0::2] = y * held
        ratio[0::2] = held
    w = problem.constraints.clip_radii(ratio)
    x = problem.project(w)
    step_len = distance(x, s.x) if s.round >= 0 else math.inf
    # a radius pinned at a bound by a copy whose own step points back inside is not settled
    move = config.alpha(round) * p[0::2] * np.asarray(gradient, float)[0::2] / y
    now = ratio[0::2]
    inward = np.where(now <= c.rho_lo, -move, np.where(now >= c.rho_hi, move, 0.0))
    pull = float(np.max(inward / c.rho_hi, initial=0.0))
    # running average x̂(t+1) = Σ_{k=1}^{t} k x(k) / S(t+1); round r produces x(r + 1)
    k = round + 1
    if s.avg_num is None:
        num, den = k * w, float(k)
    else:
        num, den = s.avg_num + k * w, s.avg_den + k
    x_avg = problem.project(num / den)
    # convergence
    stable = s.stable
    dis = fused.disagreement
    if not math.isnan(dis):
        ok = step_len < config.tolerance and dis < config.tolerance and pull < config.tolerance
        stable = stable + 1 if ok else 0
    converged = s.converged or stable >= config.patience
    # agreement
    own = None
    may_propose = s.agreement.proposal is None and s.agreement.best is None and not fused.proposals
    if converged and may_propose:  # (ag.update ignores ``own`` otherwise)
        plan = ag.quantise(x)
        if ag.plan_is_separated(
            problem.formation, problem.current_by_id, ag.dequantise(plan), config.min_separation_m
        ):
            own = ag.Proposal(s.id, plan)
    agreement = ag.update(
        s.agreement,
        list(fused.proposals),
        own,
        round,
        config.hold_rounds,
        converged=converged,
        check=lambda p: validation.check(problem, p, x, config.min_separation_m, converged),
    )
    # split the mass among the acknowledged out-neighbours and oneself
    out = sorted(j for j, r in s.last_ack.items() if round - r <= config.ack_window)
    parts = len(out) + 1
    share_z = z / parts
    share_y = y / parts
    sent = dict(s.sent)
    for j in out:
        prev = sent.get(j)
        sent[j] = (
            Share(share_z, share_y) if prev is None else Share(prev.z + share_z, prev.y + share_y)
        )
    new = replace(
        s,
        round=round,
        z=share_z,
        y=share_y,
        x=x,
        ratio=ratio,
        sent=sent,
        avg_num=num,
        avg_den=den,
        x_avg=x_avg,
        local_cost=float(local_cost),
        last_step=step_len,
        disagreement=dis,
        stable=stable,
        converged=converged,
        agreement=agreement,
    )
    msg = Message(
        sender=s.id,
        round=round,
        x=x,
        shares={j: sent[j] for j in out},
        heard=fused.heard,
        converged=converged,
        best=agreement.best,
        committed=agreement.committed is not None,
    )
    return new, msg


def step(
    state: NodeState,
    inbox: Iterable[Message],
    round: int,
    *,
    problem: Problem,
    config: DsspaConfig,
) -> tuple[NodeState, Message]:
    """One DSSPA round of one node: fuse, noisy subgradient step, project, split, agree.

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
    target = target_estimate(problem, config, state.id, round)
    cost, grad = problem.local_cost_and_gradient(state.id, fused.v, target)
    return advance(fused, grad, cost, round, problem=problem, config=config)

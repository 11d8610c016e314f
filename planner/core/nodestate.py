"""What a DSSPA node shares with the others and what it holds: config, state, first state.

:class:`DsspaConfig` is identical on every node (:func:`planner.assemble.make_config`);
:class:`NodeState` is one node's state between rounds (:mod:`planner.core.dsspa` steps it);
:func:`init_state` is round −1's; :func:`target_estimate` the round's noisy target
estimate and :func:`node_target` the mean of them the node's terms use.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from planner.core import agreement as ag
from planner.core.message import FISHER_SIZE, Share
from planner.core.objectives import Problem
from planner.core.surrogate import LocalModel, NetworkModel, node_model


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
        heard_round: the last round in which the node absorbed a message (−1: none yet).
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
    heard_round: int = -1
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

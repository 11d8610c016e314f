"""The parts of :class:`planner.runtime.fleet.Fleet`: links, models and the agreement as arrays.

- :class:`Links`: the directed base links j → i (sorted by receiver, then sender) with the
  running sums each sender has sent and each receiver has absorbed, the
  acknowledgements, and which links deliver in a round (the schedule's rule, the one the
  per-node simulation and the onboard node follow, :mod:`planner.runtime.rounds`).
- :class:`Models`: the models the nodes descend with (:mod:`planner.core.surrogate`),
  shared by groups of nodes (one group until a node re-linearises).
- :class:`Agreement`: every node's view of the agreement (:mod:`planner.core.agreement`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from planner.core import agreement as ag
from planner.core import dsspa, graphs
from planner.core.objectives import Problem
from planner.core.pushsum import distances
from planner.core.surrogate import LocalModel, NodeModel, node_model

if TYPE_CHECKING:
    from planner.runtime.fleet import Fleet

_NEVER = -(10**9)


class Links:
    """The directed base links and their running sums (see the module doc)."""

    def __init__(self, ids: Sequence[int], schedule: graphs.Schedule, n: int) -> None:
        index = {v: k for k, v in enumerate(ids)}
        pairs = sorted((index[r], index[s]) for a, b in schedule.edges for s, r in ((a, b), (b, a)))
        self.ids, self.schedule = tuple(ids), schedule
        self.rcv = np.array([r for r, _ in pairs], dtype=int)
        self.snd = np.array([s for _, s in pairs], dtype=int)
        where = {(s, r): e for e, (r, s) in enumerate(pairs)}
        self.rev = np.array([where[(r, s)] for r, s in pairs], dtype=int)
        e = len(pairs)
        self.s_z, self.s_y = np.zeros((e, n)), np.zeros(e)
        self.s_f, self.s_g = np.zeros((e, 6)), np.zeros((e, n))
        self.r_z, self.r_y = np.zeros((e, n)), np.zeros(e)
        self.r_f, self.r_g = np.zeros((e, 6)), np.zeros((e, n))
        self.in_msg = np.zeros(e, bool)  # the sender's last message carried a share
        self.heard_last = np.zeros(e, bool)  # the receiver absorbed the sender's last one
        self.last_ack = np.full(e, _NEVER)  # at the sender: when the receiver said it heard
        m = schedule.model
        self.lossless = m.p_drop <= 0.0 and not m.outages and not m.p_drop_directed
        self.stepped_before = np.zeros(len(ids), bool)

    def deliveries(self, t: int, alive: np.ndarray) -> np.ndarray:
        """Links whose sender's round t − 1 message reaches a receiver stepping in round t."""
        if t == 0:
            return np.zeros(len(self.rcv), bool)
        got = self.stepped_before[self.snd] & alive[self.rcv]
        if not self.lossless:
            d = self.schedule.delivers
            ids, snd, rcv = self.ids, self.snd, self.rcv
            got &= np.array([d(ids[s], ids[r], t - 1) for s, r in zip(snd, rcv, strict=True)], bool)
        return got

    def acknowledge(self, got: np.ndarray, t: int) -> None:
        """A delivered message of j that says it heard i acknowledges i → j."""
        back = self.rev[got & self.heard_last[self.rev]]
        self.last_ack[back] = t - 1

    def absorb(self, e: np.ndarray) -> None:
        self.r_z[e], self.r_y[e] = self.s_z[e], self.s_y[e]
        self.r_f[e], self.r_g[e] = self.s_f[e], self.s_g[e]

    def split(
        self,
        t: int,
        a: np.ndarray,
        masses: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        window: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Keep 1/(|S|+1) of every mass of the stepping nodes ``a``; add the same share to
        the running sums of their acknowledged out-links. Returns the masses kept."""
        pos = np.full(len(self.ids), -1)
        pos[a] = np.arange(len(a))
        mine = pos[self.snd] >= 0
        out = mine & (t - self.last_ack <= window)
        parts = 1.0 + np.bincount(pos[self.snd[out]], minlength=len(a))
        z, y, f, g = (m / (parts if m.ndim == 1 else parts[:, None]) for m in masses)
        e = np.flatnonzero(out)
        k = pos[self.snd[e]]
        self.s_z[e] += z[k]
        self.s_y[e] += y[k]
        self.s_f[e] += f[k]
        self.s_g[e] += g[k]
        self.in_msg[mine] = out[mine]
        return z, y, f, g

    def remember(self, got: np.ndarray, alive: np.ndarray) -> None:
        """What this round's messages say: who heard whom, who stepped."""
        self.heard_last = got & alive[self.rcv]
        self.stepped_before = alive.copy()


@dataclass
class Models:
    """The nodes' models: ``groups`` of (anchor, network totals, S) and each node's group
    and own linearisation (None without a model: plain Push-DIGing, step α0 P/N)."""

    group: np.ndarray
    groups: list[tuple[np.ndarray, object, np.ndarray]]
    own: NodeModel | None
    cold_step: np.ndarray | None
    problem: Problem
    rows: np.ndarray

    @staticmethod
    def of(problem: Problem, config: dsspa.DsspaConfig, rows: np.ndarray) -> Models:
        shared = config.network_model(problem.dim)
        group = np.zeros(len(rows), dtype=int)
        if shared is None:
            step = config.alpha0 * config.precond_array(problem.dim) / problem.n_uavs
            return Models(group, [], None, step, problem, rows)
        anchor, net, s = shared
        own = node_model(problem, rows, anchor, net.fisher, net.fisher_jac)
        return Models(group, [(anchor, net, s)], own, None, problem, rows)

    def _each(self, dv: np.ndarray, fn) -> np.ndarray:
        out = None
        for g in np.unique(self.group):
            sel = self.group == g
            part = fn(self.groups[g], dv[sel])
            if out is None:
                out = np.zeros((len(dv), *part.shape[1:]))
            out[sel] = part
        return out if out is not None else np.zeros((len(dv), 0))

    def offset(self, v: np.ndarray) -> np.ndarray:
        if self.own is None:
            return np.zeros_like(v)
        anchors = np.array([self.groups[g][0] for g in range(len(self.groups))])[self.group]
        d = v - anchors
        d[:, 1::2] = d[:, 1::2] - 2.0 * np.pi * np.rint(d[:, 1::2] / (2.0 * np.pi))
        return d

    def fisher(self, dv: np.ndarray) -> np.ndarray:
        if self.own is None:
            return np.zeros((len(dv), 6))
        return self._each(dv, lambda m, d: m[1].fisher + d @ m[1].fisher_jac.T)

    def gradient(self, dv: np.ndarray) -> np.ndarray:
        if self.own is None:
            return np.zeros_like(dv)
        return self._each(dv, lambda m, d: m[1].gradient + d @ m[1].hessian.T)

    def own_fisher(self, dv: np.ndarray) -> np.ndarray:
        if self.own is None:
            return np.zeros((len(dv), 6))
        q, m = self.own.layer, np.arange(len(dv))
        pair = np.stack([dv[m, 2 * q], dv[m, 2 * q + 1]], axis=1)
        return self.own.fisher + np.einsum("mfa,ma->mf", self.own.fisher_jac, pair)

    def own_gradient(self, dv: np.ndarray) -> np.ndarray:
        if self.own is None:
            return np.zeros_like(dv)
        q, m = self.own.layer, np.arange(len(dv))
        out = np.array(self.own.grad)
        k = np.einsum("man,mn->ma", self.own.grad_jac, dv)
        out[m, 2 * q] += k[:, 0]
        out[m, 2 * q + 1] += k[:, 1]
        return out

    def apply_step(self, g_hat: np.ndarray, a: np.ndarray) -> np.ndarray:
        """S g for the stepping nodes ``a`` (rows of ``g_hat``)."""
        if self.own is None:
            assert self.cold_step is not None
            return self.cold_step * g_hat
        out = np.empty_like(g_hat)
        groups = self.group[a]
        for g in np.unique(groups):
            sel = groups == g
            out[sel] = g_hat[sel] @ self.groups[g][2].T
        return out

    def relinearise(
        self, t: int, v: np.ndarray, alive: np.ndarray, config: dsspa.DsspaConfig
    ) -> None:
        """New models (one each) for the nodes that drifted too far, in a refresh round."""
        if self.own is None or t % config.refresh_every:
            return
        anchors = np.array([g[0] for g in self.groups])[self.group]
        for k in np.flatnonzero(alive & (distances(v, anchors) > config.refresh)):
            uid = _uid(self.problem, int(self.rows[k]))
            new = LocalModel.at(self.problem, uid, v[k], scale=config.alpha0)
            if not new.usable:  # as dsspa.relinearise: keep the model it has
                continue
            self.groups.append((new.anchor, new.network, new.step))
            self.group[k] = len(self.groups) - 1
            own = self.own
            for name in ("fisher", "fisher_jac", "grad", "grad_jac", "own_curvature"):
                getattr(own, name)[k] = getattr(new.own, name)[0]


def _uid(problem: Problem, row: int) -> int:
    return next(uid for uid, r in problem.owner_row.items() if r == row)


@dataclass
class Agreement:
    """Every node's view of the agreement as arrays (proposer ids; ``plans`` by proposer)."""

    proposal: np.ndarray
    best: np.ndarray
    best_since: np.ndarray
    committed: np.ndarray
    commit_round: np.ndarray
    conflict: np.ndarray
    msg_best: np.ndarray
    plans: dict[int, ag.Proposal] = field(default_factory=dict)
    separated: dict[tuple[int, ...], bool] = field(default_factory=dict)

    def state_of(self, k: int, uid: int) -> ag.AgreementState:
        """Node k's (id ``uid``) view as an :class:`~planner.core.agreement.AgreementState`."""
        p = self.plans.get
        return ag.AgreementState(
            proposal=self.plans[uid] if self.proposal[k] else None,
            best=p(int(self.best[k])),
            best_since=int(self.best_since[k]),
            committed=p(int(self.committed[k])),
            commit_round=int(self.commit_round[k]),
            conflict=bool(self.conflict[k]),
        )


class agreement_round:  # noqa: N801 - a namespace of two functions
    """The agreement's round over all stepping nodes (:func:`planner.core.agreement.update`)."""

    @staticmethod
    def init(n: int) -> Agreement:
        none = np.full(n, -1)
        return Agreement(
            np.zeros(n, bool),
            none.copy(),
            none.copy(),
            none.copy(),
            none.copy(),
            np.zeros(n, bool),
            none.copy(),
        )

    @staticmethod
    def step(fleet: Fleet, t: int, a: np.ndarray, heard: np.ndarray) -> None:
        cfg, st = fleet.config, fleet.agreement
        ids = np.asarray(fleet.ids)
        big = np.iinfo(np.int64).max
        conv = fleet.converged[a]
        if cfg.leader is None:
            turn = np.ones(len(a), bool)
        else:
            turn = (ids[a] == cfg.leader) == (t <= cfg.budget_rounds)
        fresh = ~st.proposal[a] & (st.best[a] < 0) & (heard[a] == big)
        own = np.full(len(a), big)
        for j in np.flatnonzero(conv & turn & fresh):
            k = int(a[j])
            plan = ag.quantise(fleet.x[k])
            if plan not in st.separated:
                st.separated[plan] = ag.plan_is_separated(
                    fleet.problem.formation,
                    fleet.problem.current_by_id,
                    ag.dequantise(plan),
                    cfg.min_separation_m,
                )
            if st.separated[plan]:
                st.plans[int(ids[k])] = ag.Proposal(int(ids[k]), plan)
                st.proposal[k] = True
                own[j] = ids[k]
        old = np.where(st.best[a] >= 0, st.best[a], big)
        new = np.minimum(np.minimum(old, own), heard[a])
        new = np.where(new == big, -1, new)
        st.best_since[a] = np.where(new != st.best[a], t, st.best_since[a])
        st.best[a] = new
        waited = t - st.best_since[a]
        hold = cfg.hold_rounds
        leader = -2 if cfg.leader is None else cfg.leader
        now = (st.committed[a] < 0) & (new >= 0) & (t - fleet.heard_round[a] <= hold)
        now &= (((new == leader) | (waited >= hold)) & conv) | (waited >= 3 * hold)
        st.committed[a] = np.where(now, new, st.committed[a])
        st.commit_round[a] = np.where(now, t, st.commit_round[a])
        st.conflict[a] |= (st.committed[a] >= 0) & (new != st.committed[a])
        st.msg_best[a] = new

"""Every node of an in-process simulation as arrays: the DSSPA step of N nodes at once.

The same mathematics as :func:`planner.core.dsspa.step` node by node, laid out over the
nodes (rows) and the directed base links j → i (sorted by receiver, then sender), so a
round costs O(N + E) array work instead of N Python steps: the running sums sent and
absorbed per link, the acknowledgements, the trackers, the descent, the agreement. Used by
:func:`planner.runtime.simulate.simulate` from 64 nodes on; below that the per-node step
runs, which is what the onboard node runs (the tests compare the two). Last-bit rounding
may differ from the per-node step (the order of some sums).
"""

from __future__ import annotations

import math

import numpy as np

from planner.core import dsspa, graphs, pushsum, terms
from planner.core.message import Message, Share, StateMessage
from planner.core.objectives import Problem
from planner.runtime.fleetparts import Links, Models, agreement_round
from planner.runtime.rounds import body_size

NONE = -1
"""No proposal / no commit."""


class Fleet:
    """The state of every node of one simulation, as arrays (see the module doc).

    Args:
        problem, schedule, config: as :func:`planner.runtime.simulate.simulate`'s.
        x0_by_id: initial copy of each node (default: the config's start).
        count_bytes: measure the JSON size of every delivered message (materialises each
            sender's message: slow for large N).
    """

    def __init__(
        self,
        problem: Problem,
        schedule: graphs.Schedule,
        config: dsspa.DsspaConfig,
        x0_by_id: dict[int, np.ndarray] | None = None,
        *,
        count_bytes: bool = False,
    ) -> None:
        self.problem, self.schedule, self.config = problem, schedule, config
        self.ids = ids = schedule.nodes
        n_nodes, n = len(ids), problem.dim
        self.rows = terms.rows_of(problem, ids)
        x0 = np.array(config.start, float) if config.start else np.asarray(problem.x_init)
        z = np.tile(x0, (n_nodes, 1))
        if x0_by_id is not None:
            z = np.array([x0_by_id[i] for i in ids], float)
        self.z, self.y = z, np.ones(n_nodes)
        self.s, self.h = np.zeros((n_nodes, 6)), np.zeros((n_nodes, n))
        self.f_prev, self.g_prev = np.zeros((n_nodes, 6)), np.zeros((n_nodes, n))
        self.x = problem.project(z)
        self.ratio = z.copy()
        self.target_sum = np.zeros((n_nodes, 3))
        self.avg_num, self.avg_den = np.zeros((n_nodes, n)), np.zeros(n_nodes)
        self.local_cost = np.full(n_nodes, math.nan)
        self.last_step = np.full(n_nodes, math.inf)
        self.disagreement = np.full(n_nodes, math.inf)
        self.stable = np.zeros(n_nodes, dtype=int)
        self.converged = np.zeros(n_nodes, bool)
        self.stepped = np.full(n_nodes, -1)
        self.heard_round = np.full(n_nodes, -1)
        self.links = Links(ids, schedule, n)
        self.models = Models.of(problem, config, self.rows)
        self.agreement = agreement_round.init(n_nodes)
        self.delivered = 0
        self.nbytes = 0
        self.count_bytes = count_bytes

    # --- one round --------------------------------------------------------------------

    def step(self, t: int, alive: np.ndarray) -> np.ndarray:
        """Step every node with ``alive[k]`` through round t; their local costs ``(N,)``."""
        p, cfg, n_nodes = self.problem, self.config, self.problem.n_uavs
        got = self.links.deliveries(t, alive)
        self.delivered += int(got.sum())
        if self.count_bytes:
            senders, counts = np.unique(self.links.snd[got], return_counts=True)
            for k, c in zip(senders, counts, strict=True):
                body = StateMessage(self.message(int(k)), self.ids).to_body()
                self.nbytes += int(c) * body_size(body)
        heard, dis = self._fuse(t, got, alive)
        self.heard_round[np.unique(self.links.rcv[got])] = t
        v = p.project(self.z / self.y[:, None]) if len(self.z) else self.z
        self.models.relinearise(t, v, alive, cfg)
        dv = self.models.offset(v)
        self.target_sum[alive] += self._targets(t, alive)
        target = self.target_sum / (t + 1)
        f_model, f_own = self.models.fisher(dv), self.models.own_fisher(dv)
        offset = f_model + n_nodes * (self.s - self.f_prev - f_own) / self.y[:, None]
        a = np.flatnonzero(alive)
        tm = terms.node_terms(p, self.rows[a], v[a], target[a], offset[a], n_nodes / self.y[a])
        w = tm.fisher - f_own[a]
        u = tm.grad - self.models.own_gradient(dv)[a]
        s_new = self.s[a] + (w - self.f_prev[a])
        h_new = self.h[a] + (u - self.g_prev[a])
        g_hat = self.models.gradient(dv)[a] + n_nodes * h_new / self.y[a, None]
        move = self.models.apply_step(g_hat, a)
        before = self.z[a] / self.y[a, None]
        z_new, ratio = pushsum.descend(self.z[a], self.y[a], move, p.constraints, cfg.trust)
        x_new = p.project(ratio)
        first = self.stepped[a] < 0
        self.last_step[a] = np.where(first, math.inf, pushsum.distances(x_new, self.x[a]))
        gain = dsspa.predicted_gain(g_hat, before, ratio, n_nodes * tm.cost)
        self._settle(t, a, dis[a], gain)
        self.avg_num[a] += (t + 1) * ratio
        self.avg_den[a] += t + 1
        self.x[a], self.ratio[a] = x_new, ratio
        self.f_prev[a], self.g_prev[a] = w, u
        self.local_cost[:] = math.nan
        self.local_cost[a] = tm.cost
        self.stepped[a] = t
        agreement_round.step(self, t, a, heard)
        masses = self.links.split(t, a, (z_new, self.y[a], s_new, h_new), cfg.ack_window)
        self.z[a], self.y[a], self.s[a], self.h[a] = masses
        self.links.remember(got, alive)
        return self.local_cost.copy()

    def _fuse(self, t: int, got: np.ndarray, alive: np.ndarray):
        """Absorb the delivered shares: (best heard per node, disagreement per node)."""
        lk = self.links
        lk.acknowledge(got, t)
        ref = self.z / self.y[:, None]
        share = got & lk.in_msg
        e = np.flatnonzero(share)
        r = lk.rcv[e]
        dy = lk.s_y[e] - lk.r_y[e]
        dz = pushsum.unwrap_shares(lk.s_z[e] - lk.r_z[e], dy, ref[r])
        np.add.at(self.z, r, dz)
        np.add.at(self.y, r, dy)
        np.add.at(self.s, r, lk.s_f[e] - lk.r_f[e])
        np.add.at(self.h, r, lk.s_g[e] - lk.r_g[e])
        lk.absorb(e)
        d = np.flatnonzero(got)
        dis = np.full(len(self.ids), math.nan)
        if len(d):
            far = pushsum.distances(self.x[lk.snd[d]], self.x[lk.rcv[d]])
            dis[np.unique(lk.rcv[d])] = -math.inf
            np.maximum.at(dis, lk.rcv[d], far)
        heard = np.full(len(self.ids), np.iinfo(np.int64).max)
        best = self.agreement.msg_best[lk.snd[d]]
        known = best >= 0
        np.minimum.at(heard, lk.rcv[d][known], best[known])
        return heard, dis

    def _targets(self, t: int, alive: np.ndarray) -> np.ndarray:
        p, cfg = self.problem, self.config
        ids = [i for i, a in zip(self.ids, alive, strict=True) if a]
        if cfg.estimate_sigma_m <= 0.0:
            return np.tile(p.formation.target_enu_m, (len(ids), 1))
        return np.array([dsspa.target_estimate(p, cfg, i, t) for i in ids])

    def _settle(self, t: int, a: np.ndarray, dis: np.ndarray, gain: np.ndarray) -> None:
        cfg = self.config
        heard = ~np.isnan(dis)
        ok = (dis < cfg.tolerance) & ((self.last_step[a] < cfg.tolerance) | (gain < cfg.ftol))
        stable = np.where(heard, np.where(ok, self.stable[a] + 1, 0), self.stable[a])
        self.stable[a] = stable
        done = (stable >= cfg.patience) | (t >= cfg.budget_rounds)
        self.converged[a] |= done
        self.disagreement[a] = dis

    # --- views ------------------------------------------------------------------------

    def states(self) -> dict[int, dsspa.NodeState]:
        """Every node's state as a :class:`~planner.core.dsspa.NodeState` (no running sums)."""
        out = {}
        ag_ = self.agreement
        for k, i in enumerate(self.ids):
            out[i] = dsspa.NodeState(
                id=i,
                round=int(self.stepped[k]),
                z=self.z[k],
                y=float(self.y[k]),
                x=self.x[k],
                s=self.s[k],
                h=self.h[k],
                ratio=self.ratio[k],
                avg_num=self.avg_num[k],
                avg_den=float(self.avg_den[k]),
                x_avg=self.problem.project(self.avg_num[k] / max(self.avg_den[k], 1.0)),
                local_cost=float(self.local_cost[k]),
                last_step=float(self.last_step[k]),
                disagreement=float(self.disagreement[k]),
                stable=int(self.stable[k]),
                converged=bool(self.converged[k]),
                heard_round=int(self.heard_round[k]),
                target_sum=self.target_sum[k],
                agreement=ag_.state_of(k, i),
            )
        return out

    def message(self, k: int) -> Message:
        """Node k's last message (for its size)."""
        lk, ag_ = self.links, self.agreement
        shares = {}
        for e in np.flatnonzero((lk.snd == k) & lk.in_msg):
            shares[self.ids[int(lk.rcv[e])]] = Share(
                lk.s_z[e], float(lk.s_y[e]), lk.s_f[e], lk.s_g[e]
            )
        heard = tuple(self.ids[int(j)] for j in lk.snd[(lk.rcv == k) & lk.heard_last])
        best = ag_.plans.get(int(ag_.msg_best[k])) if ag_.msg_best[k] >= 0 else None
        return Message(
            self.ids[k],
            int(self.stepped[k]),
            self.x[k],
            shares,
            heard,
            bool(self.converged[k]),
            best,
            bool(ag_.committed[k] >= 0),
        )

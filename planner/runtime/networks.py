"""The N nodes of an in-process simulation: node by node, or all at once as arrays.

:class:`NodeByNode` runs :func:`planner.core.dsspa.step` for every node on the messages its
:class:`~planner.runtime.rounds.RoundBook` expects (what every onboard node runs);
:class:`Vectorised` wraps :class:`planner.runtime.fleet.Fleet`. Both step a round, show
the alive nodes' copies, and count the traffic.
"""

from __future__ import annotations

import math

import numpy as np

from planner.core import dsspa, graphs
from planner.core.message import StateMessage
from planner.core.objectives import Problem
from planner.runtime.fleet import Fleet
from planner.runtime.rounds import RoundBook, body_size


class NodeByNode:
    """Every node's state and round book, the messages in flight, and the traffic."""

    def __init__(
        self,
        problem: Problem,
        schedule: graphs.Schedule,
        config: dsspa.DsspaConfig,
        x0_by_id: dict[int, np.ndarray] | None,
        *,
        count_bytes: bool,
    ) -> None:
        self.problem, self.schedule, self.config = problem, schedule, config
        ids = self.ids = schedule.nodes
        self.states = {
            i: dsspa.init_state(
                problem, i, None if x0_by_id is None else x0_by_id[i], config=config
            )
            for i in ids
        }
        self.books = {i: RoundBook(i, schedule.neighbours(i), schedule) for i in ids}
        self.outbox: dict[int, dsspa.Message] = {}
        self.col = {i: k for k, i in enumerate(ids)}
        self.count_bytes = count_bytes
        self.delivered = self.nbytes = 0
        self._sizes: dict[tuple[int, int], int] = {}

    def inbox(self, i: int, t: int) -> list[dsspa.Message]:
        """Node i's round-t inbox: the messages its book expects (the schedule delivers)."""
        book, outbox = self.books[i], self.outbox
        for j in book.expected(t):
            m = outbox[j]
            book.file(m)
            self.delivered += 1
            if self.count_bytes:
                key = (j, m.round)
                if key not in self._sizes:
                    self._sizes[key] = body_size(StateMessage(m, self.ids).to_body())
                self.nbytes += self._sizes[key]
        return book.inbox(t)

    def step(self, t: int, alive: list[int]) -> np.ndarray:
        """Step every alive node through round t; return their local costs by column."""
        problem, config, states, col = self.problem, self.config, self.states, self.col
        new_out: dict[int, dsspa.Message] = {}
        loc = np.full(len(self.ids), math.nan)
        for i in alive:
            inbox = self.inbox(i, t)
            states[i], new_out[i] = dsspa.step(states[i], inbox, t, problem=problem, config=config)
            loc[col[i]] = states[i].local_cost
        self.outbox = new_out
        return loc

    def view(self, alive: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(copies, converged, committed, targets in use) of the alive nodes."""
        st = self.states
        xs = np.array([st[i].x for i in alive]).reshape(len(alive), self.problem.dim)
        conv = np.array([st[i].converged for i in alive], bool)
        comm = np.array([st[i].agreement.committed is not None for i in alive], bool)
        targets = np.array([dsspa.node_target(st[i]) for i in alive]).reshape(len(alive), 3)
        return xs, conv, comm, targets

    def final_states(self) -> dict[int, dsspa.NodeState]:
        return self.states


class Vectorised:
    """:class:`~planner.runtime.fleet.Fleet` behind the interface of :class:`NodeByNode`."""

    def __init__(
        self,
        problem: Problem,
        schedule: graphs.Schedule,
        config: dsspa.DsspaConfig,
        x0_by_id: dict[int, np.ndarray] | None,
        *,
        count_bytes: bool,
    ) -> None:
        self.fleet = Fleet(problem, schedule, config, x0_by_id, count_bytes=count_bytes)
        self.ids, self.schedule = schedule.nodes, schedule
        self.col = {i: k for k, i in enumerate(self.ids)}

    @property
    def delivered(self) -> int:
        return self.fleet.delivered

    @property
    def nbytes(self) -> int:
        return self.fleet.nbytes

    def _mask(self, alive: list[int]) -> np.ndarray:
        mask = np.zeros(len(self.ids), bool)
        mask[[self.col[i] for i in alive]] = True
        return mask

    def step(self, t: int, alive: list[int]) -> np.ndarray:
        return self.fleet.step(t, self._mask(alive))

    def view(self, alive: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        f = self.fleet
        k = self._mask(alive)
        t = f.target_sum[k] / np.maximum(1, f.stepped[k] + 1)[:, None]
        return f.x[k], f.converged[k], f.agreement.committed[k] >= 0, t

    def final_states(self) -> dict[int, dsspa.NodeState]:
        return self.fleet.states()

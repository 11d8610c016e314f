"""Exact minimum-cost assignment, the same answer as scipy's ``linear_sum_assignment``.

The algorithm is the one scipy runs (Crouse's shortest augmenting path, scipy's
``rectangular_lsap.cpp``), step for step: the same order of the columns still to scan,
the same rule between equal path costs (an unassigned column wins), the same
floating-point operations in the same order. So the rows and columns it returns are
scipy's, ties included, bit for bit (``tests/test_assignment.py`` holds it to that).

Why not call scipy: importing ``scipy.optimize`` costs a quarter of a second, and
``parallax check`` needs only this. The port also solves a stack of problems at once
(:func:`batch_assignment`), which the grid of a ring's rotations uses. Problems larger
than :data:`PORTED_CELLS` go to scipy itself (imported then), where the vectorised
loop would be slower.
"""

from __future__ import annotations

import numpy as np

PORTED_CELLS = 24 * 24
"""Cost matrices with more cells than this are handed to scipy: from about 24 × 24 the
vectorised port costs more than importing scipy (a grid of 720 rotations of a 19-UAV
layer: 47 ms against 6 ms, 0.25 s for the import)."""


def linear_sum_assignment(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of a minimum-cost assignment of the 2-D ``cost``, as scipy gives them."""
    c = np.asarray(cost, dtype=float)
    if c.ndim != 2:
        raise ValueError(f"expected a matrix (2-D array), got shape {c.shape}")
    rows, cols = batch_assignment(c[None])
    return rows[0], cols[0]


def batch_assignment(costs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols), each ``(G, min(n, m))``: the assignment of every ``(n, m)`` matrix of
    the stack ``costs`` ``(G, n, m)``."""
    c = np.asarray(costs, dtype=float)
    groups, nr, nc = c.shape
    if nr == 0 or nc == 0:
        empty = np.zeros((groups, 0), dtype=np.intp)
        return empty, empty.copy()
    if np.isnan(c).any() or (c == -np.inf).any():
        raise ValueError("matrix contains invalid numeric entries")
    if nr * nc > PORTED_CELLS:
        return _with_scipy(c)
    if nc < nr:  # a tall matrix is solved transposed, as scipy does
        col4row = _solve(np.ascontiguousarray(c.transpose(0, 2, 1)))
        order = np.argsort(col4row, axis=1, kind="stable")
        return np.take_along_axis(col4row, order, axis=1), order
    col4row = _solve(c)
    return np.broadcast_to(np.arange(nr), (groups, nr)).copy(), col4row


def _with_scipy(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from scipy.optimize import linear_sum_assignment as lsa

    pairs = [lsa(m) for m in c]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def _solve(cost: np.ndarray) -> np.ndarray:
    """col4row ``(G, nr)`` for ``cost`` ``(G, nr, nc)`` with nr ≤ nc."""
    groups, nr, nc = cost.shape
    state = _State(groups, nr, nc)
    for row in range(nr):
        sink, min_val = _augmenting_path(cost, state, row)
        state.update_duals(row, min_val)
        state.augment(row, sink)
    return state.col4row


class _State:
    """The duals, the partial matching and the last search of every problem of a stack."""

    def __init__(self, groups: int, nr: int, nc: int) -> None:
        self.u = np.zeros((groups, nr))
        self.v = np.zeros((groups, nc))
        self.path = np.full((groups, nc), -1, dtype=np.intp)
        self.col4row = np.full((groups, nr), -1, dtype=np.intp)
        self.row4col = np.full((groups, nc), -1, dtype=np.intp)
        self.spc = np.full((groups, nc), np.inf)  # shortest path costs of the last search
        self.sr = np.zeros((groups, nr), dtype=bool)
        self.sc = np.zeros((groups, nc), dtype=bool)

    def update_duals(self, row: int, min_val: np.ndarray) -> None:
        self.u[:, row] += min_val
        others = self.sr.copy()
        others[:, row] = False
        c4r = np.where(self.col4row >= 0, self.col4row, 0)
        delta = min_val[:, None] - np.take_along_axis(self.spc, c4r, axis=1)
        self.u = np.where(others, self.u + delta, self.u)
        self.v = np.where(self.sc, self.v - (min_val[:, None] - self.spc), self.v)

    def augment(self, row: int, sink: np.ndarray) -> None:
        j = sink.copy()
        active = np.ones(len(j), dtype=bool)
        while active.any():
            g = np.flatnonzero(active)
            i = self.path[g, j[g]]
            self.row4col[g, j[g]] = i
            previous = self.col4row[g, i]
            self.col4row[g, i] = j[g]
            j[g] = previous
            active[g[i == row]] = False


def _augmenting_path(cost: np.ndarray, s: _State, row: int) -> tuple[np.ndarray, np.ndarray]:
    """The shortest augmenting path from ``row`` in every problem: (sink, its cost)."""
    groups, _, nc = cost.shape
    # scanned in reverse order, so a constant matrix gives the identity (scipy #11602)
    remaining = np.broadcast_to(np.arange(nc - 1, -1, -1), (groups, nc)).copy()
    s.sr[:] = False
    s.sc[:] = False
    s.spc[:] = np.inf
    i = np.full(groups, row, dtype=np.intp)
    min_val = np.zeros(groups)
    sink = np.full(groups, -1, dtype=np.intp)
    for step in range(nc):
        g = np.flatnonzero(sink < 0)
        if not len(g):
            break
        left = nc - step
        ig, gc = i[g], g[:, None]
        s.sr[g, ig] = True
        rem = remaining[g, :left]
        r = min_val[g][:, None] + cost[gc, ig[:, None], rem] - s.u[g, ig][:, None] - s.v[gc, rem]
        spc = s.spc[gc, rem]
        better = r < spc
        s.path[gc, rem] = np.where(better, ig[:, None], s.path[gc, rem])
        spc = np.where(better, r, spc)
        s.spc[gc, rem] = spc
        lowest = spc.min(axis=1)
        if np.isinf(lowest).any():
            raise ValueError("cost matrix is infeasible")
        # scipy keeps the first column of least cost unless a later one is unassigned
        tie = spc == lowest[:, None]
        free_tie = tie & (s.row4col[gc, rem] == -1)
        last_free = left - 1 - np.argmax(free_tie[:, ::-1], axis=1)
        index = np.where(free_tie.any(axis=1), last_free, np.argmax(tie, axis=1))
        min_val[g] = lowest
        j = rem[np.arange(len(g)), index]
        owner = s.row4col[g, j]
        done = owner == -1
        sink[g[done]] = j[done]
        i[g[~done]] = owner[~done]
        s.sc[g, j] = True
        remaining[g, index] = remaining[g, left - 1]
    return sink, min_val

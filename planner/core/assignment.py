"""Exact minimum-cost assignment, the same answer as scipy's ``linear_sum_assignment``.

The algorithm is the one scipy runs (Crouse's shortest augmenting path, scipy's
``rectangular_lsap.cpp``), step for step: the same order of the columns still to scan,
the same rule between equal path costs (an unassigned column wins), the same
floating-point operations in the same order. So the rows and columns it returns are
scipy's, ties included, bit for bit (``tests/test_assignment.py`` holds it to that).

Why not call scipy: importing ``scipy.optimize`` costs a quarter of a second, and
``parallax check`` needs only this. The port also solves a stack of problems at once
(:func:`batch_assignment`), which the grid of a ring's rotations uses. It is several
times slower than scipy's C++ per problem, so a process hands its problems to scipy
(imported then) once the port has done :data:`PORT_BUDGET_CELLS` of work, and at once a
matrix larger than :data:`PORTED_CELLS`: a check or a small plan never imports scipy,
a large plan pays the import once. Either way the answers are the same.
"""

from __future__ import annotations

import numpy as np

PORTED_CELLS = 24 * 24
"""Cost matrices with more cells than this are handed to scipy (a grid of 720 rotations
of a 19-UAV layer: 47 ms in the port, 6 ms in scipy)."""

PORT_BUDGET_CELLS = 400_000
"""Cells (matrices × rows × columns) the port solves in a process before scipy takes
over: about 60 ms of work, a fraction of scipy's import (a shipped scenario's check
needs 120 000)."""

_ported_cells = 0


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
    if nr * nc > PORTED_CELLS or not _take_budget(c.size):
        return _with_scipy(c)
    if nc < nr:  # a tall matrix is solved transposed, as scipy does
        t = np.ascontiguousarray(c.transpose(0, 2, 1))
        col4row = _solve(t) if groups > 1 else np.array([_solve_one(t[0].tolist())], dtype=np.intp)
        order = np.argsort(col4row, axis=1, kind="stable")
        return np.take_along_axis(col4row, order, axis=1), order
    col4row = _solve(c) if groups > 1 else np.array([_solve_one(c[0].tolist())], dtype=np.intp)
    return np.broadcast_to(np.arange(nr), (groups, nr)).copy(), col4row


def _take_budget(cells: int) -> bool:
    """Whether the port may solve ``cells`` more (and count them) or scipy takes over."""
    global _ported_cells  # noqa: PLW0603 (which solver answers changes no answer)
    if _ported_cells + cells > PORT_BUDGET_CELLS:
        return False
    _ported_cells += cells
    return True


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


def _solve_one(cost: list[list[float]]) -> list[int]:
    """col4row of one problem (nr ≤ nc), in Python floats: the same steps as
    :func:`_solve`, without numpy's cost per call on a small matrix."""
    nr, nc = len(cost), len(cost[0])
    inf = float("inf")
    u, v = [0.0] * nr, [0.0] * nc
    path, col4row, row4col = [-1] * nc, [-1] * nr, [-1] * nc
    for row in range(nr):
        spc, sr, sc = [inf] * nc, [False] * nr, [False] * nc
        remaining = list(range(nc - 1, -1, -1))
        i, min_val, sink = row, 0.0, -1
        while sink == -1:
            index, lowest = -1, inf
            sr[i] = True
            crow, ui = cost[i], u[i]
            for it in range(len(remaining)):
                j = remaining[it]
                r = min_val + crow[j] - ui - v[j]
                if r < spc[j]:
                    path[j] = i
                    spc[j] = r
                if spc[j] < lowest or (spc[j] == lowest and row4col[j] == -1):
                    lowest = spc[j]
                    index = it
            min_val = lowest
            if min_val == inf:
                raise ValueError("cost matrix is infeasible")
            j = remaining[index]
            if row4col[j] == -1:
                sink = j
            else:
                i = row4col[j]
            sc[j] = True
            remaining[index] = remaining[-1]
            remaining.pop()
        u[row] += min_val
        for k in range(nr):
            if sr[k] and k != row:
                u[k] += min_val - spc[col4row[k]]
        for k in range(nc):
            if sc[k]:
                v[k] -= min_val - spc[k]
        j = sink
        while True:
            i = path[j]
            row4col[j] = i
            col4row[i], j = j, col4row[i]
            if i == row:
                break
    return col4row

"""Communication graphs: the scenario's base graph and its variation round by round.

The base graph (``[comm].edges``, undirected) says who can hear whom at all (radio range,
the mesh's links). Round t's directed graph is the base graph's directed edges s → r that
the link model delivers for the message that s stamps with round t:

- independent drops: each direction of each link, each round, is down with probability
  p (``[comm].drop_probability``), decided by the mesh's pure function
  :func:`planner.core.linkmodel.link_up` ``(seed, p, sender, receiver, round)``, so the
  in-process simulation and a node on the Zenoh mesh see the same graphs;
- scheduled outages (``[[comm.outages]]``): a link down for rounds
  ``from_round ≤ t < to_round``, both directions, or only ``link[0] → link[1]`` with
  ``directed = true``;
- node failures (``[[comm.failures]]``): the node is silent and deaf from its round on.

Assumption 1 (joint connectivity): for every block of W = ``[comm].window`` consecutive
rounds, the union of the round graphs restricted to the nodes alive at the end of the
block is strongly connected. :func:`check_joint_connectivity` verifies it over a horizon
and raises :class:`~planner.errors.ScenarioError` naming the first bad block and the
nodes that cannot be reached. It also checks what DSSPA's acknowledged push-sum needs on
top (:mod:`planner.core.dsspa`): in every block the links that delivered in *both* directions
connect the survivors (a link that only ever works one way is never used for mass).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from planner.core.linkmodel import SeededLinkModel
from planner.errors import ScenarioError


@dataclass(frozen=True)
class Schedule:
    """The time-varying graph of a mission (pure, deterministic).

    Attributes:
        nodes: node ids, sorted.
        edges: undirected base edges ``(a, b)``, a < b.
        model: the mesh's link model (drops, outages, kills).
        window: W of Assumption 1.
    """

    nodes: tuple[int, ...]
    edges: frozenset[tuple[int, int]]
    model: SeededLinkModel
    window: int = 10
    _out: dict[int, tuple[int, ...]] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        out: dict[int, list[int]] = {i: [] for i in self.nodes}
        for a, b in sorted(self.edges):
            out[a].append(b)
            out[b].append(a)
        self._out.update({i: tuple(sorted(v)) for i, v in out.items()})

    def neighbours(self, node: int) -> tuple[int, ...]:
        """Base-graph neighbours of ``node``."""
        return self._out[node]

    def alive(self, node: int, round: int) -> bool:
        return self.model.alive(node, round)

    def delivers(self, sender: int, receiver: int, round: int) -> bool:
        """True if ``sender``'s message stamped ``round`` reaches ``receiver``."""
        a, b = min(sender, receiver), max(sender, receiver)
        return (a, b) in self.edges and self.model.accepts(sender, receiver, round)

    def round_graph(self, round: int) -> frozenset[tuple[int, int]]:
        """Directed edges ``(sender, receiver)`` that deliver the messages of ``round``."""
        return frozenset(
            (s, r) for s in self.nodes for r in self._out[s] if self.model.accepts(s, r, round)
        )

    def receivers(self, sender: int, round: int) -> tuple[int, ...]:
        """Nodes that hear ``sender``'s message of ``round``, sorted."""
        return tuple(r for r in self._out[sender] if self.model.accepts(sender, r, round))


# --- graph properties ---------------------------------------------------------------------


def _reach(nodes: set[int], edges: Iterable[tuple[int, int]], start: int) -> set[int]:
    adj: dict[int, list[int]] = {i: [] for i in nodes}
    for s, r in edges:
        if s in adj and r in adj:
            adj[s].append(r)
    seen = {start}
    stack = [start]
    while stack:
        for r in adj[stack.pop()]:
            if r not in seen:
                seen.add(r)
                stack.append(r)
    return seen


def strongly_connected(nodes: Iterable[int], edges: Iterable[tuple[int, int]]) -> bool:
    """True if the directed graph on ``nodes`` is strongly connected."""
    ns = set(nodes)
    if len(ns) <= 1:
        return True
    es = list(edges)
    start = min(ns)
    fwd = _reach(ns, es, start)
    back = _reach(ns, [(r, s) for s, r in es], start)
    return fwd == ns and back == ns


def unreachable(nodes: Iterable[int], edges: Iterable[tuple[int, int]]) -> list[int]:
    """Nodes not reachable both ways from the smallest node (empty if strongly connected)."""
    ns = set(nodes)
    if len(ns) <= 1:
        return []
    es = list(edges)
    start = min(ns)
    both = _reach(ns, es, start) & _reach(ns, [(r, s) for s, r in es], start)
    return sorted(ns - both)


def diameter(nodes: Iterable[int], edges: Iterable[tuple[int, int]]) -> int:
    """Hop diameter of the undirected graph on ``nodes``; raises if disconnected.

    Exact, by iFUB (Crescenzi et al. 2013, "On computing the diameter of real-world
    undirected graphs"): breadth-first search (scipy's compiled one) from a central node u
    found by a double sweep, then from the nodes at each distance i from u, farthest first;
    nodes closer than i have eccentricity ≤ 2(i − 1), so once a found eccentricity exceeds
    that the diameter is known. A few searches instead of N on the shipped graphs.
    """
    ns = sorted(set(nodes))
    n = len(ns)
    if n <= 1:
        return 0
    index = {v: k for k, v in enumerate(ns)}
    pairs = [(index[a], index[b]) for a, b in edges if a in index and b in index and a != b]
    rows = np.array([a for a, _ in pairs] + [b for _, b in pairs], dtype=int)
    cols = np.array([b for _, b in pairs] + [a for a, _ in pairs], dtype=int)
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))

    def far(sources: list[int]) -> np.ndarray:
        return np.atleast_2d(shortest_path(graph, unweighted=True, indices=sources))

    first = far([0])[0]
    if not np.all(np.isfinite(first)):
        raise ScenarioError("comm.edges", f"the base graph is not connected (from {ns[0]})")
    a = int(np.argmax(first))
    from_a = far([a])[0]
    b = int(np.argmax(from_a))
    from_b = far([b])[0]
    half = int(from_a[b]) // 2  # u: a node halfway between a and b
    u = int(np.flatnonzero((from_a == half) & (from_a + from_b == from_a[b]))[0])
    from_u = far([u])[0]
    lower = int(max(from_a.max(), from_u.max()))
    for level in range(int(from_u.max()), 0, -1):
        fringe = np.flatnonzero(from_u == level)
        for start in range(0, len(fringe), 256):
            lower = max(lower, int(far(list(fringe[start : start + 256])).max()))
        if lower > 2 * (level - 1):
            return lower
    return lower


def survivors(schedule: Schedule, round: int) -> tuple[int, ...]:
    """Nodes alive at ``round``."""
    return tuple(i for i in schedule.nodes if schedule.alive(i, round))


def check_joint_connectivity(schedule: Schedule, rounds: int) -> None:
    """Check Assumption 1 over rounds 0 .. ``rounds`` − 1, in blocks of ``schedule.window``.

    Raises :class:`ScenarioError` (field ``comm``) if the surviving base graph is not
    connected, or if in some block the union of the round graphs is not strongly
    connected among the nodes alive at the block's end.
    """
    last = survivors(schedule, max(rounds - 1, 0))
    bad = unreachable(last, [e for a, b in schedule.edges for e in ((a, b), (b, a))])
    if bad:
        raise ScenarioError(
            "comm.edges",
            f"the base graph among the surviving UAVs is not connected: {bad} cannot reach "
            f"UAV {min(last)} (Assumption 1 cannot hold)",
        )
    if hop_delay(schedule) == 1:
        # Nothing is ever dropped: every round graph is the base graph among the nodes
        # alive, so a block is strongly connected (both ways) iff the base graph among
        # its survivors is connected; those change only at the kills.
        undirected = [e for a, b in schedule.edges for e in ((a, b), (b, a))]
        for when in sorted({r for r in schedule.model.kills.values() if 0 <= r < rounds}):
            alive = survivors(schedule, when)
            bad = unreachable(alive, undirected)
            if bad:
                raise ScenarioError(
                    "comm",
                    f"Assumption 1 fails from round {when}: the base graph among the UAVs "
                    f"still alive does not connect UAVs {bad} with UAV {min(alive)}",
                )
        return
    w = schedule.window
    for start in range(0, rounds, w):
        stop = min(start + w, rounds)
        alive = survivors(schedule, stop - 1)
        union: set[tuple[int, int]] = set()
        for t in range(start, stop):
            union |= schedule.round_graph(t)
        bad = unreachable(alive, union)
        if bad:
            raise ScenarioError(
                "comm",
                f"Assumption 1 fails: in rounds {start}..{stop - 1} (window {w}) the links "
                f"that deliver do not connect UAVs {bad} with UAV {min(alive)} both ways; "
                "add base edges, shorten outages, lower drop_probability or widen the window",
            )
        two_way = [(a, b) for a, b in union if (b, a) in union]
        bad = unreachable(alive, two_way)
        if bad:
            raise ScenarioError(
                "comm",
                f"in rounds {start}..{stop - 1} (window {w}) UAVs {bad} are joined to UAV "
                f"{min(alive)} only by links that deliver in one direction: DSSPA sends mass "
                "over a link only once the receiver has acknowledged it, so it needs links "
                "that work both ways at least once per window",
            )


def hop_delay(schedule: Schedule) -> int:
    """Rounds within which every base link delivers in each direction: 1 when nothing is
    ever dropped (no drop probability, no outages), else the window W."""
    m = schedule.model
    lossless = (
        m.p_drop <= 0.0 and not m.outages and not any(p > 0.0 for p in m.p_drop_directed.values())
    )
    return 1 if lossless else schedule.window


def propagation(schedule: Schedule, rounds: int) -> int:
    """D·h: D the hop diameter of the surviving base graph at ``rounds``, h =
    :func:`hop_delay`; a message flooded from any node reaches every node within D·h
    rounds."""
    alive = survivors(schedule, max(rounds - 1, 0))
    pieces = components(alive, schedule.edges)  # a cut graph: its largest piece's diameter
    return hop_delay(schedule) * max(1, *(diameter(p, schedule.edges) for p in pieces))


def components(nodes: Iterable[int], edges: Iterable[tuple[int, int]]) -> list[set[int]]:
    """The connected pieces of the undirected graph (nodes, edges)."""
    ns = set(nodes)
    adj: dict[int, set[int]] = {i: set() for i in ns}
    for a, b in edges:
        if a in ns and b in ns:
            adj[a].add(b)
            adj[b].add(a)
    out, seen = [], set()
    for start in sorted(ns):
        if start in seen:
            continue
        piece, stack = {start}, [start]
        while stack:
            for v in adj[stack.pop()] - piece:
                piece.add(v)
                stack.append(v)
        seen |= piece
        out.append(piece)
    return out


def commit_hold(schedule: Schedule, rounds: int, span: int | None = None) -> int:
    """The agreement's hold 2·D·h (:func:`propagation`, or ``span`` if given)."""
    return 2 * (propagation(schedule, rounds) if span is None else span)


BUDGET_SPANS = 20
"""The round budget in propagation times D·h (:func:`commit_budget`)."""


def commit_budget(schedule: Schedule, rounds: int, patience: int, span: int | None = None) -> int:
    """The round budget B from which every node counts as converged (:mod:`planner.core.dsspa`):
    ``BUDGET_SPANS`` · D · h + patience (:func:`propagation`, or ``span`` if given). Never
    later than rounds − 3·D·h − 3, so that the commit that follows B (within D·h rounds for
    the leader's proposal, 3·D·h for a fallback's) still falls inside the round limit."""
    span = propagation(schedule, rounds) if span is None else span
    return max(0, min(BUDGET_SPANS * span + patience, rounds - 3 * span - 3))


def cut_nodes(schedule: Schedule, last_round: int) -> tuple[int, ...]:
    """Survivors that the links of the last window (rounds ≤ ``last_round``) do not join to
    the smallest survivor both ways: the nodes a run that did not commit was cut from."""
    alive = survivors(schedule, last_round)
    if not alive:
        return ()
    union: set[tuple[int, int]] = set()
    for t in range(max(0, last_round - schedule.window + 1), last_round + 1):
        union |= schedule.round_graph(t)
    two_way = [(a, b) for a, b in union if (b, a) in union]
    return tuple(unreachable(alive, two_way))


def reconnecting_edges(
    nodes: Iterable[int], edges: Iterable[tuple[int, int]]
) -> set[tuple[int, int]]:
    """Edges that join the connected pieces of the undirected graph (nodes, edges).

    Consecutive pieces, ordered by their smallest id, are joined by the edge between their
    smallest ids (deterministic: every node computes the same). Empty if connected.
    """
    ns = sorted(set(nodes))
    parent = {i: i for i in ns}

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in edges:
        parent[find(a)] = find(b)
    pieces = sorted({min(j for j in ns if find(j) == find(i)) for i in ns})
    return {(pieces[k], pieces[k + 1]) for k in range(len(pieces) - 1)}

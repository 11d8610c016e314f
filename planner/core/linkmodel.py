"""The seeded link model: which messages a receiver pretends not to have heard.

The scenario's time-varying graph (:mod:`planner.core.graphs`) is this model over the
base graph; the node hands it to the mesh, which applies it to every validated message on
receipt (``links.mesh.linkmodel.LinkModel``), so the same node code runs in the field
(every message heard) and under test or in a scenario with drops, asymmetric drops,
outages and killed nodes, and the in-process simulation sees the same graphs.

The drop decision is a pure function of ``(seed, sender, receiver, round)``::

    u(seed, s, r, k) = int.from_bytes(SHA256(b"parallax-link-v1:%d:%d:%d:%d"
                                               % (seed, s, r, k))[:8], "big") / 2**64
    link_up(seed, p, s, r, k) = u(seed, s, r, k) >= p

``u`` is uniform on [0, 1) and independent across ``(s, r, k)``, so the directed link
``s → r`` is down with probability ``p`` in round ``k`` independently of ``r → s``: drops
are asymmetric. ``p <= 0`` means always up, ``p >= 1`` always down.

:meth:`SeededLinkModel.accepts` combines, in this order: the base graph (a pair that is
not an edge never delivers, when ``edges`` is given), a killed node (sender or
receiver killed at round ``k_kill`` is silent and deaf for rounds ``k >= k_kill``), a
scheduled outage (link down for rounds ``start <= k < stop``, one direction or both),
then :func:`link_up` with the directed drop probability of ``s → r``.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

_TWO_64 = float(1 << 64)


def link_uniform(seed: int, sender: int, receiver: int, round: int) -> float:
    """The uniform variate ``u(seed, sender, receiver, round)`` in [0, 1) (see module doc)."""
    msg = b"parallax-link-v1:%d:%d:%d:%d" % (seed, sender, receiver, round)
    return int.from_bytes(hashlib.sha256(msg).digest()[:8], "big") / _TWO_64


def link_up(seed: int, p_drop: float, sender: int, receiver: int, round: int) -> bool:
    """True if the directed link ``sender → receiver`` delivers in ``round``.

    Args:
        seed: the scenario's link seed (int).
        p_drop: probability in [0, 1] that the link is down in a round.
        sender, receiver: node ids.
        round: DSSPA round (int ≥ 0).
    """
    if p_drop <= 0.0:
        return True
    if p_drop >= 1.0:
        return False
    return link_uniform(seed, sender, receiver, round) >= p_drop


@dataclass(frozen=True, slots=True)
class Outage:
    """Link between ``a`` and ``b`` down for rounds ``start <= k < stop``.

    With ``directed=True`` only ``a → b`` is down.
    """

    a: int
    b: int
    start: int
    stop: int
    directed: bool = False

    def covers(self, sender: int, receiver: int, round: int) -> bool:
        if not self.start <= round < self.stop:
            return False
        if (sender, receiver) == (self.a, self.b):
            return True
        return not self.directed and (sender, receiver) == (self.b, self.a)


@dataclass(frozen=True, slots=True)
class SeededLinkModel:
    """Deterministic drops, asymmetric drops, outages and node kills.

    Attributes:
        seed: seed of :func:`link_up`.
        p_drop: drop probability of every directed link without an override.
        p_drop_directed: ``{(sender, receiver): p}`` overrides, one direction each.
        outages: scheduled outages.
        kills: ``{node: round}``: the node is gone from that round on.
        edges: the undirected base graph ``{(a, b), ...}`` (who can hear whom at all);
            a pair not in it never delivers. None: every pair is a link.
    """

    seed: int
    p_drop: float = 0.0
    p_drop_directed: Mapping[tuple[int, int], float] = field(default_factory=dict)
    outages: tuple[Outage, ...] = ()
    kills: Mapping[int, int] = field(default_factory=dict)
    edges: frozenset[tuple[int, int]] | None = None

    def __post_init__(self) -> None:
        if type(self.seed) is not int:
            raise TypeError(f"seed must be an int, got {self.seed!r}")
        for p in (self.p_drop, *self.p_drop_directed.values()):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"drop probability {p!r} not in [0, 1]")
        object.__setattr__(self, "outages", tuple(self.outages))
        if self.edges is not None:
            pairs = frozenset((min(a, b), max(a, b)) for a, b in self.edges)
            object.__setattr__(self, "edges", pairs)

    def drop_probability(self, sender: int, receiver: int) -> float:
        return self.p_drop_directed.get((sender, receiver), self.p_drop)

    def alive(self, node: int, round: int) -> bool:
        """False once ``node`` is killed."""
        kill = self.kills.get(node)
        return kill is None or round < kill

    def accepts(self, sender: int, receiver: int, round: int) -> bool:
        if self.edges is not None and (min(sender, receiver), max(sender, receiver)) not in (
            self.edges
        ):
            return False
        if not (self.alive(sender, round) and self.alive(receiver, round)):
            return False
        if any(o.covers(sender, receiver, round) for o in self.outages):
            return False
        return link_up(self.seed, self.drop_probability(sender, receiver), sender, receiver, round)

    def graph(self, nodes: Iterable[int], round: int) -> frozenset[tuple[int, int]]:
        """The directed edges ``(sender, receiver)`` that deliver in ``round``."""
        ids = sorted(set(nodes))
        return frozenset((s, r) for s in ids for r in ids if s != r and self.accepts(s, r, round))

"""The DSSPA state message: what a node broadcasts each round, and its JSON body.

One owner for the schema of the body of a mesh ``state`` message. :class:`Message` is
what :func:`planner.core.dsspa.step` returns; :class:`StateMessage` adds what the runtime
needs around it (the epoch's member list and the ``final`` flag) and is the body that
travels, the body that is validated on receipt, and the body whose size the simulation
and the node count. The envelope around it (mission, sender, round, seq, tag) is the mesh's.

Body (compact JSON, every number finite)::

    {"x": [n floats],
     "shares": {"<receiver>": {"z": [n floats], "y": float, "f": [6 floats],
                               "g": [n floats]}, ...},
     "heard": [ids], "converged": bool,
     "best": null | {"proposer": id, "plan": [n ints]}, "committed": bool,
     "epoch": [[first, last], ...], "final": bool}

``epoch`` is the epoch's sorted member list as maximal runs of consecutive ids (see
:func:`encode_members`): a formation of ids 1..N that lost k members is at most k + 1
pairs, whatever N. It is read strictly (:func:`decode_members`): sorted, disjoint,
non-adjacent runs of ids in 0 … 2³² − 1 naming at most a bounded number of members, so
that a short hostile body cannot expand into a huge list.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from itertools import chain
from typing import Any

import numpy as np

from planner.core import agreement as ag

MESSAGE_KEYS = frozenset({"x", "shares", "heard", "converged", "best", "committed"})
"""The fields of :meth:`Message.to_body`."""
SHARE_KEYS = frozenset({"z", "y", "f", "g"})
"""The fields of one share."""
FISHER_SIZE = 6
"""Length of a share's ``f``: a symmetric 3 × 3 information matrix (xx, yy, zz, xy, xz, yz)."""
STATE_KEYS = MESSAGE_KEYS | {"epoch", "final"}
"""The fields of a ``state`` body (:meth:`StateMessage.to_body`)."""
MAX_MEMBERS = 100_000
"""Most member ids a body's ``epoch`` may name by default: the mesh's cap on the values
of a body (``links.mesh.body.MAX_NODES``), which bounded the old list of ids too."""
MAX_ID = (1 << 32) - 1
"""Largest id (the mesh's sender field is 32 bits unsigned)."""


@dataclass(frozen=True)
class Share:
    """Running sums σ_{j→i} of the mass j has ever sent to i (push-sum with running sums).

    Attributes:
        z: the decision mass ``(n,)``.
        y: the weight.
        f: the Fisher-information tracker's mass, packed ``(6,)`` (zero for ``paper``).
        g: the gradient tracker's mass ``(n,)``.
    """

    z: np.ndarray
    y: float
    f: np.ndarray = field(default_factory=lambda: np.zeros(FISHER_SIZE))
    g: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.g is None:
            object.__setattr__(self, "g", np.zeros_like(np.asarray(self.z, float)))

    def to_body(self) -> dict[str, Any]:
        assert self.g is not None
        return {"z": list(self.z), "y": self.y, "f": list(self.f), "g": list(self.g)}


@dataclass(frozen=True)
class Message:
    """What a node broadcasts after its round-``round`` step.

    Attributes:
        sender: node id.
        round: the round that produced it (it is absorbed in round ``round + 1``).
        x: the sender's estimate x_j ``(n,)`` (wrapped), for disagreement.
        shares: ``{receiver: Share}`` running sums, one per out-neighbour.
        heard: ids whose messages the sender absorbed in this round (acknowledgements).
        converged: the sender's local convergence flag.
        best: the smallest-id proposal the sender knows of.
        committed: whether the sender has committed ``best``.
    """

    sender: int
    round: int
    x: np.ndarray
    shares: Mapping[int, Share]
    heard: tuple[int, ...]
    converged: bool
    best: ag.Proposal | None
    committed: bool

    def to_body(self) -> dict[str, Any]:
        """JSON-ready body (``x`` first-class, as the mesh wire format expects)."""
        return {
            "x": list(self.x),
            "shares": {str(k): s.to_body() for k, s in sorted(self.shares.items())},
            "heard": list(self.heard),
            "converged": self.converged,
            "best": None
            if self.best is None
            else {"proposer": self.best.proposer, "plan": list(self.best.plan)},
            "committed": self.committed,
        }

    @classmethod
    def from_body(
        cls, sender: int, round: int, body: Mapping[str, Any], dim: int | None = None
    ) -> Message:
        """Validate a received body (strict: unknown keys, shapes and types are errors).

        ``dim`` is the expected length of every vector; None takes it from ``x`` (at
        least 1), so that a body of another epoch's problem can be read too.

        Raises:
            ValueError: the body does not follow the schema.
        """
        if set(body) != MESSAGE_KEYS:
            raise ValueError(f"message body keys {sorted(body)} != {sorted(MESSAGE_KEYS)}")
        x = body["x"]
        if dim is None:
            dim = len(x) if isinstance(x, list) and x else -1

        def vec(v: Any, what: str, size: int = dim) -> np.ndarray:
            if not isinstance(v, list) or len(v) != size:
                raise ValueError(f"{what} must be a list of {size} numbers")
            return np.array([_finite(e, what) for e in v], dtype=float)

        shares: dict[int, Share] = {}
        if not isinstance(body["shares"], dict):
            raise ValueError("shares must be an object")
        for k, s in body["shares"].items():
            if not isinstance(s, dict) or set(s) != SHARE_KEYS:
                raise ValueError("a share must be {z, y, f, g}")
            if not (isinstance(k, str) and k.isdigit()):
                raise ValueError("a share's receiver must be an id")
            shares[int(k)] = Share(
                vec(s["z"], "share z"),
                _finite(s["y"], "share y"),
                vec(s["f"], "share f", FISHER_SIZE),
                vec(s["g"], "share g"),
            )
        heard = body["heard"]
        if not isinstance(heard, list) or not all(_is_int(h) for h in heard):
            raise ValueError("heard must be a list of ids")
        if not isinstance(body["converged"], bool) or not isinstance(body["committed"], bool):
            raise ValueError("converged and committed must be booleans")
        return cls(
            sender=sender,
            round=round,
            x=vec(x, "x"),
            shares=shares,
            heard=tuple(int(h) for h in heard),
            converged=body["converged"],
            best=_proposal(body["best"], dim),
            committed=body["committed"],
        )


@dataclass(frozen=True)
class StateMessage:
    """The body of a mesh ``state`` message: a DSSPA message in its epoch.

    Attributes:
        message: the DSSPA message (sender and round travel in the envelope).
        epoch: the sorted member list of the epoch the message belongs to (``"epoch"``).
        final: the sender's last message of the epoch: it has committed and steps no more.
    """

    message: Message
    epoch: tuple[int, ...]
    final: bool = False

    def to_body(self) -> dict[str, Any]:
        """The JSON-ready body (the fields of :meth:`Message.to_body`, then epoch, final)."""
        body = self.message.to_body()
        body["epoch"] = encode_members(self.epoch)
        body["final"] = self.final
        return body

    @classmethod
    def from_body(
        cls,
        sender: int,
        round: int,
        body: Mapping[str, Any],
        dim: int | None = None,
        max_members: int = MAX_MEMBERS,
    ) -> StateMessage:
        """Validate a received ``state`` body (see :meth:`Message.from_body` for ``dim``;
        ``max_members`` bounds the ids its ``epoch`` may name, e.g. the formation's size).

        Raises:
            ValueError: the body does not follow the schema.
        """
        if set(body) != STATE_KEYS:
            raise ValueError(f"state body keys {sorted(body)} != {sorted(STATE_KEYS)}")
        epoch = decode_members(body["epoch"], max_members)
        final = body["final"]
        if not isinstance(final, bool):
            raise ValueError("final must be a boolean")
        rest = {k: v for k, v in body.items() if k in MESSAGE_KEYS}
        return cls(Message.from_body(sender, round, rest, dim), epoch, final)


def encode_members(members: Iterable[int]) -> list[list[int]]:
    """A strictly increasing list of ids as its maximal runs ``[[first, last], ...]``.

    Raises:
        ValueError: not strictly increasing ids in 0 … :data:`MAX_ID`, or empty.
    """
    runs: list[list[int]] = []
    for m in members:
        if not _is_int(m) or not 0 <= m <= MAX_ID or (runs and m <= runs[-1][1]):
            raise ValueError("an epoch's members must be strictly increasing ids")
        if runs and m == runs[-1][1] + 1:
            runs[-1][1] = m
        else:
            runs.append([m, m])
    if not runs:
        raise ValueError("an epoch has at least one member")
    return runs


def decode_members(value: Any, max_members: int = MAX_MEMBERS) -> tuple[int, ...]:
    """The member ids of an ``epoch`` field (the inverse of :func:`encode_members`).

    The runs are checked before anything is expanded: each a pair of ids ``first ≤
    last``, sorted, disjoint and not adjacent (the one encoding of a member set), and
    naming at most ``max_members`` ids in all.

    Raises:
        ValueError: the field is not such a list.
    """
    if not isinstance(value, list) or not value or len(value) > max_members:
        raise ValueError(f"epoch must be a list of 1 to {max_members} [first, last] id runs")
    total, last = 0, -2
    for run in value:
        if not (isinstance(run, list) and len(run) == 2 and all(_is_int(v) for v in run)):
            raise ValueError("an epoch run must be a pair of ids [first, last]")
        lo, hi = run
        if not last + 2 <= lo <= hi <= MAX_ID:
            raise ValueError("epoch runs must be sorted, disjoint, non-adjacent ids")
        total += hi - lo + 1
        if total > max_members:
            raise ValueError(f"epoch names more than {max_members} members")
        last = hi
    return tuple(chain.from_iterable(range(lo, hi + 1) for lo, hi in value))


def _proposal(best: Any, dim: int) -> ag.Proposal | None:
    if best is None:
        return None
    if not isinstance(best, dict) or set(best) != {"proposer", "plan"}:
        raise ValueError("best must be null or {proposer, plan}")
    plan = best["plan"]
    if (
        not _is_int(best["proposer"])
        or not isinstance(plan, list)
        or len(plan) != dim
        or not all(_is_int(p) for p in plan)
    ):
        raise ValueError("best has a bad proposer or plan")
    return ag.Proposal(int(best["proposer"]), tuple(int(p) for p in plan))


def _finite(v: Any, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"{what} must be finite numbers")
    return float(v)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)

"""Proposals signed by their proposer, when the formation has member identities.

The agreement floods a proposal from node to node, so a relay could claim that another
member proposed a plan. With a roster (``--identity``/``--roster``) the proposer signs
its proposal (Ed25519, its own key) and the signature travels with it as ``best.sig``
(64 bytes, hex) in every state message that carries it; a node strips and checks it
before the body is read, and a proposal of a member without a valid signature is
dropped from the message (counted as ``plan_signature``). The signed bytes bind the
mission and the epoch's member list, so a proposal cannot be carried into another
epoch. Without identities nothing changes: bodies carry no ``sig``.
"""

from __future__ import annotations

import struct
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

from links.mesh import identity as ident

KNOWN = 32
"""Signatures of other proposers' proposals kept (for relaying), newest first."""


class ProposalSeals:
    """Signs this node's proposals and checks (and remembers) the others'."""

    def __init__(self, mission: str, me: int, seed: bytes, roster: Mapping[int, bytes]):
        self.mission = mission
        self.me = me
        self._key = ident.private_key(seed)
        self._roster = ident.roster_keys(roster)
        self._known: OrderedDict[tuple[int, tuple[int, ...], tuple[int, ...]], bytes] = (
            OrderedDict()
        )
        self.rejected = 0

    def _text(self, members: tuple[int, ...], proposer: int, plan: tuple[int, ...]) -> bytes:
        head = f"parallax/proposal/{self.mission}/{','.join(map(str, members))}/{proposer}/"
        return head.encode("ascii") + struct.pack(f">{len(plan)}q", *plan)

    def seal(self, body: dict[str, Any], members: tuple[int, ...]) -> dict[str, Any]:
        """``body`` with the signature of its ``best`` added (if this node has it)."""
        best = body.get("best")
        if best is None:
            return body
        proposer, plan = best["proposer"], tuple(best["plan"])
        key = (proposer, plan, members)
        sig = self._known.get(key)
        if sig is None and proposer == self.me:
            sig = self._key.sign(self._text(members, proposer, plan))
            self._remember(key, sig)
        if sig is None:
            return body
        return {**body, "best": {**best, "sig": sig.hex()}}

    def open(self, body: Mapping[str, Any], members: tuple[int, ...]) -> dict[str, Any]:
        """``body`` without the signature; its ``best`` dropped if a member's proposal is
        not signed by that member (counted in ``rejected``)."""
        out = dict(body)
        best = out.get("best")
        if not isinstance(best, dict):
            return out
        bare = {k: v for k, v in best.items() if k != "sig"}
        out["best"] = bare
        proposer, plan = bare.get("proposer"), bare.get("plan")
        if type(proposer) is not int or proposer not in self._roster or not isinstance(plan, list):
            return out  # not a member's: the agreement's own checks refuse it
        if not all(type(p) is int and -(1 << 63) <= p < 1 << 63 for p in plan):
            return out  # malformed: the body's reader refuses it
        key = (proposer, tuple(plan), members)
        sig = best.get("sig")
        if key in self._known and self._known[key].hex() == sig:
            return out
        if self._valid(key, sig):
            self._remember(key, bytes.fromhex(sig))
            return out
        self.rejected += 1
        out["best"] = None
        return out

    def _valid(self, key: tuple[int, tuple[int, ...], tuple[int, ...]], sig: Any) -> bool:
        from cryptography.exceptions import InvalidSignature

        proposer, plan, members = key
        if not isinstance(sig, str) or len(sig) != 128:
            return False
        try:
            raw = bytes.fromhex(sig)
            self._roster[proposer].verify(raw, self._text(members, proposer, plan))
        except (ValueError, InvalidSignature):
            return False
        return True

    def _remember(self, key: tuple[int, tuple[int, ...], tuple[int, ...]], sig: bytes) -> None:
        self._known[key] = sig
        self._known.move_to_end(key)
        while len(self._known) > KNOWN:
            self._known.popitem(last=False)

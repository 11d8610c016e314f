"""Push-sum with running sums: every node learns the sum of the nodes' changing values
over a lossy directed graph.

Node i holds a mass z_i (a vector) and a weight w_i, both starting at its own value c_i
and 1. Each round it keeps 1/(d_i + 1) of both and broadcasts the same share to its d_i
out-neighbours, as the running total σ_i of every share it has ever sent (one message
for all of them). A receiver adds σ_i − σ_i,last (the last total it absorbed from i): a
lost message costs nothing, the next one carries its mass too (Hadjicostis,
Domínguez-García and Charalambous). z_i / w_i tends to the average of the c's, and
n · z_i / w_i to their sum, n the number of members. When c_i changes the node adds the
change to its mass, so the sum tracks the values as they grow (dynamic consensus).

Mass sent to a node that died is lost: on a change of members every node starts a new
generation from its own value (:meth:`RunningPushSum.restart`); totals of another
generation, or older than the last one absorbed from the same sender, are ignored.
Memory is one total per member.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Total:
    """What a node broadcasts: its running total of shares sent.

    Attributes:
        generation: the generation it belongs to.
        count: how many shares it sums (increasing within a generation).
        mass: the running total of mass ``(k,)``.
        weight: the running total of weight.
    """

    generation: int
    count: int
    mass: np.ndarray
    weight: float


class RunningPushSum:
    """One node's push-sum state (pure: no clock, no transport).

    Args:
        size: length of the values summed.
        members: the ids taking part (their count turns the average into the sum).
        out_degree: how many members hear this node's broadcasts (its graph's neighbours).
        generation: the generation to start in.
    """

    def __init__(self, size: int, members: Iterable[int], out_degree: int, generation: int = 0):
        self.size = int(size)
        self.restart(members, out_degree, generation, np.zeros(self.size))

    def restart(
        self, members: Iterable[int], out_degree: int, generation: int, own: np.ndarray
    ) -> None:
        """Begin ``generation`` over ``members`` from the node's own value alone."""
        self.members = frozenset(members)
        self.out_degree = max(0, int(out_degree))
        self.generation = int(generation)
        self.own = np.array(own, float)
        self.mass = self.own.copy()
        self.weight = 1.0
        self._sent_mass = np.zeros(self.size)
        self._sent_weight = 0.0
        self._count = 0
        self._seen: dict[int, tuple[int, np.ndarray, float]] = {}
        self.ignored = 0

    def set_own(self, value: np.ndarray) -> None:
        """The node's value is now ``value``: its change enters the mass."""
        value = np.asarray(value, float)
        self.mass = self.mass + (value - self.own)
        self.own = value.copy()

    def emit(self) -> Total:
        """Split off this round's share and return the running total to broadcast."""
        keep = 1.0 / (self.out_degree + 1)
        share_m, share_w = self.mass * keep, self.weight * keep
        self.mass, self.weight = share_m, share_w
        self._sent_mass = self._sent_mass + share_m
        self._sent_weight += share_w
        self._count += 1
        return Total(self.generation, self._count, self._sent_mass.copy(), self._sent_weight)

    def absorb(self, sender: int, total: Total) -> bool:
        """Add what ``sender`` sent since its last total absorbed here; False if ignored
        (another generation, not a member, a stale or malformed total)."""
        mass = np.asarray(total.mass, float)
        if (
            total.generation != self.generation
            or sender not in self.members
            or mass.shape != (self.size,)
            or not math.isfinite(float(mass.sum()) + float(total.weight))
        ):
            self.ignored += 1
            return False
        count, last_m, last_w = self._seen.get(sender, (0, np.zeros(self.size), 0.0))
        if total.count <= count or total.weight < last_w:
            self.ignored += 1
            return False
        self.mass = self.mass + (mass - last_m)
        self.weight += total.weight - last_w
        self._seen[sender] = (total.count, mass.copy(), float(total.weight))
        return True

    def total(self) -> np.ndarray:
        """This node's estimate of the sum of the members' values: n · z / w."""
        return len(self.members) * self.mass / self.weight

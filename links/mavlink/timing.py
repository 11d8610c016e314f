"""The mission protocol's timing: timeouts, retries, the overall deadline and the caps.

:class:`Timeouts` holds them; :mod:`links.mavlink.protocol` applies them. The defaults
are the protocol's (1.5 s for MISSION_COUNT, 250 ms for items, 5 retries).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Timeouts:
    """Mission protocol timing.

    Attributes:
        count_s: wait for the answer to MISSION_COUNT / MISSION_REQUEST_LIST, seconds.
        item_s: wait for the answer to an item or an item request, seconds.
        retries: resends in a row before giving up.
        deadline_s: overall deadline of a transfer, seconds (None: from the item count,
            see :meth:`deadline_for`).
        item_resends: most times one item may be sent again (re-requests included).
        max_items: the largest mission a read-back accepts.
    """

    count_s: float = 1.5
    item_s: float = 0.25
    retries: int = 5
    deadline_s: float | None = None
    item_resends: int = 10
    max_items: int = 1000

    def __post_init__(self) -> None:
        if not (self.count_s > 0 and self.item_s > 0):
            raise ValueError("timeouts must be positive")
        if self.retries < 0:
            raise ValueError("retries must be >= 0")
        if self.deadline_s is not None and not self.deadline_s > 0:
            raise ValueError("the deadline must be positive")
        if self.item_resends < 0 or self.max_items < 1:
            raise ValueError("item_resends must be >= 0 and max_items >= 1")

    @property
    def worst_case_silence_s(self) -> float:
        """Time until a transfer to a silent vehicle fails: ``count_s × (retries + 1)``."""
        return self.count_s * (self.retries + 1)

    def deadline_for(self, items: int) -> float:
        """The overall deadline of a transfer of ``items`` items, seconds:
        ``deadline_s`` if set, else ``(count_s + items × item_s) × (retries + 1)``."""
        if self.deadline_s is not None:
            return self.deadline_s
        return (self.count_s + items * self.item_s) * (self.retries + 1)


DEFAULT_TIMEOUTS = Timeouts()
"""The protocol's default timing (1.5 s count, 250 ms items, 5 retries)."""

"""The link model interface: which messages a node pretends not to have heard.

The bus applies a :class:`LinkModel` to every validated message on receipt. In the field
it is :class:`PerfectLinks`; a scenario's seeded model of drops, asymmetric drops,
outages and killed nodes (the planner's ``planner.core.linkmodel``) has the same
``accepts`` method, so the same node code runs in the field and under test.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class LinkModel(Protocol):
    """Decides, on receipt, whether ``receiver`` hears ``sender``'s message of ``round``."""

    def accepts(self, sender: int, receiver: int, round: int) -> bool: ...


class PerfectLinks:
    """Every message that arrives is heard: the model for the field."""

    def accepts(self, sender: int, receiver: int, round: int) -> bool:
        return True

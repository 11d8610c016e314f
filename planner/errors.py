"""Exceptions of the planner package.

One tree, rooted at :class:`PlannerError`:

- :class:`ScenarioError` — a scenario or node configuration is invalid; carries the
  dotted ``field`` path and the ``reason``.
- :class:`GeometryError` — a geometric construction has no solution (parallel lines of
  sight, no optimal neighbour, overlapping ring, separation violated).
"""

from __future__ import annotations


class PlannerError(Exception):
    """Base of every error raised by :mod:`planner`."""


class ScenarioError(PlannerError, ValueError):
    """A scenario field is invalid.

    Attributes:
        field: dotted path of the offending field, e.g. ``"uavs[3].sigma_rad"``.
        reason: what was wrong with it, in words.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


class GeometryError(PlannerError, ValueError):
    """A geometric construction has no solution."""

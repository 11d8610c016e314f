"""Exceptions of the messaging package :mod:`links.mesh`.

One tree, rooted at :class:`MeshError`:

- :class:`MeshConfigError` — a mesh or Zenoh configuration is invalid (bad mission id,
  non-loopback endpoint without opting in, unknown option); carries ``field`` and
  ``reason``.
- :class:`WireError` — a received message was rejected; carries a :class:`Reason` code
  and a ``detail`` in words. Receivers count these by reason instead of raising.
- :class:`MeshTimeoutError` — a request (node info, waiting for peers) got no answer in time.
- :class:`MeshClosedError` — the bus was used after :meth:`close`.
"""

from __future__ import annotations

from enum import StrEnum


class MeshError(Exception):
    """Base of every error raised by :mod:`links.mesh`."""


class MeshConfigError(MeshError, ValueError):
    """A mesh configuration field is invalid.

    Attributes:
        field: name of the offending field, e.g. ``"mission"`` or ``"connect[0]"``.
        reason: what was wrong with it, in words.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


class Reason(StrEnum):
    """Why a received message was not delivered. The values are the counter names."""

    OVERSIZED = "oversized"
    """Longer than the size cap: dropped at the header, nothing else looked at."""
    GARBAGE = "garbage"
    """Not a message of the wire format: bad header or length, a key expression that does
    not match the header, or a body that is not a JSON skeleton of the allowed shape."""
    WRONG_VERSION = "wrong_version"
    WRONG_MISSION = "wrong_mission"
    NON_MEMBER = "non_member"
    BAD_VALUE = "bad_value"
    """Non-finite number anywhere, negative round, or ``body.x`` of the wrong shape."""
    FORGED = "forged"
    """A mission key is configured and the tag is missing or wrong."""
    IMPERSONATED = "impersonated"
    """A roster of member keys is configured and the message is not signed by its
    sender's own key (a holder of the mission key signing as another member)."""
    REPLAYED = "replayed"
    """A mission key is configured and ``seq`` is not above the last accepted one."""
    DROPPED_BY_LINK_MODEL = "dropped_by_link_model"


class WireError(MeshError, ValueError):
    """A message was rejected on receipt.

    Attributes:
        reason: the :class:`Reason` code (also the counter name).
        detail: what was wrong, in words.
    """

    def __init__(self, reason: Reason, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason.value}: {detail}")


class MeshTimeoutError(MeshError, TimeoutError):
    """No answer within the timeout."""


class MeshClosedError(MeshError, RuntimeError):
    """The bus is closed."""

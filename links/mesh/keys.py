"""Key expressions of a mission, built in one place.

Every key of a mission lives under ``parallax/<mission>``::

    parallax/<mission>/state/<sender>    per-round DSSPA state (kind ``state``)
    parallax/<mission>/status/<sender>   status for the ground station (kind ``status``)
    parallax/<mission>/info/<sender>     queryable: node information (kind ``info``)
    parallax/<mission>/beat/<sender>     signed heartbeat: liveness, the sender's epoch
    parallax/<mission>/alive/<sender>    liveliness token of a running node

``<sender>`` is the node id in decimal. The mission id is one key-expression chunk made of
``[A-Za-z0-9_.~-]`` (1 to 64 characters), so it can never contain the Zenoh wildcards and
separators ``* $ / # ?`` nor start the admin space ``@``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from links.mesh.errors import MeshConfigError

ROOT = "parallax"
PUBLISHED_KINDS: tuple[str, ...] = ("state", "status", "beat")
"""Kinds sent with put (the ``info`` kind travels as a query reply)."""
KINDS: tuple[str, ...] = (*PUBLISHED_KINDS, "info")

_MISSION_RE = re.compile(r"[A-Za-z0-9_.~-]{1,64}")
_SENDER_RE = re.compile(r"0|[1-9][0-9]{0,8}")


def validate_mission(mission: object) -> str:
    """Return ``mission`` if it is a valid mission id, else raise :class:`MeshConfigError`."""
    if not isinstance(mission, str):
        raise MeshConfigError("mission", f"must be a string, got {type(mission).__name__}")
    if not _MISSION_RE.fullmatch(mission):
        raise MeshConfigError(
            "mission",
            f"{mission!r} is not 1-64 characters of [A-Za-z0-9_.~-] "
            "(no key-expression separators or wildcards)",
        )
    return mission


def validate_node_id(node_id: object, field: str = "node_id") -> int:
    """Return ``node_id`` if it is an int in [0, 999_999_999], else raise."""
    if type(node_id) is not int or not 0 <= node_id <= 999_999_999:
        raise MeshConfigError(field, f"must be an int in [0, 999999999], got {node_id!r}")
    return node_id


@dataclass(frozen=True, slots=True)
class MissionKeys:
    """The key expressions of one mission.

    >>> k = MissionKeys("exp3")
    >>> k.key("state", 4)
    'parallax/exp3/state/4'
    >>> k.parse("parallax/exp3/status/12")
    ('status', 12)
    """

    mission: str

    def __post_init__(self) -> None:
        validate_mission(self.mission)

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.mission}"

    def key(self, kind: str, sender: int) -> str:
        """Key of ``kind`` (one of :data:`KINDS`) sent by ``sender``."""
        if kind not in KINDS:
            raise MeshConfigError("kind", f"{kind!r} is not one of {KINDS}")
        return f"{self.prefix}/{kind}/{validate_node_id(sender, 'sender')}"

    def alive(self, sender: int) -> str:
        """Liveliness token key of ``sender``."""
        return f"{self.prefix}/alive/{validate_node_id(sender, 'sender')}"

    @property
    def alive_all(self) -> str:
        """Key expression matching every liveliness token of the mission."""
        return f"{self.prefix}/alive/*"

    @property
    def subscription(self) -> str:
        """Key expression a node subscribes to: everything put under the mission prefix.

        It is wider than the published kinds on purpose, so that anything odd put under
        the prefix is seen and counted as garbage.
        """
        return f"{self.prefix}/**"

    def parse(self, key: str) -> tuple[str, int]:
        """Split a concrete key into ``(kind, sender)``; raise ``ValueError`` if foreign."""
        head = self.prefix + "/"
        if not key.startswith(head):
            raise ValueError(f"{key!r} is not under {self.prefix!r}")
        parts = key[len(head) :].split("/")
        if (
            len(parts) != 2
            or parts[0] not in (*KINDS, "alive")
            or not _SENDER_RE.fullmatch(parts[1])
        ):
            raise ValueError(f"{key!r} is not <kind>/<sender> under {self.prefix!r}")
        return parts[0], int(parts[1])

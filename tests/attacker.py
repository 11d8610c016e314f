"""An outsider on a formation's Zenoh mesh, for the attack tests and ``benchmarks/attacks.py``.

It has no mission key. It joins as a Zenoh peer (loopback, explicit endpoints), puts raw
bytes on the members' keys and declares liveliness tokens; what it sends is what the
issue's measurements sent: 1 MiB messages, JSON nested 500 deep, wrong versions, and a
fake ``alive/<id>`` token for a member that is gone.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

from links.mesh.body import encode_body
from links.mesh.keys import MissionKeys
from links.mesh.wire import WIRE_VERSION, frame
from links.mesh.zenoh_bus import zenoh_config

MIB = 1 << 20


class Outsider:
    """A raw Zenoh session on the mission's keys (no key, no membership)."""

    def __init__(self, mission: str, members: Iterable[int], endpoints: list[str]) -> None:
        import zenoh

        self.keys = MissionKeys(mission)
        self.mission = mission
        self.members = sorted(members)
        self.session = zenoh.open(zenoh_config(connect=endpoints))
        self.tokens: list = []
        self.sent = 0

    def _put_all(self, payload: bytes, kinds: tuple[str, ...] = ("state",)) -> None:
        for uid in self.members:
            for kind in kinds:
                self.session.put(self.keys.key(kind, uid), payload)
                self.sent += 1

    def flood_oversized(self, seconds: float, per_second: float = 20.0, size: int = MIB) -> None:
        """``size``-byte messages (1 MiB) on every member's state key, ``per_second``
        rounds of them."""
        junk = b"PX" + bytes(size)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._put_all(junk)
            time.sleep(1.0 / per_second)

    def deep(self, count: int, depth: int = 500) -> None:
        """JSON nested ``depth`` deep, as the old envelope and as a v2 frame (unsigned)."""
        text = b'{"a":' + b"[" * depth + b"]" * depth + b"}"
        old = b'{"v":1,"body":' + text + b"}"
        for k in range(count):
            body = len(text).to_bytes(4, "big") + text
            for uid in self.members:
                v2 = frame(
                    mission=self.mission, sender=uid, kind="state", round=1, seq=k, body=body
                )
                self.session.put(self.keys.key("state", uid), old)
                self.session.put(self.keys.key("state", uid), v2)
                self.sent += 2

    def wrong_version(self, count: int) -> None:
        body = encode_body({"x": [0.0]})
        for k in range(count):
            for uid in self.members:
                payload = frame(
                    mission=self.mission,
                    sender=uid,
                    kind="beat",
                    round=k,
                    seq=k,
                    body=body,
                    version=WIRE_VERSION + 1,
                )
                self.session.put(self.keys.key("beat", uid), payload)
                self.sent += 1

    def fake_token(self, uid: int) -> None:
        """Declare ``alive/<uid>`` as if that member were running."""
        self.tokens.append(self.session.liveliness().declare_token(self.keys.alive(uid)))

    def close(self) -> None:
        for t in self.tokens:
            t.undeclare()
        self.session.close()

"""The status publisher: a status every period, a heartbeat when its view changes and
otherwise every BEAT_PERIOD_S (every member checks every member's heartbeat)."""

from __future__ import annotations

import itertools
from typing import Any

import pytest

from planner.runtime.node.status import BEAT_PERIOD_S, NodeStatus, StatusPublisher


class _Recorder:
    """Stands in for the bus: what was published, in order."""

    def __init__(self) -> None:
        self.sent: list[tuple[str, int, dict[str, Any]]] = []
        self.info: dict[str, Any] | None = None

    def publish(self, kind: str, round: int, body: dict[str, Any], **_: Any) -> None:
        self.sent.append((kind, round, body))

    def set_info(self, body: dict[str, Any]) -> None:
        self.info = body


def _kinds(bus: _Recorder) -> str:
    return "".join("S" if k == "status" else "B" for k, _, _ in bus.sent)


def test_heartbeats_every_beat_period_and_at_once_when_the_view_changes() -> None:
    st = NodeStatus()
    st.members, st.phase = [1, 2, 3], "joining"
    pub, bus = StatusPublisher(st, 0.25), _Recorder()
    every = round(BEAT_PERIOD_S / 0.25)
    assert every == 2
    for _ in range(5):
        pub.send(bus)
        st.round += 1  # the round alone is no new view
    assert _kinds(bus) == "SBS" + "SB" + "S" + "SB"  # the first at once, then every 2nd
    bus.sent.clear()
    st.phase = "planning"
    pub.send(bus)  # a new phase: at once
    st.members = [1, 3]
    pub.send(bus)  # a member lost: at once
    pub.send(bus)
    st.plan_digest = "abc"
    pub.send(bus)
    assert _kinds(bus) == "SBSBSSB"
    beats = [body for kind, _, body in bus.sent if kind == "beat"]
    assert [b["members"] for b in beats] == [[1, 2, 3], [1, 3], [1, 3]]
    assert beats[-1]["plan_digest"] == "abc"


@pytest.mark.parametrize(("period", "every"), [(0.05, 10), (0.25, 2), (0.5, 1), (2.0, 1)])
def test_the_heartbeat_is_never_rarer_than_the_status_or_the_beat_period(
    period: float, every: int
) -> None:
    st = NodeStatus()
    pub, bus = StatusPublisher(st, period), _Recorder()
    for _ in range(4 * every):
        pub.send(bus)
    beats = [i for i, (kind, _, _) in enumerate(bus.sent) if kind == "beat"]
    statuses_between = {b - a - 1 for a, b in itertools.pairwise(beats)}
    assert statuses_between == {every}  # statuses from one beat to the next, inclusive

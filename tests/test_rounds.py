"""The round rules shared by the simulation and the node, the state message's schema, and
the node's membership verdicts: pure pieces, tested without any transport."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from links.mesh import body as wire_body
from planner import assemble
from planner.core import agreement as ag
from planner.core import dsspa
from planner.core.message import (
    MAX_MEMBERS,
    STATE_KEYS,
    Message,
    Share,
    StateMessage,
    decode_members,
    encode_members,
)
from planner.runtime.node.membership import Membership, Verdict
from planner.runtime.rounds import RoundBook, body_size
from planner.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"


def _msg(sender: int, round_: int, *, committed: bool = False) -> Message:
    return Message(sender, round_, np.array([1.0, 0.0]), {}, (), False, None, committed)


@pytest.fixture(scope="module")
def schedule():
    scenario = load_scenario(SCENARIOS / "paper-exp2.toml")
    return assemble.build_schedule(scenario, drop_probability=0.4, seed=3)


def test_expected_senders_are_the_neighbours_the_schedule_delivers(schedule):
    me = 4
    book = RoundBook(me, schedule.neighbours(me), schedule)
    assert book.expected(0) == set()  # round 0 absorbs nothing
    seen_drop = False
    for t in range(1, 40):
        want = {j for j in schedule.neighbours(me) if (j, me) in schedule.round_graph(t - 1)}
        assert book.expected(t) == want
        seen_drop |= want != set(schedule.neighbours(me))
    assert seen_drop  # the link model did drop some
    j = schedule.neighbours(me)[0]
    book.finished.add(j)
    assert all(j not in book.expected(t) for t in range(1, 40))


def test_a_round_is_complete_once_every_expected_message_is_in(schedule):
    me = 4
    book = RoundBook(me, schedule.neighbours(me), schedule)
    t = next(t for t in range(1, 50) if len(book.expected(t)) >= 2)
    want = sorted(book.begin(t))
    assert not book.complete(t)
    book.file(_msg(want[0], t - 1))
    book.file(_msg(want[1], t))  # a message of the next round does not count
    assert not book.complete(t)
    for j in want[1:]:
        book.file(_msg(j, t - 1))
    assert book.complete(t)


def test_the_inbox_is_the_newest_message_of_each_sender_before_the_round(schedule):
    book = RoundBook(4, schedule.neighbours(4), schedule)
    a, b, c = schedule.neighbours(4)[:3]
    late = _msg(a, 2)
    book.file(_msg(a, 1))
    book.file(late)
    book.file(_msg(b, 1))
    ahead = _msg(c, 3)
    book.file(ahead)
    inbox = book.inbox(3)
    assert [(m.sender, m.round) for m in inbox] == sorted([(a, 2), (b, 1)])
    assert inbox[[m.sender for m in inbox].index(a)] is late
    assert book.inbox(3) == []  # consumed
    assert book.inbox(4) == [ahead]


def test_done_once_every_neighbour_committed_or_finished(schedule):
    book = RoundBook(4, schedule.neighbours(4), schedule)
    first, *rest = book.neighbours
    book.file(_msg(first, 5, committed=True), final=True)
    assert first in book.committed and first in book.finished
    book.file(_msg(rest[0], 5), final=True)  # final without a commit means nothing
    assert rest[0] not in book.finished
    assert not book.done()
    for j in rest:
        book.note_status(j, committed=True, finished=False)
    assert book.done()


def test_the_state_body_round_trips_and_is_validated():
    share = Share(np.array([1.0, 2.0]), 0.5, np.zeros(6), np.array([0.5, -0.5]))
    msg = Message(
        3, 4, np.array([1000.0, 0.5]), {2: share}, (2, 4), True, ag.Proposal(1, (1, 2)), True
    )
    body = json.loads(json.dumps(StateMessage(msg, (1, 2, 3), final=True).to_body()))
    assert set(body) == STATE_KEYS
    back = StateMessage.from_body(3, 4, body)
    assert back.epoch == (1, 2, 3) and back.final is True
    assert back.message.best == msg.best and np.array_equal(back.message.x, msg.x)
    assert body_size(body) == len(json.dumps(body, separators=(",", ":")))
    for bad in (
        {k: v for k, v in body.items() if k != "final"},
        {**body, "final": 1},
        {**body, "epoch": []},
        {**body, "epoch": [1, 2, 3]},  # the list form of before wire version 3
        {**body, "epoch": [[1, True]]},
        {**body, "x": [1.0, 2.0, 3.0]},  # vectors of different lengths
        {**body, "shares": {"2": {"z": [1.0], "y": 0.5}}},
    ):
        with pytest.raises(ValueError):
            StateMessage.from_body(3, 4, bad)
    with pytest.raises(ValueError):
        StateMessage.from_body(3, 4, body, dim=4)  # another problem's dimension


def test_the_simulation_counts_the_bytes_a_node_sends():
    scenario = load_scenario(SCENARIOS / "paper-exp1.toml")
    epoch = assemble.build_epoch(scenario)
    state = dsspa.init_state(epoch.problem, 1, config=epoch.config)
    _, msg = dsspa.step(state, [], 0, problem=epoch.problem, config=epoch.config)
    body = StateMessage(msg, epoch.members).to_body()
    assert body["epoch"] == [[1, 6]]
    assert body_size(body) == body_size(msg.to_body()) + len(',"epoch":[[1,6]],"final":false')


def test_member_runs_round_trip_and_stay_short():
    for members in [(0,), (1, 2, 3), (1, 3, 5), (2, 3, 7, 8, 9, 12), tuple(range(1, 10_001))]:
        runs = encode_members(members)
        assert decode_members(runs) == members
        assert all(lo <= hi for lo, hi in runs)
    everyone = range(1, 10_001)
    assert len(encode_members(everyone)) == 1
    lost = {17, 500, 501, 9000}  # k lost in the middle: at most k + 1 runs, whatever N
    assert len(encode_members(i for i in everyone if i not in lost)) == 4
    for bad in [(), (2, 1), (1, 1), (-1, 2), (1, True), (1, 1 << 32)]:
        with pytest.raises(ValueError):
            encode_members(bad)


@pytest.mark.parametrize(
    "runs",
    [
        [],
        [[1]],
        [[1, 2, 3]],
        [[3, 1]],  # reversed
        [[5, 9], [1, 2]],  # unsorted
        [[1, 5], [4, 9]],  # overlapping
        [[1, 5], [6, 9]],  # adjacent: not the one encoding of 1..9
        [[-1, 4]],
        [[0, 1 << 32]],  # past the 32-bit id
        [[1, 2.0]],
        [[1, False]],
        [1, 2],
        "1-9",
        [[0, (1 << 32) - 1]],  # four billion ids from a short body
        [[i, i] for i in range(0, 2 * 101, 2)],  # more runs than members allowed
    ],
)
def test_member_runs_are_read_strictly_and_never_expand_past_the_cap(runs):
    with pytest.raises(ValueError):
        decode_members(runs, max_members=100)


def test_the_default_member_cap_is_the_wire_s_cap_on_a_body():
    assert MAX_MEMBERS == wire_body.MAX_NODES
    decode_members([[1, MAX_MEMBERS]])
    with pytest.raises(ValueError):
        decode_members([[1, MAX_MEMBERS + 1]])


def test_membership_verdicts():
    m = Membership(3, [1, 2, 3, 4, 5])
    ours = m.members
    assert m.judge(ours, ours) is Verdict.SAME
    assert m.judge((1, 2, 3, 5), ours) is Verdict.FOLLOW
    assert m.judge((1, 2, 4, 5), ours) is Verdict.EXCLUDED
    assert m.judge((1, 2, 3, 4, 5, 6), ours) is Verdict.STALE  # an older, larger epoch
    assert m.judge((5, 4, 3, 2, 1), ours) is Verdict.STALE  # not the sorted list
    m.lose({4})
    assert m.members == (1, 2, 3, 5) and m.lost == {4} and m.epoch_number == 1


def test_a_member_is_lost_when_silent_past_its_timeout_whatever_its_liveliness():
    m = Membership(1, [1, 2, 3, 4, 5])
    heard = {2: 10.0, 3: 10.0, 4: 10.0, 5: 13.0}
    kw = {"neighbours": [2], "peer_timeout_s": 3.0, "round_timeout_s": 1.0}
    tokens = frozenset({2, 3, 5})  # 4's liveliness token is gone
    # 2 is a neighbour (the shorter timeout), 3 is not; 4 lost its token (shorter too)
    assert m.silent(m.members, tokens, heard, 10.5, **kw) == set()
    assert m.silent(m.members, tokens, heard, 11.5, **kw) == {2, 4}
    assert m.silent(m.members, tokens, heard, 13.5, **kw) == {2, 3, 4}
    # a token never keeps a silent member in; 5 was heard recently
    assert m.silent(m.members, frozenset({2, 3, 4, 5}), heard, 99.0, **kw) == {2, 3, 4, 5}
    assert 5 not in m.silent(m.members, frozenset(), heard, 13.9, **kw)
    # silence counts from the epoch's start at the earliest (everyone was building it)
    assert m.silent(m.members, tokens, heard, 13.5, since=13.0, **kw) == set()
    assert m.silent(m.members, tokens, {}, 5.0, since=0.0, **kw) == {2, 3, 4, 5}


def test_a_member_is_reported_lost_only_by_a_majority():
    members = (1, 2, 3, 4, 5)
    full, without_5 = members, (1, 2, 3, 4)
    assert Membership.reported_lost(members, {1: without_5}) == set()  # one member alone
    assert Membership.reported_lost(members, {1: without_5, 2: without_5}) == set()
    views = {1: without_5, 2: without_5, 3: without_5, 4: full}
    assert Membership.reported_lost(members, views) == {5}
    # its own view and views of non-members do not count
    views = {1: without_5, 2: without_5, 5: (1,), 9: (1,), 77: without_5}
    assert Membership.reported_lost(members, views) == set()


def test_messages_stamped_far_ahead_are_dropped_and_counted_so_the_book_stays_small(schedule):
    from planner.runtime.rounds import FUTURE_WINDOW

    book = RoundBook(1, schedule.neighbours(1), schedule)
    book.begin(5)
    j = schedule.neighbours(1)[0]
    for r in range(20_000):
        book.file(_msg(j, r))
    assert book.too_early == 20_000 - (5 + FUTURE_WINDOW + 1)
    assert len(book._pending) == 5 + FUTURE_WINDOW + 1
    assert [m.round for m in book.inbox(6)] == [5]  # the newest before round 6

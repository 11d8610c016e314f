"""Re-plans as DSSPA epochs over the mesh (tests/inprocess.py: real nodes, memory mesh,
virtual time): every member runs the re-plan's rounds with its neighbours and commits the
same plan, the one the in-process simulation of the same epoch makes; a leader that
announces a false estimate is refused by every member and nobody moves; the epoch
identity and the messages held for a re-plan not started yet."""

from __future__ import annotations

import math

import numpy as np
import pytest
from inprocess import Formation
from test_localisation_node import _reading, _scenario
from test_localisation_swarm import _six

from links.mesh.sensor import bearing_key, encode_bearing
from links.mesh.wire import Envelope
from planner.core.estimator import Estimate
from planner.plan.document import plan_digest
from planner.runtime.localise import plan_around
from planner.runtime.node import announce
from planner.runtime.node.membership import Membership, Verdict

KEY = b"r" * 32


def _measure(until):
    """A script: every virtual second each node's driver publishes a bearing from where
    its current plan puts its UAV, until ``until(f)``; then ``f.finished``."""

    async def script(f):
        rng = np.random.default_rng(7)
        truth = f.scenario.localisation.simulator.emitter
        await f.until(lambda f: all(f.nodes[i].plan is not None for i in f.ids))
        f.first = {i: f.status(i).plan_digest for i in f.ids}
        f.timeouts = {i: f.status(i).timeouts for i in f.ids}
        f.sent = {i: f.status(i).messages_sent for i in f.ids}
        while not until(f):
            for uid, node in f.nodes.items():
                slot = np.array(node.plan.uav(uid).enu_m)
                r = _reading(truth, slot, f.now, rng, 0.01, f.scenario.origin)
                f.network.put_sensor(bearing_key(f.scenario.name, uid), encode_bearing(r))
            await f.until(lambda f, t=f.now + 1.0: f.now >= t)
        f.phases = {i: f.status(i).phase for i in f.ids}  # before the nodes stop
        f.finished = True

    return script


def _carried_out(f, number):
    return all(
        f.nodes[i].loop is not None
        and f.nodes[i].loop.carried_out is not None
        and f.nodes[i].loop.carried_out.number >= number
        and f.status(i).phase == "committed"
        for i in f.ids
    )


@pytest.mark.slow
def test_a_replan_is_an_epoch_over_the_mesh_and_every_node_commits_one_plan(tmp_path):
    sc = _scenario(_six(tmp_path))
    form = Formation(sc, tmp_path, key=KEY)
    form.finished = False
    form.run(until=lambda f: f.finished, script=_measure(lambda f: _carried_out(f, 1)))
    a = form.nodes[1].loop.carried_out
    for i in form.ids:  # one announcement, carried out by every node
        b = form.nodes[i].loop.carried_out
        assert b.number == a.number and b.around.tolist() == a.around.tolist()
    digests = {form.status(i).plan_digest for i in form.ids}
    assert len(digests) == 1 and digests != set(form.first.values())
    for i in form.ids:
        st = form.status(i)
        assert st.epoch == a.number  # nobody lost: the number is the re-plan's
        assert st.round > 0 and st.messages_sent > form.sent[i]  # rounds over the mesh
        # the neighbours' first messages, sent before this node started, were held
        assert st.timeouts == form.timeouts[i]
        assert form.plan(i)["epoch"] == a.number and st.rejected["replan_refused"] == 0
    # the same epoch simulated in process (every message delivered as the link model
    # says, as over the memory mesh): the same plan bit for bit
    members = tuple(sorted(sc.uav_ids))
    _, res = plan_around(
        sc, a.around, members, a.number, form.nodes[1].options.overrides, a.current
    )
    assert plan_digest(res.plan.plan) == digests.pop()
    centre = np.array(form.plan(4)["target_enu_m"])
    truth = sc.localisation.simulator.emitter
    assert np.linalg.norm(centre[:2] - np.array(truth.enu_m[:2])) < 100.0


@pytest.mark.slow
def test_a_false_estimate_from_the_leader_is_refused_and_nobody_moves(tmp_path):
    sc = _scenario(_six(tmp_path))
    form = Formation(sc, tmp_path, key=KEY)
    form.finished = False
    lie = np.array([400.0, -300.0, 0.0])

    def falsify(loop):
        honest = loop._announcement

        def lying(around, gain, now, forced):
            field = honest(around, gain, now, forced)
            if field["number"] == 1:  # the first announcement lies; later ones do not
                field["around_enu_m"] = [float(v) for v in np.array(around) + lie]
            return field

        loop._announcement = lying

    def refused(f):
        return all(f.status(i).rejected.get("replan_refused", 0) >= 1 for i in f.ids if i != 1)

    async def script(f):
        await f.until(lambda f: f.nodes[1].loop is not None)
        falsify(f.nodes[1].loop)
        await _measure(lambda f: refused(f) and f.nodes[1].localiser.refused == 1)(f)

    form.run(until=lambda f: f.finished, script=script)
    for i in form.ids:  # every member kept its first plan: the formation did not split
        st = form.status(i)
        assert st.plan_digest == form.first[i] and st.committed and st.error is None
        assert form.phases[i] == "committed" and form.nodes[i].loop.carried_out is None
        assert form.nodes[i].localiser.refused == 1  # refused, or abandoned on hearing it
    assert len(set(form.first.values())) == 1
    assert form.nodes[1].status.rejected["replan_refused"] == 0  # it abandoned it

    # the leader tries again after the interval, honestly: the formation re-plans
    form2 = Formation(sc, tmp_path / "again", key=KEY)
    form2.finished = False

    async def again(f):
        await f.until(lambda f: f.nodes[1].loop is not None)
        falsify(f.nodes[1].loop)
        await _measure(lambda f: _carried_out(f, 2))(f)

    form2.run(until=lambda f: f.finished, script=again)
    assert {form2.nodes[i].loop.carried_out.number for i in form2.ids} == {2}
    assert len({form2.status(i).plan_digest for i in form2.ids}) == 1
    assert all(form2.status(i).epoch == 2 for i in form2.ids)  # re-plan 1 counted


# -- the pieces -------------------------------------------------------------------------


def _estimate(pos, sd):
    return Estimate(np.zeros(3), np.eye(3), np.array(pos, float), np.eye(3) * sd**2 / 3, 0.0)


def _field(around, number=1):
    return {
        "replan": {
            "number": number,
            "around_enu_m": around,
            "gain": 0.5,
            "members": [3, 1, 2],
            "current": {"1": [0.0, 0.0, 100.0], "2": [1.0, 2.0, 3.0]},
            "at_s": 12.0,
            "reason": "gain",
        }
    }


def test_an_announcement_is_parsed_strictly_and_checked_against_the_own_estimate():
    a = announce.parse(_field([10.0, 0.0, 0.0]))
    assert a is not None and a.members == (1, 2, 3) and a.current[2].tolist() == [1, 2, 3]
    for bad in (
        _field([10.0, 0.0]),
        _field([10.0, math.nan, 0.0]),
        _field([10.0, 0.0, 0.0], number=0),
        _field([10.0, 0.0, 0.0], number=True),
        {"replan": {**_field([1.0, 2.0, 3.0])["replan"], "current": {"x": [1.0, 2.0, 3.0]}}},
        {"replan": {**_field([1.0, 2.0, 3.0])["replan"], "members": ["1"]}},
        {"replan": None},
        None,
    ):
        assert announce.parse(bad) is None, bad
    own = _estimate([0.0, 0.0, 0.0], 4.0)  # √trace 4 m
    assert announce.refusal(a, own) is None  # 10 m = 2.5 √trace: accepted
    far = announce.parse(_field([13.0, 0.0, 0.0]))  # 3.25 √trace
    assert "3.2 sqrt(trace)" in announce.refusal(far, own)
    assert "no estimate" in announce.refusal(a, _estimate([math.nan, 0.0, 0.0], 4.0))


def test_epoch_identity_grows_with_losses_and_replans_and_orders_messages():
    m = Membership(2, (1, 2, 3, 4))
    assert m.epoch_number == 0
    m.start_replan(1)
    assert m.epoch_number == 1
    m.lose({4})
    assert m.epoch_number == 2 and m.members == (1, 2, 3)
    m.start_replan(2)
    m.start_replan(1)  # an old announcement never lowers it
    assert m.epoch_number == 3
    ours = m.members
    assert m.judge(ours, ours, 3, 3) is Verdict.SAME
    assert m.judge(ours, ours, 4, 3) is Verdict.AHEAD  # a re-plan not started here yet
    assert m.judge(ours, ours, 2, 3) is Verdict.STALE  # an earlier re-plan
    assert m.judge((1, 2), ours, 4, 3) is Verdict.FOLLOW  # a member lost
    assert m.judge((1, 2), ours, 2, 3) is Verdict.STALE  # lost in an older re-plan
    assert m.judge((1, 3), ours, 4, 3) is Verdict.EXCLUDED
    assert m.judge((1, 2, 3, 4), ours, 5, 3) is Verdict.STALE


def test_messages_of_a_later_epoch_are_held_bounded_and_read_when_it_starts():
    from planner.runtime.node.ahead import FUTURE_PER_SENDER, AheadMessages

    ahead = AheadMessages(Membership(2, (1, 2, 3)))

    def env(sender, number, rnd):
        return Envelope("m", sender, "state", rnd, rnd, {}, epoch=number)

    for rnd in range(50):  # a flood from one member: only the newest are kept
        ahead.hold(env(1, 1, rnd))
    ahead.hold(env(3, 2, 0))
    ahead.hold(env(3, 0, 0))  # not later than this node's epoch: not kept
    ahead.hold(env(9, 1, 0))  # not a member
    assert ahead.held(1) == FUTURE_PER_SENDER and ahead.held(9) == 0 and ahead.held(3) == 1
    taken = ahead.take(1)
    assert [e.round for e in taken] == list(range(50 - FUTURE_PER_SENDER, 50))
    assert ahead.held(1) == 0 and ahead.take(2)[0].sender == 3 and ahead.held(3) == 0

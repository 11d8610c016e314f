"""One compromised member holding the mission key and its own identity (in process, as
``test_attacks.py``): it signs as itself, tries to sign as the others, and mounts each
impersonation attack: a chosen (rotated) plan, as the leader's or as its own, 1 m radii,
a clearly worse plan, a non-member proposer, expelling a live member. None of them
changes the committed plan or the membership; the counters name the rejects.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from inprocess import Formation
from test_attacks import (
    COMPROMISED,
    IDS,
    KEY,
    OPTIONS,
    SCENARIO,
    VICTIM,
    Tap,
    _assert_clean_outcome,
    _chosen_plan,
    _identities,
    _tiny_radii,
    _total,
)

from links.mesh.identity import private_key
from links.mesh.keys import MissionKeys
from links.mesh.wire import Envelope, seal
from planner.assemble import build_epoch
from planner.core import agreement as ag
from planner.core import pushsum, validation
from planner.core.message import decode_members, encode_members
from planner.runtime.node import EXIT_OK
from planner.runtime.node.proposals import ProposalSeals
from planner.runtime.simulate import run_scenario


@pytest.fixture(scope="module")
def clean() -> list[float]:
    result = run_scenario(SCENARIO, record=False).result
    assert result.x is not None
    return [float(v) for v in result.x]


def _compromise(
    f: Formation,
    change: Callable[[dict[str, Any]], dict[str, Any]],
    seed: bytes,
    roster: dict,
    who: int = COMPROMISED,
) -> None:
    """Member ``who``'s node lies in every state it sends from now on (and signs the
    proposals it makes up as its own, with its own key)."""
    bus = f.nodes[who].bus
    assert bus is not None
    honest = bus.publish
    seals = ProposalSeals(SCENARIO.name, who, seed, roster)

    def lying(kind: str, round: int, body: Any, **kw: Any) -> Envelope:
        if kind == "state":
            body = seals.seal(change(dict(body)), decode_members(body["epoch"]))
        elif kind == "beat" and "members" in change({}):
            body = {**body, "members": change({})["members"]}
        return honest(kind, round, body, **kw)

    bus.publish = lying  # type: ignore[method-assign]


async def _member_lies_and_impersonates(
    f: Formation,
    change: Callable[[dict[str, Any]], dict[str, Any]],
    seeds: dict[int, bytes],
    roster: dict[int, bytes],
    who: int = COMPROMISED,
) -> None:
    """From round 2 on the compromised member ``who`` lies as itself and, for three
    seconds, signs doctored copies of the others' latest states with its own key."""
    await f.until(lambda f: all(f.status(i).round >= 2 for i in IDS))
    _compromise(f, change, seeds[who], roster, who)
    tap = Tap(f, key=KEY)
    keys = MissionKeys(SCENARIO.name)
    signer = private_key(seeds[who])
    end = f.now + 3.0
    assert f.network is not None
    while f.now < end:
        tap.poll()
        for sender, env in tap.latest.items():
            if sender == who:
                continue
            _, payload = seal(
                mission=SCENARIO.name,
                sender=sender,
                kind="state",
                round=env.round,
                seq=env.seq + 1,
                body=change(dict(env.body)),
                key=KEY,
                epoch=env.epoch,
                identity=signer,
            )
            f.network.inject(keys.key("state", sender), payload, sender=who)
        await asyncio.sleep(0.05)
    tap.bus.close()


def _worse_plan(clean: list[float]) -> tuple[int, ...]:
    """Every radius at its upper bound: feasible, separated, 37 % worse than the plan."""
    epoch = build_epoch(SCENARIO)
    x = list(clean)
    x[0::2] = [float(r) for r in epoch.problem.constraints.rho_hi]
    worse = epoch.problem.global_cost(x) / epoch.problem.global_cost(clean)  # type: ignore
    assert worse > 1.3  # the attack's plan really is clearly worse (and nothing else)
    plan = ag.quantise(x)  # type: ignore[arg-type]
    assert validation.static_check(epoch.problem, ag.Proposal(1, plan), 100.0) is None
    return plan


@pytest.mark.parametrize(
    ("attack", "counter"),
    [
        ("chosen_plan", "plan_signature"),
        ("own_chosen_plan", "plan_distance"),
        ("worse_plan", "plan_distance"),  # every radius at its bound: far, and worse
        ("tiny_radii", "plan_constraints"),
        ("proposer", "plan_proposer"),
        ("expel", "unconfirmed_epoch"),
    ],
)
def test_one_compromised_member_with_the_key_changes_neither_plan_nor_members(
    tmp_path, clean, attack, counter
):
    """Its own proposals it signs as itself; a plan it says member 1 proposed it cannot
    sign (``chosen_plan``: the rings rotated, as good as the plan by the objective). The
    rotated plan as its own proposal (``own_chosen_plan``), signed and flooded from round
    2, is kept by nobody: it is far from every node's own iterate (before the distance
    check the others held it for the hold window and committed it as soon as they had
    converged, before the leader had proposed)."""
    first, me = min(IDS), COMPROMISED

    def best(proposer: int, plan: tuple[int, ...]) -> Callable[[dict], dict]:
        return lambda b: {**b, "best": {"proposer": proposer, "plan": list(plan)}}

    changes = {
        "chosen_plan": best(first, _chosen_plan(clean)),
        "own_chosen_plan": best(me, _chosen_plan(clean)),
        "worse_plan": best(me, _worse_plan(clean)),
        "tiny_radii": best(me, _tiny_radii(clean)),
        "proposer": best(-1, ag.quantise(clean)),  # type: ignore[arg-type]
        "expel": lambda b: (
            {**b, "epoch": encode_members(i for i in IDS if i != VICTIM)}
            if b
            else {"members": [i for i in IDS if i != VICTIM]}
        ),
    }
    seeds, roster = _identities()
    per_node = {u: {"identity": seeds[u], "roster": roster} for u in IDS}
    form = Formation(SCENARIO, tmp_path, per_node=per_node, **OPTIONS)
    form.run(
        until=lambda f: f.all_phase("committed"),
        script=lambda f: _member_lies_and_impersonates(f, changes[attack], seeds, roster),
    )
    _assert_clean_outcome(form, clean)
    others = [i for i in IDS if i != COMPROMISED]
    assert _total(form, "impersonated", others) > 0  # it could not sign as the others
    assert _total(form, counter, others) > 0


def test_a_compromised_leader_cannot_make_the_others_commit_its_chosen_plan(tmp_path, clean):
    """The leader (whose proposal is committed at once) is the compromised member and
    floods the rotated plan as its own, signed, from round 2. Nobody keeps it
    (``plan_distance``); after the round budget the smallest honest member proposes its
    own copy and the others commit that by the hold rule: one plan, the same members, and
    near the clean plan (within the tolerance of the distance check, not bit for bit: it
    is member 2's copy, not member 1's)."""
    leader = min(IDS)
    seeds, roster = _identities()
    per_node = {u: {"identity": seeds[u], "roster": roster} for u in IDS}
    form = Formation(SCENARIO, tmp_path, per_node=per_node, **OPTIONS)
    rotated = _chosen_plan(clean)

    def lie(b: dict) -> dict:
        return {**b, "best": {"proposer": leader, "plan": list(rotated)}}

    honest = [i for i in IDS if i != leader]
    form.run(
        until=lambda f: f.all_phase("committed", ids=honest),
        script=lambda f: _member_lies_and_impersonates(f, lie, seeds, roster, who=leader),
    )
    plans = {tuple(form.plan(uid)["x"]) for uid in honest}
    assert len(plans) == 1
    (x,) = plans
    assert ag.quantise(x) != rotated  # type: ignore[arg-type]
    assert pushsum.distance(np.array(x), np.array(clean)) < 1e-6
    for uid in honest:
        assert form.plan(uid)["members"] == list(IDS) and form.plan(uid)["epoch"] == 0, uid
        assert form.exit_codes[uid] == EXIT_OK, uid
    near = [j for j in honest if leader in build_epoch(SCENARIO).schedule.neighbours(j)]
    assert near and all(form.status(j).rejected["plan_distance"] > 0 for j in near)
    # a refused proposal is not relayed: the others never even see it
    far = [j for j in honest if j not in near]
    assert all(form.status(j).rejected.get("plan_distance", 0) == 0 for j in far)

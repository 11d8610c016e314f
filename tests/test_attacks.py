"""Attacks on a formation with a mission key, in process (the transport does not matter
here; over real Zenoh: ``test_attack_processes.py``, figures: ``benchmarks/attacks.py``).

Each test runs the nine real nodes of ``altitude-exp2`` on the memory mesh with virtual
time, lets an attacker act mid-run, and checks that every node is alive and commits the
plan of the clean run bit for bit (or, for a member really lost, the simulation's plan
without it), and that the counters name what was refused. Two attackers:

- an *outsider* without the key: it hears everything (nothing is encrypted) and sends
  anything, e.g. each member's latest state with a chosen plan;
- one *compromised member* holding the mission key and its own identity: it signs as
  itself and tries to sign as the others (``test_attacks_member.py``, which shares this
  module's set-up).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from inprocess import Formation, epoch_plan

from links.mesh.body import encode_body
from links.mesh.bus import MeshConfig
from links.mesh.identity import make_identities
from links.mesh.keys import MissionKeys
from links.mesh.wire import WIRE_VERSION, Envelope, frame
from planner.assemble import build_epoch
from planner.core import agreement as ag
from planner.runtime.node import EXIT_OK
from planner.runtime.rounds import FUTURE_WINDOW
from planner.runtime.simulate import run_scenario
from planner.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
SCENARIO = load_scenario(SCENARIOS / "altitude-exp2.toml")
KEY = bytes.fromhex("5a" * 32)
IDS = tuple(sorted(SCENARIO.uav_ids))
VICTIM = 9  # the UAV 9
COMPROMISED = 3
OPTIONS = {"key": KEY, "round_period_s": 0.05, "peer_timeout_s": 1.5, "round_timeout_s": 2.0}


@pytest.fixture(scope="module")
def clean() -> list[float]:
    result = run_scenario(SCENARIO, record=False).result
    assert result.x is not None
    return [float(v) for v in result.x]


def _chosen_plan(clean: list[float]) -> tuple[int, ...]:
    """The rings rotated by 0.6 and 1.2 rad, radii kept: feasible, separated, and (the
    objective does not see rotations here) as good as the plan, but UAVs fly elsewhere."""
    x = list(clean)
    for q in range(len(x) // 2):
        x[2 * q + 1] += 0.6 * (q + 1)
    return ag.quantise(x)  # type: ignore[arg-type]


def _tiny_radii(clean: list[float]) -> tuple[int, ...]:
    x = list(clean)
    x[0::2] = [1.0] * (len(x) // 2)
    return ag.quantise(x)  # type: ignore[arg-type]


def _identities() -> tuple[dict[int, bytes], dict[int, bytes]]:
    return make_identities(IDS)


def _formation(tmp_path: Path, identities: bool = False, **over: Any) -> Formation:
    per_node: dict[int, dict[str, Any]] = {}
    if identities:
        seeds, roster = _identities()
        per_node = {u: {"identity": seeds[u], "roster": roster} for u in IDS}
    return Formation(SCENARIO, tmp_path, per_node=per_node, **{**OPTIONS, **over})


def _assert_clean_outcome(form: Formation, clean: list[float]) -> None:
    for uid in IDS:
        plan = form.plan(uid)
        assert plan["x"] == clean, uid
        assert plan["members"] == list(IDS) and plan["epoch"] == 0, uid
    assert form.exit_codes == dict.fromkeys(IDS, EXIT_OK)


def _total(form: Formation, reason: str, ids=IDS) -> int:
    return sum(form.status(i).rejected.get(reason, 0) for i in ids)


class Tap:
    """An observer that keeps each member's latest state envelope (as anyone can)."""

    def __init__(self, form: Formation, key: bytes | None) -> None:
        assert form.network is not None
        cfg = MeshConfig(SCENARIO.name, 4242, frozenset(IDS), key=key, observer=True)
        self.bus = form.network.attach(cfg)
        self.latest: dict[int, Envelope] = {}

    def poll(self) -> None:
        for env in self.bus.receive(0):
            if env.kind == "state":
                self.latest[env.sender] = env


def _doctored(env: Envelope, **changes: Any) -> dict[str, Any]:
    return {**env.body, **changes}


async def _outsider_republishes(
    f: Formation, change: Callable[[Envelope], dict[str, Any]], seconds: float = 3.0
) -> None:
    """From round 3 on, for ``seconds``: every member's latest state again, changed by
    ``change``, as the outsider can send it (no key, so no valid tag)."""
    tap = Tap(f, key=None)
    keys = MissionKeys(SCENARIO.name)
    await f.until(lambda f: all(f.status(i).round >= 3 for i in IDS))
    end = f.now + seconds
    assert f.network is not None
    while f.now < end:
        tap.poll()
        for sender, env in tap.latest.items():
            body = encode_body(change(env))
            payload = frame(
                mission=SCENARIO.name,
                sender=sender,
                kind="state",
                round=env.round,
                seq=env.seq + 1,
                body=body,
                epoch=env.epoch,
            )
            f.network.inject(keys.key("state", sender), payload)
        await asyncio.sleep(0.05)
    tap.bus.close()


@pytest.mark.parametrize("attack", ["chosen_plan", "tiny_radii", "expel"])
def test_an_outsider_republishing_doctored_states_changes_nothing(tmp_path, clean, attack):
    changes = {
        "chosen_plan": lambda e: _doctored(e, best={"proposer": -1, "plan": _chosen_plan(clean)}),
        "tiny_radii": lambda e: _doctored(e, best={"proposer": -1, "plan": _tiny_radii(clean)}),
        "expel": lambda e: _doctored(e, epoch=[i for i in IDS if i != VICTIM]),
    }
    form = _formation(tmp_path)
    form.run(
        until=lambda f: f.all_phase("committed"),
        script=lambda f: _outsider_republishes(f, changes[attack]),
    )
    _assert_clean_outcome(form, clean)
    assert _total(form, "forged") > 0
    assert _total(form, "plan_proposer") == _total(form, "unconfirmed_epoch") == 0


def _without_victim() -> list[float]:
    return epoch_plan(SCENARIO, [i for i in IDS if i != VICTIM], 1)


def test_a_fake_liveliness_token_does_not_keep_a_killed_member_in(tmp_path):
    """UAV 9 is killed and an outsider shows its liveliness at once (attached as 9 with
    another key): the survivors still find it silent and commit the plan without it."""
    survivors = [i for i in IDS if i != VICTIM]

    async def kill_and_fake(f: Formation) -> None:
        await f.until(lambda f: all(f.status(i).round >= 3 for i in IDS))
        f.kill(VICTIM)
        assert f.network is not None
        fake = MeshConfig(SCENARIO.name, VICTIM, frozenset(IDS), key=b"not the mission key!")
        f.network.attach(fake)  # its token: every node's bus.alive() shows 9 again
        await f.until(lambda f: VICTIM in f.nodes[survivors[0]].bus.alive())

    form = _formation(tmp_path)
    form.run(until=lambda f: f.all_phase("committed", ids=survivors), script=kill_and_fake)
    expected = _without_victim()
    for uid in survivors:
        plan = form.plan(uid)
        assert plan["x"] == expected and plan["members"] == survivors, uid
        assert VICTIM in form.nodes[uid].bus.alive()  # the token was there all along
    assert all(form.exit_codes[i] == EXIT_OK for i in survivors)


def test_a_member_never_started_is_not_faked_in_by_a_token(tmp_path):
    form = _formation(tmp_path, ids=[i for i in IDS if i != VICTIM], join_timeout_s=5.0)

    async def fake(f: Formation) -> None:
        assert f.network is not None
        f.network.attach(MeshConfig(SCENARIO.name, VICTIM, frozenset(IDS), key=b"x" * 16))

    form.run(until=lambda f: len(f.exit_codes) == len(f.ids), script=fake)
    for uid in form.ids:
        assert form.status(uid).error == f"members [{VICTIM}] did not join within 5.0 s"


def test_future_rounds_from_a_member_are_dropped_beyond_a_window(tmp_path, clean):
    """The compromised member sends 20 000 states stamped far ahead (signed, as itself):
    its neighbours keep only a window of rounds, count the rest, and commit the plan."""

    async def flood(f: Formation) -> None:
        await f.until(lambda f: all(f.status(i).round >= 3 for i in IDS))
        bus = f.nodes[COMPROMISED].bus
        assert bus is not None
        tap = Tap(f, key=KEY)
        while COMPROMISED not in tap.latest:
            tap.poll()
            await asyncio.sleep(0.01)
        body, base = tap.latest[COMPROMISED].body, f.status(COMPROMISED).round
        for k in range(20_000):
            bus.publish("state", base + FUTURE_WINDOW + 2 + k, body)
            if k % 500 == 0:
                await asyncio.sleep(0)
        tap.bus.close()

    form = _formation(tmp_path)
    form.run(until=lambda f: f.all_phase("committed"), script=flood)
    _assert_clean_outcome(form, clean)
    near = [j for j in IDS if COMPROMISED in build_epoch(SCENARIO).schedule.neighbours(j)]
    assert all(form.status(j).rejected["too_early"] > 0 for j in near)
    for j in near:  # what a node holds stays small: its runner's book and its inbox
        book = form.nodes[j].runner._book  # type: ignore[union-attr]
        assert book is not None and len(book._pending) <= FUTURE_WINDOW + 2


def test_oversized_deep_and_unknown_version_messages_are_refused_at_the_header(
    tmp_path, clean, caplog
):
    """200 volleys to every member; also: each node logs a summary of what it refused at
    most every 10 s, never a line (or a traceback) per message."""
    keys = MissionKeys(SCENARIO.name)
    deep = b'{"a":' + b"[" * 20_000 + b"]" * 20_000 + b"}"
    deep_body = len(deep).to_bytes(4, "big") + deep

    async def shower(f: Formation) -> None:
        await f.until(lambda f: all(f.status(i).round >= 3 for i in IDS))
        assert f.network is not None
        for k in range(200):
            for uid in IDS:
                key = keys.key("state", uid)
                f.network.inject(key, b"PX" + bytes(1 << 20))  # 1 MiB
                f.network.inject(
                    key,
                    frame(
                        mission=SCENARIO.name,
                        sender=uid,
                        kind="state",
                        round=1,
                        seq=k,
                        body=deep_body,
                        key=b"a wrong key......",
                    ),
                )
                f.network.inject(
                    key,
                    frame(
                        mission=SCENARIO.name,
                        sender=uid,
                        kind="state",
                        round=1,
                        seq=k,
                        body=b"",
                        version=WIRE_VERSION + 1,
                    ),
                )
            await asyncio.sleep(0)

    form = _formation(tmp_path)
    form.run(until=lambda f: f.all_phase("committed"), script=shower)
    _assert_clean_outcome(form, clean)
    for reason in ("oversized", "forged", "wrong_version"):
        assert all(form.status(i).rejected[reason] >= 200 for i in IDS), reason
    lines = [r for r in caplog.records if "refused since the last summary" in r.getMessage()]
    per_node = {i: sum(f"UAV {i}:" in r.getMessage() for r in lines) for i in IDS}
    assert all(1 <= n <= form.now / 10 + 1 for n in per_node.values()), per_node
    assert not any(r.exc_info for r in caplog.records)

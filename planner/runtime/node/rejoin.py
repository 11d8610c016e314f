"""A node that starts again: its own stored plan, the formation's, or one clear line.

On start, before it plans, a node looks for what an earlier life of it left:

- **its stored plan** (``<state-dir>/<mission>-uav<id>-plan.json``) with the session
  file beside it (``…-session.json``: the digest of the mission key the plan was made
  under, the plan's digest and whether the mission upload was verified). The plan is
  used again if it reads, its digest is that of its ``x``, its epoch number is at
  least the count of members it lost (re-plans add to it), this UAV is a member, and it
  was made under the same mission key; the node then announces itself committed and
  re-uploads (or re-verifies) its mission. A plan that does not check out is never
  flown: the node logs why and plans anew.
- **the formation's state**, from the members' signed heartbeats: if a majority of the
  other members have committed one plan (same digest and member list), the node asks
  one of them for it (info query), checks it and adopts it, or, if the plan leaves it
  out, says so and exits non-zero. If a majority is planning already, the formation
  started without this node's state (it restarted mid-plan): it cannot rejoin that
  epoch: it announces itself rejoining (phase ``rejoining`` in its heartbeat), the
  others take it back (:mod:`.membership`) and start a new epoch that includes it, and it
  joins that epoch once a majority of the other members' heartbeats name it (the same
  number and members, itself among them); if none does within the peer and round
  timeouts, it says so in one line and exits 3.

A majority is needed each time, so one member cannot make a restarted node quit or fly
a plan of its choosing.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from links.mesh.wire import Envelope
from planner.errors import PlannerError, ScenarioError
from planner.plan.document import Plan, digest_of
from planner.plan.read import load_plan, parse_plan
from planner.scenario import Scenario

BUSY_PHASES = frozenset({"planning", "committed", "uploading", "verified"})
"""Phases of a member that is past joining: a newcomer cannot start epoch 0 with it."""
DONE_PHASES = frozenset({"committed", "uploading", "verified"})


def plan_path(state_dir: Path, mission: str, me: int) -> Path:
    return state_dir / f"{mission}-uav{me}-plan.json"


def session_path(state_dir: Path, mission: str, me: int) -> Path:
    return state_dir / f"{mission}-uav{me}-session.json"


def key_digest(key: bytes | None) -> str | None:
    return None if key is None else hashlib.sha256(b"parallax-session:" + key).hexdigest()[:16]


def write_session(
    state_dir: Path, mission: str, me: int, key: bytes | None, digest: str, uploaded: bool
) -> None:
    """The session file beside the plan (atomically, like the plan)."""
    path = session_path(state_dir, mission, me)
    tmp = path.with_suffix(".json.tmp")
    doc = {"key": key_digest(key), "plan_digest": digest, "uploaded": uploaded}
    with tmp.open("w", encoding="utf-8") as fh:
        json.dump(doc, fh)
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)


@dataclass(frozen=True)
class Stored:
    """A plan an earlier life stored, checked; ``uploaded``: its mission was verified."""

    plan: Plan
    uploaded: bool


def check_plan(plan: Plan, scenario: Scenario, me: int, where: str) -> None:
    """The checks of a committed plan for this node; PlannerError naming what fails."""
    c = plan.commit
    if c is None or plan.x is None:
        raise PlannerError(f"{where}: not a committed plan")
    if plan.mission not in (None, scenario.name):
        raise PlannerError(f"{where}: a plan of mission {plan.mission!r}")
    if digest_of(plan.x) != c.plan_digest:
        raise PlannerError(f"{where}: its digest {c.plan_digest} is not that of its plan")
    if not set(c.members) <= set(scenario.uav_ids):
        raise PlannerError(f"{where}: members {list(c.members)} are not the scenario's")
    lost = len(scenario.uav_ids) - len(c.members)
    if c.epoch < lost:  # the number is the members lost plus the re-plans started
        raise PlannerError(f"{where}: epoch {c.epoch} does not match its {len(c.members)} members")
    if me not in c.members or tuple(u.id for u in plan.uavs) != tuple(sorted(c.members)):
        raise PlannerError(f"{where}: UAV {me} is not a member of it")


def stored(
    state_dir: Path, scenario: Scenario, me: int, key: bytes | None
) -> tuple[Stored | None, str | None]:
    """This node's stored plan if an earlier life of it, under this key, made one; else
    None and why not (None: there is nothing stored)."""
    path = plan_path(state_dir, scenario.name, me)
    session = session_path(state_dir, scenario.name, me)
    if not path.exists():
        return None, None
    try:
        doc = json.loads(session.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None, f"{session} is missing or does not read"
    if not isinstance(doc, dict) or doc.get("key") != key_digest(key):
        return None, "it was made under another mission key"
    try:
        plan = load_plan(path)
        check_plan(plan, scenario, me, str(path))
    except (ScenarioError, PlannerError, OSError) as exc:
        return None, str(exc)
    assert plan.commit is not None
    if doc.get("plan_digest") != plan.commit.plan_digest:
        return None, f"{path} is not the plan of its session file"
    return Stored(plan, doc.get("uploaded") is True), None


@dataclass(frozen=True)
class Formation:
    """What a majority of the other members' heartbeats say.

    ``kind``: ``"fresh"`` (no majority past joining), ``"committed"`` (a majority
    committed ``digest`` with ``members``), or ``"busy"`` (a majority is planning or has
    committed, but not one plan).
    """

    kind: str
    digest: str | None = None
    members: tuple[int, ...] = ()
    epoch: int = 0
    holders: tuple[int, ...] = ()


class RejoinError(PlannerError):
    """A restarted node cannot rejoin its formation (exit status 3)."""


MIDWAY_ROUND = 4
"""A member planning past this round has been at it a while: not a first start."""


def judge_beats(beats: Mapping[int, Envelope], scenario: Scenario, me: int) -> Formation:
    """The formation's state from the latest heartbeat of each member."""
    others = [j for j in scenario.uav_ids if j != me]
    need = len(others) // 2 + 1
    busy, epoch, commits = 0, 0, {}
    for j in others:
        env = beats.get(j)
        body: dict[str, Any] = {} if env is None else env.body
        phase, rnd = body.get("phase"), body.get("round")
        if phase not in BUSY_PHASES:
            continue
        if phase == "planning" and not (type(rnd) is int and rnd > MIDWAY_ROUND):
            continue
        busy += 1
        epoch = max(epoch, env.epoch if env is not None else 0)
        members = body.get("members")
        if body.get("phase") in DONE_PHASES and isinstance(members, list):
            key = (body.get("plan_digest"), tuple(m for m in members if type(m) is int))
            commits.setdefault(key, []).append(j)
    for (digest, members), holders in commits.items():
        if isinstance(digest, str) and len(holders) >= need:
            epoch = max(beats[j].epoch for j in holders)
            return Formation("committed", digest, members, epoch, tuple(holders))
    return Formation("busy", epoch=epoch) if busy >= need else Formation("fresh")


def taken_back(
    beats: Mapping[int, Envelope], scenario: Scenario, me: int, after: int
) -> tuple[int, tuple[int, ...]] | None:
    """The epoch (number, members) numbered after ``after`` (the one this node's rounds
    were lost in) that a majority of the other members' heartbeats name with this node
    among the members, or None."""
    others = [j for j in scenario.uav_ids if j != me]
    need = len(others) // 2 + 1
    votes: dict[tuple[int, tuple[int, ...]], int] = {}
    for j in others:
        env = beats.get(j)
        members = None if env is None else env.body.get("members")
        if env is None or env.body.get("phase") != "planning" or not isinstance(members, list):
            continue
        ids = tuple(m for m in members if type(m) is int)
        if me in ids and len(ids) == len(members) and env.epoch > after:
            key = (env.epoch, ids)
            votes[key] = votes.get(key, 0) + 1
    for key, n in votes.items():
        if n >= need:
            return key
    return None


def busy_message(me: int, formation: Formation, wait_s: float) -> str:
    return (
        f"UAV {me} started again while its formation plans (epoch {formation.epoch}): "
        f"no majority took it back into a new epoch within {wait_s:g} s, it cannot "
        "rejoin; the others plan around it"
    )


def adopt(info: Mapping[str, Any], formation: Formation, scenario: Scenario, me: int) -> Plan:
    """The plan a member answered with, if it is the one the majority committed.

    Raises:
        PlannerError: it is not, or it leaves this node out.
    """
    try:
        plan = parse_plan(info.get("plan"))
    except ScenarioError as exc:
        raise PlannerError(f"the formation's plan does not read: {exc}") from None
    if plan.commit is None or plan.commit.plan_digest != formation.digest:
        raise PlannerError("the plan a member sent is not the one the formation committed")
    if me not in formation.members:
        raise RejoinError(
            f"the formation committed plan {formation.digest} (epoch {formation.epoch}) "
            f"without UAV {me}; it cannot rejoin"
        )
    check_plan(plan, scenario, me, "the formation's plan")
    return plan

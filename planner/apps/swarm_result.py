"""The outcome of a swarm demo: the stored plans, per-vehicle rows, timings and traffic
taken from the nodes' last status messages, and the verdict."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from planner.scenario import Scenario

Status = Mapping[str, Any]
"""A node's last status message body (``planner.runtime`` node status)."""


@dataclass
class SwarmResult:
    ok: bool
    message: str
    plan: dict[str, Any] | None
    vehicles: list[dict[str, Any]]
    timings: dict[str, float | None]
    traffic: dict[str, float | None]
    workdir: Path
    statuses: dict[int, dict[str, Any]] = field(default_factory=dict)
    loop: Any = None  # swarm_loop.LoopSummary of a closed-loop run

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = dict(self.plan or {})
        doc.update(
            {
                "ok": self.ok,
                "message": self.message,
                "vehicles": self.vehicles,
                "timings": self.timings,
                "traffic": self.traffic,
                "workdir": str(self.workdir),
            }
        )
        if self.loop is not None:
            doc["closed_loop"] = self.loop.to_json()
        return doc


def persona(option: str, uav_id: int) -> str:
    """The autopilot of UAV ``uav_id``: ``mixed`` alternates ArduPilot (odd) and PX4 (even)."""
    if option == "mixed":
        return "ardupilot" if uav_id % 2 else "px4"
    return option


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def _stored_plans(scenario: Scenario, state_dir: Path) -> dict[int, dict[str, Any]]:
    plans: dict[int, dict[str, Any]] = {}
    for uid in scenario.uav_ids:
        path = state_dir / f"{scenario.name}-uav{uid}-plan.json"
        if path.exists():
            plans[uid] = json.loads(path.read_text(encoding="utf-8"))
    return plans


def _vehicle(
    uid: int, s: Status, url: str | None, options: Any, killed: bool, exit_code: int | None
) -> dict[str, Any]:
    return {
        "id": uid,
        "vehicle": url,
        "autopilot": persona(options.autopilot, uid),
        "backend": options.backend,
        "phase": s.get("phase"),
        "committed": bool(s.get("committed")),
        "verified": s.get("verified") is True,
        "error": s.get("error"),
        "killed": killed,
        "exit_code": exit_code,
        "rejected": s.get("rejected"),
    }


def _problems(
    finished: bool,
    timeout_s: float,
    plans: dict[int, dict[str, Any]],
    vehicles: list[dict[str, Any]],
    killed: set[int],
) -> list[str]:
    """What went wrong, in words (empty: the demo succeeded)."""
    survivors = [v for v in vehicles if not v["killed"]]
    xs = {json.dumps(p["x"]) for uid, p in plans.items() if uid not in killed}
    problems = []
    if not finished:
        problems.append(f"timed out after {timeout_s} s")
    if len(xs) > 1:
        problems.append(f"nodes committed {len(xs)} different plans")
    missing = [v["id"] for v in survivors if v["id"] not in plans]
    if missing:
        problems.append(f"no stored plan from UAVs {missing}")
    unverified = [v["id"] for v in survivors if not v["verified"]]
    if unverified:
        problems.append(f"missions not verified on UAVs {unverified}")
    bad_exit = [v["id"] for v in survivors if v["exit_code"] not in (0, None)]
    if bad_exit:
        problems.append(f"nodes {bad_exit} exited with an error")
    return problems


def _timings(
    statuses: Mapping[int, Status], killed: set[int], wall_s: float
) -> dict[str, float | None]:
    """Wall time, all joined → all committed (s, survivors' monotonic clocks), commit rounds."""
    joined = [s.get("joined_mono_s") for u, s in statuses.items() if u not in killed]
    committed = [s.get("committed_mono_s") for u, s in statuses.items() if u not in killed]
    t_joined = max(joined) if joined and None not in joined else None
    t_committed = max(committed) if committed and None not in committed else None
    return {
        "wall_s": wall_s,
        "joined_to_committed_s": None
        if t_joined is None or t_committed is None
        else t_committed - t_joined,
        "commit_rounds": max((s.get("commit_round", -1) for s in statuses.values()), default=-1),
    }


def _traffic(statuses: Mapping[int, Status], killed: set[int]) -> dict[str, float | None]:
    """Rounds and the survivors' mean messages and bytes per node per round."""
    alive = [s for u, s in statuses.items() if u not in killed]
    rounds = [s.get("round", 0) for s in alive]
    sent = [s.get("messages_sent", 0) for s in alive]
    nbytes = [s.get("bytes_sent", 0) for s in alive]
    per_round = [n / max(r, 1) for n, r in zip(sent, rounds, strict=True)]
    bytes_round = [b / max(r, 1) for b, r in zip(nbytes, rounds, strict=True)]
    recv = [(s.get("received") or {}, max(s.get("round", 0), 1)) for s in alive]
    return {
        "rounds": max(rounds, default=0),
        "messages_per_node_per_round": _mean(per_round),
        "bytes_per_node_per_round": _mean(bytes_round),
        # everything that reached a node's session (Zenoh delivers every put to every
        # peer; non-neighbours' consensus messages are dropped by key, unread)
        "received_messages_per_node_per_round": _mean([r.get("messages", 0) / n for r, n in recv]),
        "received_bytes_per_node_per_round": _mean([r.get("bytes", 0) / n for r, n in recv]),
        "decoded_messages_per_node_per_round": _mean(
            [(r.get("messages", 0) - r.get("filtered", 0)) / n for r, n in recv]
        ),
    }


def summarise(
    scenario: Scenario,
    options: Any,
    statuses: dict[int, dict[str, Any]],
    exit_codes: dict[int, int | None],
    finished: bool,
    workdir: Path,
    state_dir: Path,
    urls: dict[int, str],
    wall_s: float,
) -> SwarmResult:
    """The demo's result from what the processes left behind.

    ``options`` is the run's ``SwarmOptions`` (its ``kill``, ``autopilot``, ``backend``
    and ``timeout_s`` are used); ``statuses`` the last status body per node id,
    ``exit_codes`` the nodes' exit codes, ``state_dir`` where nodes stored their plans.
    """
    killed = {uid for uid, _ in options.kill}
    plans = _stored_plans(scenario, state_dir)
    vehicles = [
        _vehicle(
            uid, statuses.get(uid, {}), urls.get(uid), options, uid in killed, exit_codes.get(uid)
        )
        for uid in scenario.uav_ids
    ]
    problems = _problems(finished, options.timeout_s, plans, vehicles, killed)
    plan = next((p for uid, p in sorted(plans.items()) if uid not in killed), None)
    ok = not problems
    message = "every mission verified" if ok else "; ".join(problems)
    timings = _timings(statuses, killed, wall_s)
    traffic = _traffic(statuses, killed)
    return SwarmResult(ok, message, plan, vehicles, timings, traffic, workdir, statuses)

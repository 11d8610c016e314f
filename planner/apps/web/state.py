"""What the page shows, held between the mesh (a worker thread writes) and the web server
(its clients read): each node's status and display status, the consensus history, the
plan and its downloads. Thread-safe; everything it keeps is bounded.
"""

from __future__ import annotations

import math
import re
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from planner.runtime.groundstation import clean_history

STATUSES = (
    "joining",
    "planning",
    "committed",
    "uploading",
    "verified",
    "flying",
    "on station",
    "lost",
    "failed",
    "stopped",
)
"""The display statuses, in the order of the page's legend."""

_PHASE_STATUS = {
    "starting": "joining",
    "connecting": "joining",
    "joining": "joining",
    "planning": "planning",
    "committed": "committed",
    "uploading": "uploading",
    "verified": "verified",
    "failed": "failed",
    "stopped": "stopped",
}

LOST_AFTER_S = 5.0
"""A node unheard for this long is shown ``lost`` (statuses come every 0.25 s)."""
ON_STATION_M = 25.0
"""A vehicle within this distance of its slot (m, 3-D) is ``on station``."""
AIRBORNE_M = 5.0
"""A vehicle this high above its home (m) is ``flying``."""
HISTORY_ROWS = 20_000
"""Consensus rows kept (node, round, local cost, global cost, disagreement)."""
ROWS_PER_MESSAGE = 4_000
"""Most history rows one pushed update carries (the rest follow in the next)."""
MAX_NODES = 1_000
"""Most node rows kept (the mesh admits the formation's members only)."""


def display_status(
    phase: Any, age_s: float, *, distance_to_slot_m: float | None, height_above_home_m: float | None
) -> str:
    """One of :data:`STATUSES` for a node: ``lost`` when unheard for
    :data:`LOST_AFTER_S`, ``on station``/``flying`` from its vehicle's position once its
    mission is verified, else its phase."""
    if age_s > LOST_AFTER_S:
        return "lost"
    status = _PHASE_STATUS.get(phase if isinstance(phase, str) else "", "joining")
    if status in ("verified", "stopped"):
        if distance_to_slot_m is not None and distance_to_slot_m <= ON_STATION_M:
            return "on station"
        if height_above_home_m is not None and height_above_home_m > AIRBORNE_M:
            return "flying"
    return status


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _int(v: Any, default: int = -1) -> int:
    return v if isinstance(v, int) and not isinstance(v, bool) else default


def clean_status(body: Mapping[str, Any]) -> dict[str, Any]:
    """The fields of a node's status the page uses, type-checked (a wrong one is dropped)."""
    members = body.get("members")
    return {
        "phase": body.get("phase") if isinstance(body.get("phase"), str) else "?",
        "round": _int(body.get("round")),
        "epoch": _int(body.get("epoch"), 0),
        "members": len(members) if isinstance(members, list) else None,
        "local_cost": _num(body.get("local_cost")),
        "global_cost": _num(body.get("global_cost")),
        "disagreement": _num(body.get("disagreement")),
        "committed": body.get("committed") is True,
        "verified": body.get("verified") if isinstance(body.get("verified"), bool) else None,
        "plan_digest": body.get("plan_digest")
        if isinstance(body.get("plan_digest"), str)
        else None,
        "gdop_m": _num(body.get("gdop_m")),
        "error": str(body["error"])[:200] if body.get("error") is not None else None,
    }


@dataclass
class _Node:
    status: dict[str, Any]
    seen_s: float
    position: dict[str, float] | None = None  # lat, lon, alt_amsl_m, relative_alt_m
    last_round: int = -2
    rounds: set[int] = field(default_factory=set)  # of the current epoch, with a row


@dataclass
class Downloads:
    """The files a plan offers, by name (``plan.json``, ``formation.kml``, ``uav3.plan``...)."""

    files: dict[str, tuple[str, bytes]] = field(default_factory=dict)  # name → (type, bytes)


class LiveState:
    """The shared state. ``clock`` is monotonic seconds (a test may pass its own)."""

    def __init__(
        self,
        *,
        mission: str | None,
        members: tuple[int, ...],
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.mission = mission
        self.members = tuple(members)
        self.clock = clock
        self._lock = threading.Lock()
        self._nodes: dict[int, _Node] = {}
        self._rows: list[list[Any]] = []
        self._first_seq = 0
        self._plan_version = 0
        self.view: dict[str, Any] | None = None
        self.downloads = Downloads()
        self.source = "live"
        self.note: str | None = None
        self.frame: dict[str, Any] | None = None
        self.origin: Any = None  # GeodeticOrigin: turns the closed loop's estimate into degrees
        self.emitter: dict[str, Any] | None = None
        self._emitter_from: int | None = None

    # -- writers (the mesh thread) ---------------------------------------------------

    def update_status(self, uid: int, body: Mapping[str, Any]) -> None:
        """Absorb one status message of node ``uid``."""
        status = clean_status(body)
        self._update_emitter(uid, body.get("emitter"))
        with self._lock:
            node = self._nodes.get(uid)
            if node is None:
                if len(self._nodes) >= MAX_NODES:
                    return
                node = self._nodes[uid] = _Node(status, self.clock())
            if status["epoch"] != node.status["epoch"]:
                node.rounds = set()
            node.status, node.seen_s = status, self.clock()
            if status["round"] >= 0 and status["round"] != node.last_round:
                node.last_round = status["round"]
                node.rounds.add(status["round"])
                self._append(
                    [
                        uid,
                        status["round"],
                        status["local_cost"],
                        status["global_cost"],
                        status["disagreement"],
                    ]
                )

    def _update_emitter(self, uid: int, field: Any) -> None:
        """The estimate of the lowest node that tells one (the nodes agree on it)."""
        if self.origin is None or not isinstance(field, Mapping):
            return
        if self._emitter_from is not None and uid > self._emitter_from:
            return
        from planner.apps.web.view import emitter_view

        view = emitter_view(field, self.origin)
        if view is not None:
            with self._lock:
                self.emitter, self._emitter_from = {**view, "from": uid}, uid

    def backfill(self, uid: int, info: Mapping[str, Any]) -> int:
        """The rounds of node ``uid``'s current epoch from its info answer that the page
        lacks (it attached late): appended as history rows; the number added."""
        with self._lock:
            node = self._nodes.get(uid)
            if node is None or info.get("epoch") != node.status["epoch"]:
                return 0
            fresh = [r for r in clean_history(info.get("history")) if r[0] not in node.rounds]
            for t, local, glob, dis in fresh:
                node.rounds.add(t)
                self._append([uid, t, local, glob, dis])
            return len(fresh)

    def update_position(self, uid: int, position: Mapping[str, Any]) -> None:
        """A vehicle's position (degrees, metres AMSL; ``relative_alt_m`` above home)."""
        lat, lon = _num(position.get("lat_deg")), _num(position.get("lon_deg"))
        alt = _num(position.get("alt_amsl_m"))
        if lat is None or lon is None or alt is None or (lat, lon) == (0.0, 0.0):
            return
        with self._lock:
            node = self._nodes.get(uid)
            if node is not None:
                node.position = {
                    "lat": lat,
                    "lon": lon,
                    "alt_amsl_m": alt,
                    "relative_alt_m": _num(position.get("relative_alt_m")),
                }

    def set_plan(self, view: dict[str, Any], downloads: Downloads) -> None:
        with self._lock:
            self.view = view
            self.downloads = downloads
            self._plan_version += 1

    def _append(self, row: list[Any]) -> None:
        self._rows.append(row)
        if len(self._rows) > HISTORY_ROWS:
            drop = HISTORY_ROWS // 2
            del self._rows[:drop]
            self._first_seq += drop

    # -- readers (the server) --------------------------------------------------------

    def download(self, name: str) -> tuple[str, bytes] | None:
        with self._lock:
            return self.downloads.files.get(name)

    def nodes(self) -> list[dict[str, Any]]:
        """One row per member (and per other node heard), with its display status."""
        now = self.clock()
        slots = {u["id"]: u for u in (self.view or {}).get("uavs", [])}
        rows = []
        for uid in sorted(set(self.members) | set(self._nodes)):
            node = self._nodes.get(uid)
            if node is None:
                unseen = "joining" if self.source == "live" else "planned"
                rows.append({"id": uid, "status": unseen, "seen": False, "position": None})
                continue
            distance, height = _where(node.position, slots.get(uid))
            rows.append(
                {
                    "id": uid,
                    **node.status,
                    "seen": True,
                    "age_s": round(now - node.seen_s, 2),
                    "status": display_status(
                        node.status["phase"],
                        now - node.seen_s,
                        distance_to_slot_m=distance,
                        height_above_home_m=height,
                    ),
                    "position": node.position,
                }
            )
        return rows

    def update(self, since_row: int, plan_version: int) -> tuple[dict[str, Any], int, int]:
        """What a client that has history rows up to ``since_row`` (exclusive, a sequence
        number) and plan ``plan_version`` lacks: (message, next since_row, plan version)."""
        with self._lock:
            start = max(since_row, self._first_seq)
            k = start - self._first_seq
            rows = self._rows[k : k + ROWS_PER_MESSAGE]
            msg: dict[str, Any] = {
                "mission": self.mission,
                "source": self.source,
                "note": self.note,
                "frame": self.frame,
                "nodes": self.nodes(),
                "history": rows,
                "statuses": list(STATUSES) if self.source == "live" else ["planned"],
                "emitter": self.emitter,
            }
            if plan_version != self._plan_version:
                msg["plan"] = self.view
                msg["downloads"] = sorted(self.downloads.files, key=_natural)
            return msg, start + len(rows), self._plan_version


def _where(
    position: Mapping[str, Any] | None, slot: Mapping[str, Any] | None
) -> tuple[float | None, float | None]:
    """(3-D distance to the slot, height above home) in metres, where known."""
    if position is None:
        return None, None
    height = position.get("relative_alt_m")
    if slot is None:
        return None, height
    s = slot["slot"]
    lat0 = math.radians(s["lat"])
    north = math.radians(position["lat"] - s["lat"]) * 6_371_000.0
    east = math.radians(position["lon"] - s["lon"]) * 6_371_000.0 * math.cos(lat0)
    up = position["alt_amsl_m"] - s["alt_amsl_m"]
    return math.sqrt(north * north + east * east + up * up), height


def _natural(name: str) -> tuple[Any, ...]:
    """``uav2.plan`` before ``uav10.plan``."""
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name))

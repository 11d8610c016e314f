"""The plan document: one typed :class:`Plan`, its writer (:meth:`Plan.to_json`), its
digest and its atomic store; the one reader is :mod:`planner.plan.read`.

Every producer (``parallax plan``, ``parallax check``, the onboard node) builds a
:class:`Plan` with :func:`build_plan`; every consumer (upload, preview, QGC export, a
restarted node) reads one with :func:`load_plan`. The JSON shape is documented in
docs/dsspa.md and docs/mavlink.md. A plan file needs only ``origin`` and ``uavs`` to be
flown; the other fields are read, strictly, when present.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner.core import agreement
from planner.core import formation as fm
from planner.core.frames import GeodeticOrigin, enu_to_geodetic
from planner.core.objectives import Problem
from planner.errors import ScenarioError

SLOT_AGREEMENT_M = 0.5
"""How far a UAV's ``lat_deg``/``lon_deg``/``alt_m`` may be from ``origin + enu_m``."""


@dataclass(frozen=True)
class PlanUav:
    """One UAV's slot: ENU metres about the plan's origin, and the same point geodetically
    (degrees, metres in the origin's datum: AMSL in the shipped scenarios)."""

    id: int
    layer: int
    enu_m: tuple[float, float, float]
    lat_deg: float
    lon_deg: float
    alt_m: float
    sigma_rad: float

    def to_json(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "layer": self.layer,
            "enu_m": list(self.enu_m),
            "lat_deg": self.lat_deg,
            "lon_deg": self.lon_deg,
            "alt_m": self.alt_m,
            "sigma_rad": self.sigma_rad,
        }


@dataclass(frozen=True)
class PlanLayer:
    """One layer: its index, axial offset from the target (m), UAVs and radius bounds (m)."""

    index: int
    offset_m: float
    uav_ids: tuple[int, ...]
    rho_lo_m: float
    rho_hi_m: float

    def to_json(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "offset_m": self.offset_m,
            "uav_ids": list(self.uav_ids),
            "rho_lo_m": self.rho_lo_m,
            "rho_hi_m": self.rho_hi_m,
        }


@dataclass(frozen=True)
class Commit:
    """How a formation committed the plan: its epoch's members, number, the node that
    wrote this copy and the digest of the quantised plan (:func:`plan_digest`)."""

    members: tuple[int, ...]
    epoch: int
    committed_by: int
    plan_digest: str


@dataclass(frozen=True)
class Reference:
    """The centralised reference solution ``parallax plan --reference`` compares with."""

    gdop_m: float
    cost: float
    x: tuple[float, ...]
    message: str
    dsspa_over_reference: float


@dataclass(frozen=True)
class RunReport:
    """What ``parallax plan`` reports of its in-process run beside the plan."""

    form: str
    transit_weight: float
    status: str
    first_converged_round: int
    commit_round: int
    x_running_average: tuple[float, ...] | None
    cost: float
    closest_pair_m: float
    min_separation_m: float
    alive: tuple[int, ...]
    link_loss: float
    seed: int
    messages: int
    wall_s: float
    reference: Reference | None = None


@dataclass(frozen=True)
class Plan:
    """A formation plan.

    ``origin`` and ``uavs`` (sorted by id) are what flies. The rest describes the plan
    and is always written; a file may leave it out (a hand-made plan), and then it is
    ``None``: ``objective``; ``converged`` (False: nothing was committed, never flown);
    ``rounds``; ``disagreement`` (largest relative distance of a node's copy to ``x``);
    ``x`` (ρ_q, φ_q per layer); ``gdop_m`` and its physical bound ``gdop_bound_m``;
    ``target_enu_m``, ``layer_axis``, ``error_model`` and ``layers``; ``mission`` (the
    scenario's name, JSON ``scenario``). ``commit`` is set on a node's committed copy,
    ``run`` on ``parallax plan``'s output.
    """

    origin: GeodeticOrigin
    uavs: tuple[PlanUav, ...]
    mission: str | None = None
    objective: str | None = None
    converged: bool | None = None
    rounds: int | None = None
    disagreement: float | None = None
    x: tuple[float, ...] | None = None
    gdop_m: float | None = None
    gdop_bound_m: float | None = None
    target_enu_m: tuple[float, float, float] | None = None
    layer_axis: str | tuple[float, float, float] | None = None
    error_model: str | None = None
    layers: tuple[PlanLayer, ...] | None = None
    commit: Commit | None = None
    run: RunReport | None = None

    def uav(self, uav_id: int) -> PlanUav:
        """The slot of UAV ``uav_id``; :class:`ScenarioError` (field ``uavs``) if absent."""
        for u in self.uavs:
            if u.id == uav_id:
                return u
        ids = ", ".join(str(u.id) for u in self.uavs)
        raise ScenarioError("uavs", f"no UAV with id {uav_id} (ids: {ids})")

    @property
    def uav_ids(self) -> tuple[int, ...]:
        return tuple(u.id for u in self.uavs)

    def to_json(self) -> dict[str, Any]:
        """The JSON document (fields in the documented order; ``None`` fields left out)."""
        run, doc = self.run, {}

        def put(key: str, value: Any) -> None:
            if value is not None:
                doc[key] = value

        put("scenario", self.mission)
        put("objective", self.objective)
        if run is not None:
            doc["form"], doc["transit_weight"] = run.form, run.transit_weight
        put("converged", self.converged)
        if run is not None:
            doc["status"] = run.status
        put("rounds", self.rounds)
        if run is not None:
            doc["first_converged_round"] = run.first_converged_round
            doc["commit_round"] = run.commit_round
        put("disagreement", self.disagreement)
        put("x", None if self.x is None else list(self.x))
        if run is not None:
            avg = run.x_running_average
            doc["x_running_average"] = None if avg is None else list(avg)
        put("gdop_m", self.gdop_m)
        put("gdop_bound_m", self.gdop_bound_m)
        if run is not None:
            doc["cost"] = run.cost
            doc["closest_pair_m"] = run.closest_pair_m
            doc["min_separation_m"] = run.min_separation_m
        doc.update(
            frame_json(
                self.origin, self.target_enu_m, self.layer_axis, self.error_model, self.layers
            )
        )
        doc["uavs"] = [u.to_json() for u in self.uavs]
        if run is not None:
            doc["alive"] = list(run.alive)
            doc["link_loss"], doc["seed"] = run.link_loss, run.seed
            doc["messages"], doc["wall_s"] = run.messages, run.wall_s
            if run.reference is not None:
                doc["reference"] = _reference_json(run.reference)
        if self.commit is not None:
            c = self.commit
            doc["members"] = list(c.members)
            doc["epoch"], doc["committed_by"] = c.epoch, c.committed_by
            doc["plan_digest"] = c.plan_digest
        return doc


def frame_json(
    origin: GeodeticOrigin,
    target_enu_m: Sequence[float] | None,
    layer_axis: str | Sequence[float] | None,
    error_model: str | None,
    layers: Sequence[PlanLayer] | None,
) -> dict[str, Any]:
    """The fields that place a plan: ``target_enu_m``, ``layer_axis``, ``error_model``,
    ``origin``, ``layers`` (those given, in that order)."""
    doc: dict[str, Any] = {}
    if target_enu_m is not None:
        doc["target_enu_m"] = [float(v) for v in target_enu_m]
    if layer_axis is not None:
        doc["layer_axis"] = layer_axis if isinstance(layer_axis, str) else list(layer_axis)
    if error_model is not None:
        doc["error_model"] = error_model
    doc["origin"] = {"lat_deg": origin.lat_deg, "lon_deg": origin.lon_deg, "alt_m": origin.alt_m}
    if layers is not None:
        doc["layers"] = [q.to_json() for q in layers]
    return doc


def _reference_json(ref: Reference) -> dict[str, Any]:
    return {
        "gdop_m": ref.gdop_m,
        "cost": ref.cost,
        "x": list(ref.x),
        "message": ref.message,
        "dsspa_over_reference": ref.dsspa_over_reference,
    }


# --- building -------------------------------------------------------------------------------


def layers_of(formation: fm.Formation) -> tuple[PlanLayer, ...]:
    """The plan's layers of a formation."""
    return tuple(
        PlanLayer(q.index, q.offset_m, tuple(q.uav_ids), q.rho_lo_m, q.rho_hi_m)
        for q in formation.layers
    )


def uavs_of(
    origin: GeodeticOrigin,
    formation: fm.Formation,
    positions_by_id: Mapping[int, np.ndarray],
    sigma_by_id: Mapping[int, float],
) -> tuple[PlanUav, ...]:
    """One slot per UAV, sorted by id; geodetic coordinates by pymap3d about ``origin``."""
    layer_of = {uid: layer.index for layer in formation.layers for uid in layer.uav_ids}
    out = []
    for uid in sorted(positions_by_id):
        p = np.asarray(positions_by_id[uid], float)
        lat, lon, alt = enu_to_geodetic(p, origin)
        enu = (float(p[0]), float(p[1]), float(p[2]))
        out.append(
            PlanUav(uid, layer_of[uid], enu, float(lat), float(lon), float(alt), sigma_by_id[uid])
        )
    return tuple(out)


def build_plan(
    problem: Problem,
    x: np.ndarray,
    origin: GeodeticOrigin,
    layer_axis: str | tuple[float, float, float],
    *,
    converged: bool,
    rounds: int,
    disagreement: float,
    mission: str | None = None,
    commit: Commit | None = None,
    run: RunReport | None = None,
) -> Plan:
    """The plan of decision ``x`` for ``problem``: slots by minimum-transit assignment,
    network GDOP and its bound (:meth:`Problem.gdop_and_bound_m`)."""
    positions = problem.positions(x)
    gdop_m, bound_m = problem.gdop_and_bound_m(positions)
    formation = problem.formation
    return Plan(
        origin=origin,
        uavs=uavs_of(origin, formation, positions, problem.sigma_by_id),
        mission=mission,
        objective=problem.objective,
        converged=converged,
        rounds=rounds,
        disagreement=disagreement,
        x=tuple(float(v) for v in x),
        gdop_m=gdop_m,
        gdop_bound_m=bound_m,
        target_enu_m=tuple(float(v) for v in formation.target_enu_m),  # type: ignore[arg-type]
        layer_axis=layer_axis,
        error_model=problem.error_model,
        layers=layers_of(formation),
        commit=commit,
        run=run,
    )


def plan_digest(quantised: Sequence[int]) -> str:
    """A short digest of a committed (quantised) plan, for status and comparison."""
    return hashlib.blake2b(json.dumps(list(quantised)).encode(), digest_size=8).hexdigest()


def digest_of(x: Sequence[float]) -> str:
    """:func:`plan_digest` of a committed decision vector (it is quantised exactly)."""
    return plan_digest(agreement.quantise(np.asarray(x, float)))


def store_plan(state_dir: Path, mission: str, node_id: int, plan: Plan) -> Path:
    """Write a node's plan atomically (temp file, fsync, rename); returns its path."""
    state_dir.mkdir(parents=True, exist_ok=True)
    path = state_dir / f"{mission}-uav{node_id}-plan.json"
    tmp = path.with_suffix(".json.tmp")
    with tmp.open("w", encoding="utf-8") as fh:
        json.dump(plan.to_json(), fh, indent=2)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)
    return path

"""The plan document: one typed :class:`Plan`, one writer (:meth:`Plan.to_json`), one reader
(:func:`parse_plan`), its digest, and storing/loading it.

Every producer (``parallax plan``, ``parallax check``, the onboard node) builds a
:class:`Plan` with :func:`build_plan`; every consumer (upload, preview, QGC export, a
restarted node) reads one with :func:`load_plan`. The JSON shape is documented in
docs/dsspa.md and docs/mavlink.md. A plan file needs only ``origin`` and ``uavs`` to be
flown; the other fields are read, strictly, when present.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d

from planner.config.reader import Table, convert, parse_json, read_text
from planner.core import agreement
from planner.core import formation as fm
from planner.core.frames import GeodeticOrigin, enu_to_geodetic
from planner.core.gdop import ERROR_MODELS
from planner.core.objectives import OBJECTIVES as OBJECTIVE_NAMES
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


# --- reading --------------------------------------------------------------------------------


def _origin(t: Table) -> GeodeticOrigin:
    lat = t.get("lat_deg", "float", min=-90.0, max=90.0)
    lon = t.get("lon_deg", "float", min=-180.0, max=180.0)
    origin = GeodeticOrigin(lat, lon, t.get("alt_m", "float"))
    t.done()
    return origin


def _uav(t: Table, origin: GeodeticOrigin) -> PlanUav:
    uid = t.get("id", "int")
    layer = t.get("layer", "int", min=0)
    enu_raw = t.raw("enu_m")
    if not isinstance(enu_raw, list) or len(enu_raw) != 3:
        raise ScenarioError(t.sub("enu_m"), "expected [east, north, up] in metres")
    enu = tuple(float(v) for v in t.get("enu_m", "vec3"))
    lat = t.get("lat_deg", "float", min=-90.0, max=90.0)
    lon = t.get("lon_deg", "float", min=-180.0, max=180.0)
    alt = t.get("alt_m", "float")
    sigma = t.get("sigma_rad", "float", positive=True)
    t.done()
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, origin.lat_deg, origin.lon_deg, origin.alt_m)
    off = math.dist((float(e), float(n), float(u)), enu)
    if off > SLOT_AGREEMENT_M:
        raise ScenarioError(
            t.sub("lat_deg"),
            f"lat_deg/lon_deg/alt_m are {off:.2f} m from origin + enu_m "
            f"(allowed {SLOT_AGREEMENT_M} m)",
        )
    return PlanUav(uid, layer, enu, lat, lon, alt, sigma)  # type: ignore[arg-type]


def _uavs(tables: list[Table], base: str, origin: GeodeticOrigin) -> tuple[PlanUav, ...]:
    if not tables:
        raise ScenarioError(base, "expected a non-empty list of UAV entries")
    seen: set[int] = set()
    uavs = []
    for t in tables:
        u = _uav(t, origin)
        if u.id in seen:
            raise ScenarioError(t.sub("id"), f"duplicate UAV id {u.id}")
        seen.add(u.id)
        uavs.append(u)
    return tuple(sorted(uavs, key=lambda u: u.id))


_CORE_KEYS = (
    "scenario",
    "objective",
    "converged",
    "rounds",
    "disagreement",
    "x",
    "gdop_m",
    "gdop_bound_m",
    "target_enu_m",
    "layer_axis",
    "error_model",
    "origin",
    "layers",
    "uavs",
)
_COMMIT_KEYS = ("members", "epoch", "committed_by", "plan_digest")
_RUN_KEYS = (
    "form",
    "transit_weight",
    "status",
    "first_converged_round",
    "commit_round",
    "x_running_average",
    "cost",
    "closest_pair_m",
    "min_separation_m",
    "alive",
    "link_loss",
    "seed",
    "messages",
    "wall_s",
    "reference",
)
_CHECK_KEYS = ("safe_separation_m", "baseline_m", "min_separation_m", "paper_optimum")


def _gdop(t: Table, key: str) -> float | None:
    """A GDOP figure: ≥ 0, ``Infinity`` allowed (an unobservable target)."""
    v = t.raw(key, None)
    if v is None:
        return None
    if isinstance(v, float) and v == math.inf:
        return v
    return t.get(key, "float", nonneg=True)


def _floats(t: Table, key: str, n: int | None = None) -> tuple[float, ...] | None:
    """An optional array of finite numbers (of ``n`` of them when ``n`` is given)."""
    v = t.raw(key, None)
    if v is None:
        return None
    if not isinstance(v, list) or (n is not None and len(v) != n):
        what = f"{n} numbers" if n is not None else "numbers"
        raise ScenarioError(t.sub(key), f"must be an array of {what}")
    return tuple(convert(e, "float", f"{t.sub(key)}[{i}]") for i, e in enumerate(v))


def _layers(root: Table) -> tuple[PlanLayer, ...] | None:
    if not root.has("layers"):
        root.used.add("layers")
        return None
    out = []
    for q, t in enumerate(root.tables("layers")):
        index = t.get("index", "int")
        if index != q:
            raise ScenarioError(t.sub("index"), f"must be {q} (layers in order), got {index}")
        rho_lo = t.get("rho_lo_m", "float", positive=True)
        rho_hi = t.get("rho_hi_m", "float", min=rho_lo)
        out.append(
            PlanLayer(q, t.get("offset_m", "float"), t.get("uav_ids", "ints"), rho_lo, rho_hi)
        )
        t.done()
    return tuple(out)


def _axis(root: Table) -> str | tuple[float, float, float] | None:
    v = root.raw("layer_axis", None)
    if v is None or isinstance(v, str):
        return None if v is None else root.get("layer_axis", "str", choices=("up", "east", "north"))
    vec = root.get("layer_axis", "vec3")
    return (float(vec[0]), float(vec[1]), float(vec[2]))


def _commit(root: Table) -> Commit | None:
    present = [k for k in _COMMIT_KEYS if root.has(k)]
    if not present:
        root.used.update(_COMMIT_KEYS)
        return None
    return Commit(
        members=root.get("members", "ints"),
        epoch=root.get("epoch", "int", min=0),
        committed_by=root.get("committed_by", "int"),
        plan_digest=root.get("plan_digest", "str"),
    )


def _run(root: Table, dim: int | None) -> RunReport | None:
    present = [k for k in _RUN_KEYS if k != "min_separation_m" and root.has(k)]
    if not present:
        root.used.update(_RUN_KEYS)
        return None
    ref_t = root.table("reference", required=False)
    reference = None
    if ref_t is not None:
        reference = Reference(
            gdop_m=ref_t.get("gdop_m", "float"),
            cost=ref_t.get("cost", "float"),
            x=_floats(ref_t, "x", dim) or (),
            message=ref_t.get("message", "str"),
            dsspa_over_reference=ref_t.get("dsspa_over_reference", "float"),
        )
        ref_t.done()
    return RunReport(
        form=root.get("form", "str"),
        transit_weight=root.get("transit_weight", "float", nonneg=True),
        status=root.get("status", "str"),
        first_converged_round=root.get("first_converged_round", "int"),
        commit_round=root.get("commit_round", "int"),
        x_running_average=_floats(root, "x_running_average", dim),
        cost=root.get("cost", "float"),
        closest_pair_m=root.get("closest_pair_m", "float", nonneg=True),
        min_separation_m=root.get("min_separation_m", "float", positive=True),
        alive=root.get("alive", "ints"),
        link_loss=root.get("link_loss", "float", min=0.0, max=1.0),
        seed=root.get("seed", "int"),
        messages=root.get("messages", "int", min=0),
        wall_s=root.get("wall_s", "float", nonneg=True),
        reference=reference,
    )


def _check_layers_and_uavs(plan: Plan, base: str) -> None:
    if plan.layers is None:
        return
    listed = {uid: q.index for q in plan.layers for uid in q.uav_ids}
    for k, u in enumerate(plan.uavs):
        if listed.get(u.id) != u.layer:
            raise ScenarioError(
                f"{base}[{k}].layer",
                f"UAV {u.id} is in layer {u.layer} but layers lists it in {listed.get(u.id)}",
            )
    extra = sorted(set(listed) - set(plan.uav_ids))
    if extra:
        raise ScenarioError("layers", f"lists UAVs {extra} that have no slot in uavs")


def parse_plan(data: Any, *, allow_uncommitted: bool = False) -> Plan:
    """Validate a decoded plan document (pure): ``parallax plan``'s, a node's committed copy,
    or ``parallax check``'s (its ``paper_optimum``).

    Raises:
        ScenarioError: the first problem, with its field path (``uavs[2].alt_m``,
            ``paper_optimum.uavs[0].enu_m``, ``origin.lat_deg``...); a plan marked
            ``converged: false`` unless ``allow_uncommitted``.
    """
    if not isinstance(data, dict):
        raise ScenarioError("(plan)", f"expected a JSON object, got {type(data).__name__}")
    root = Table(data, "")
    converged = root.get("converged", "bool", None)
    if converged is False and not allow_uncommitted:
        raise ScenarioError(
            "converged", "the plan was not committed (converged: false); refusing to fly it"
        )
    origin_t = root.table("origin")
    assert origin_t is not None
    origin = _origin(origin_t)
    layers = _layers(root)
    dim = None if layers is None else 2 * len(layers)
    best = root.table("paper_optimum", required=False)
    if best is not None:
        root.used.update(_CHECK_KEYS)
        root.get("min_separation_m", "float", None, positive=True)
        body, base, objective = best, "paper_optimum.uavs", "paper"
        gdop_m = _gdop(best, "gdop_m")
        best.get("closest_pair_m", "float", None, nonneg=True)
    else:
        body, base = root, "uavs"
        objective = root.get("objective", "str", None, choices=OBJECTIVE_NAMES)
        gdop_m = _gdop(root, "gdop_m")
    if not body.has("uavs"):
        raise ScenarioError("uavs", "missing (neither uavs nor paper_optimum.uavs)")
    uavs = _uavs(body.tables("uavs"), base, origin)
    x = _floats(body, "x", dim)
    if best is not None:
        best.done()
    target = root.get("target_enu_m", "vec3", None)
    plan = Plan(
        origin=origin,
        uavs=uavs,
        mission=root.get("scenario", "str", None),
        objective=objective,
        converged=converged,
        rounds=root.get("rounds", "int", None, min=0),
        disagreement=root.get("disagreement", "float", None, nonneg=True),
        x=x,
        gdop_m=gdop_m,
        gdop_bound_m=_gdop(root, "gdop_bound_m"),
        target_enu_m=None if target is None else tuple(float(v) for v in target),  # type: ignore[arg-type]
        layer_axis=_axis(root),
        error_model=root.get("error_model", "str", None, choices=ERROR_MODELS),
        layers=layers,
        commit=_commit(root),
        run=None if best is not None else _run(root, dim),
    )
    root.done()
    _check_layers_and_uavs(plan, base)
    return plan


def load_plan(path: str | Path, *, allow_uncommitted: bool = False) -> Plan:
    """Read and validate a plan JSON file (see :func:`parse_plan`)."""
    p = Path(path)
    data = parse_json(read_text(p, "plan"), "(file)")
    return parse_plan(data, allow_uncommitted=allow_uncommitted)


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

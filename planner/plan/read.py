"""Reading a plan document: the one strict reader of every producer's JSON.

:func:`parse_plan` takes the decoded document of ``parallax plan --json``, a node's
committed copy or ``parallax check --json`` (its ``paper_optimum``) and returns the typed
:class:`~planner.plan.document.Plan`; :func:`load_plan` reads the file safely first.
Every error names its field (``uavs[2].alt_m``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pymap3d

from planner.config.reader import Table, convert, parse_json, read_text
from planner.core.frames import GeodeticOrigin
from planner.core.gdop import ERROR_MODELS
from planner.core.objectives import OBJECTIVES
from planner.errors import ScenarioError
from planner.plan.document import (
    SLOT_AGREEMENT_M,
    Commit,
    Plan,
    PlanLayer,
    PlanUav,
    Reference,
    RunReport,
)
from planner.scenario import MAX_EXTENT_M, MAX_SIGMA_RAD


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
    alt = t.get("alt_m", "float", min=-MAX_EXTENT_M, max=MAX_EXTENT_M)
    sigma = t.get("sigma_rad", "float", positive=True, max=MAX_SIGMA_RAD)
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
_SWARM_KEYS = ("ok", "message", "vehicles", "timings", "traffic", "workdir")
"""The summary of ``parallax swarm --json`` around its committed plan (not read)."""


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
    if all(root.has(k) for k in ("vehicles", "timings", "workdir")):
        root.used.update(_SWARM_KEYS)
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
    slots = _slots(root, best, origin, dim)
    target = root.get("target_enu_m", "vec3", None)
    plan = Plan(
        origin=origin,
        uavs=slots.uavs,
        mission=root.get("scenario", "str", None),
        objective=slots.objective,
        converged=converged,
        rounds=root.get("rounds", "int", None, min=0),
        disagreement=root.get("disagreement", "float", None, nonneg=True),
        x=slots.x,
        gdop_m=slots.gdop_m,
        gdop_bound_m=_gdop(root, "gdop_bound_m"),
        target_enu_m=None if target is None else tuple(float(v) for v in target),  # type: ignore[arg-type]
        layer_axis=_axis(root),
        error_model=root.get("error_model", "str", None, choices=ERROR_MODELS),
        layers=layers,
        commit=_commit(root),
        run=None if best is not None else _run(root, dim),
    )
    root.done()
    _check_layers_and_uavs(plan, slots.base)
    return plan


@dataclass(frozen=True)
class _Slots:
    uavs: tuple[PlanUav, ...]
    x: tuple[float, ...] | None
    objective: str | None
    gdop_m: float | None
    base: str


def _slots(root: Table, best: Table | None, origin: GeodeticOrigin, dim: int | None) -> _Slots:
    """The slots, x, objective and GDOP: top-level, or in a check report's paper_optimum."""
    if best is None:
        body, base = root, "uavs"
        objective = root.get("objective", "str", None, choices=OBJECTIVES)
    else:
        root.used.update(_CHECK_KEYS)
        root.get("min_separation_m", "float", None, positive=True)
        best.get("closest_pair_m", "float", None, nonneg=True)
        body, base, objective = best, "paper_optimum.uavs", "paper"
    if not body.has("uavs"):
        raise ScenarioError("uavs", "missing (neither uavs nor paper_optimum.uavs)")
    slots = _Slots(
        _uavs(body.tables("uavs"), base, origin),
        _floats(body, "x", dim),
        objective,
        _gdop(body, "gdop_m"),
        base,
    )
    if best is not None:
        best.done()
    return slots


def load_plan(path: str | Path, *, allow_uncommitted: bool = False) -> Plan:
    """Read and validate a plan JSON file (see :func:`parse_plan`)."""
    p = Path(path)
    data = parse_json(read_text(p, "plan"), "(file)")
    return parse_plan(data, allow_uncommitted=allow_uncommitted)

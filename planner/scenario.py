"""Scenario files: one TOML document describing a mission, validated strictly.

``parse_scenario(text)`` is pure (text in, frozen :class:`Scenario` out);
``load_scenario(path)`` reads the file. Every problem raises
:class:`~planner.errors.ScenarioError` with the dotted path of the field and the reason;
unknown keys are errors. The format is documented in ``docs/scenarios.md``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner.core import formation as fm
from planner.core.frames import GeodeticOrigin, axis_vector, geodetic_to_enu, layer_basis
from planner.errors import GeometryError, ScenarioError

ERROR_MODELS = ("isotropic", "azel")
OBJECTIVES = ("paper", "crlb")
PAPER_FORMS = ("exact", "simplified")


@dataclass(frozen=True)
class LayerSpec:
    offset_m: float
    count: int
    uav_ids: tuple[int, ...] | None


@dataclass(frozen=True)
class UavSpec:
    id: int
    initial_enu_m: np.ndarray
    sigma_rad: float
    layer: int | None
    vehicle: str | None


@dataclass(frozen=True)
class ObjectiveSpec:
    name: str = "paper"
    form: str = "exact"
    transit_weight: float = 0.0


@dataclass(frozen=True)
class DsspaSpec:
    alpha0: float = 1.0
    max_rounds: int = 2000
    tolerance: float = 1e-7
    patience: int = 10
    estimate_sigma_m: float = 0.0
    seed: int = 0
    ack_window: int = 4


@dataclass(frozen=True)
class Outage:
    link: tuple[int, int]
    from_round: int
    to_round: int
    directed: bool = False


@dataclass(frozen=True)
class Failure:
    uav: int
    round: int


@dataclass(frozen=True)
class CommSpec:
    edges: tuple[tuple[int, int], ...]
    drop_probability: float = 0.0
    outages: tuple[Outage, ...] = ()
    failures: tuple[Failure, ...] = ()
    window: int = 10


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    origin: GeodeticOrigin
    target_enu_m: np.ndarray
    layer_axis: str | tuple[float, float, float]
    safe_separation_m: float
    baseline_m: float
    min_separation_m: float
    rho_hi_m: float
    standoff_m: float
    error_model: str
    layers: tuple[LayerSpec, ...]
    uavs: tuple[UavSpec, ...]
    objective: ObjectiveSpec = field(default_factory=ObjectiveSpec)
    dsspa: DsspaSpec = field(default_factory=DsspaSpec)
    comm: CommSpec | None = None

    @property
    def basis(self) -> np.ndarray:
        return layer_basis(self.layer_axis)

    @property
    def uav_ids(self) -> tuple[int, ...]:
        return tuple(u.id for u in self.uavs)

    def uav(self, uav_id: int) -> UavSpec:
        for u in self.uavs:
            if u.id == uav_id:
                return u
        raise KeyError(uav_id)

    def initial_positions(self) -> dict[int, np.ndarray]:
        return {u.id: u.initial_enu_m for u in self.uavs}

    def sigmas(self) -> dict[int, float]:
        return {u.id: u.sigma_rad for u in self.uavs}


# --- strict table reader -----------------------------------------------------------------


class _Table:
    """Reads one TOML table, remembering which keys were consumed."""

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, dict):
            raise ScenarioError(path, f"must be a table, got {_type_name(data)}")
        self.data = data
        self.path = path
        self.used: set[str] = set()

    def sub(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, kind: str, default: Any = ..., **kw: Any) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise ScenarioError(self.sub(key), "is required but missing")
            return default
        return _convert(self.data[key], kind, self.sub(key), **kw)

    def table(self, key: str, required: bool = True) -> _Table | None:
        self.used.add(key)
        if key not in self.data:
            if required:
                raise ScenarioError(self.sub(key), "is required but missing")
            return None
        return _Table(self.data[key], self.sub(key))

    def tables(self, key: str, required: bool = True) -> list[_Table]:
        self.used.add(key)
        if key not in self.data:
            if required:
                raise ScenarioError(self.sub(key), "is required but missing")
            return []
        items = self.data[key]
        if not isinstance(items, list):
            raise ScenarioError(
                self.sub(key), f"must be an array of tables, got {_type_name(items)}"
            )
        return [_Table(item, f"{self.sub(key)}[{i}]") for i, item in enumerate(items)]

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise ScenarioError(self.sub(unknown[0]), "unknown key")


def _type_name(v: Any) -> str:
    return {
        bool: "boolean",
        int: "integer",
        float: "float",
        str: "string",
        list: "array",
        dict: "table",
    }.get(type(v), type(v).__name__)


def _convert(v: Any, kind: str, path: str, **kw: Any) -> Any:
    if kind == "float":
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ScenarioError(path, f"must be a number, got {_type_name(v)}")
        f = float(v)
        if not math.isfinite(f):
            raise ScenarioError(path, f"must be a finite number, got {v}")
        if kw.get("positive") and f <= 0.0:
            raise ScenarioError(path, f"must be > 0, got {f}")
        if kw.get("nonneg") and f < 0.0:
            raise ScenarioError(path, f"must be ≥ 0, got {f}")
        if "max" in kw and f > kw["max"]:
            raise ScenarioError(path, f"must be ≤ {kw['max']}, got {f}")
        return f
    if kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(path, f"must be an integer, got {_type_name(v)}")
        if "min" in kw and v < kw["min"]:
            raise ScenarioError(path, f"must be ≥ {kw['min']}, got {v}")
        return v
    if kind == "str":
        if not isinstance(v, str):
            raise ScenarioError(path, f"must be a string, got {_type_name(v)}")
        choices = kw.get("choices")
        if choices and v not in choices:
            raise ScenarioError(path, f"must be one of {', '.join(choices)}, got {v!r}")
        return v
    if kind == "vec3":
        if not isinstance(v, list) or len(v) != 3:
            raise ScenarioError(path, "must be an array of 3 numbers")
        return np.array([_convert(e, "float", f"{path}[{i}]") for i, e in enumerate(v)])
    if kind == "ints":
        if not isinstance(v, list):
            raise ScenarioError(path, f"must be an array of integers, got {_type_name(v)}")
        return tuple(_convert(e, "int", f"{path}[{i}]") for i, e in enumerate(v))
    raise AssertionError(kind)


# --- parsing ----------------------------------------------------------------------------------


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(str(p), f"cannot read scenario file: {exc.strerror}") from None
    return parse_scenario(text, name=p.stem)


def parse_scenario(text: str, name: str = "scenario") -> Scenario:
    """Validate a scenario given as TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("<file>", f"not valid TOML: {exc}") from None
    root = _Table(data, "")

    mission = root.table("mission")
    assert mission is not None
    mission_name = mission.get("name", "str", name)
    description = mission.get("description", "str", "")
    origin_t = mission.table("origin")
    assert origin_t is not None
    origin = GeodeticOrigin(
        origin_t.get("lat_deg", "float", max=90.0),
        origin_t.get("lon_deg", "float", max=180.0),
        origin_t.get("alt_m", "float"),
    )
    if origin.lat_deg < -90.0:
        raise ScenarioError("mission.origin.lat_deg", f"must be ≥ -90, got {origin.lat_deg}")
    if origin.lon_deg < -180.0:
        raise ScenarioError("mission.origin.lon_deg", f"must be ≥ -180, got {origin.lon_deg}")
    origin_t.done()
    mission.done()

    target_t = root.table("target")
    assert target_t is not None
    target = _position(target_t, origin)
    target_t.done()

    form = root.table("formation")
    assert form is not None
    axis_raw = form.data.get("layer_axis", "up")
    form.used.add("layer_axis")
    if isinstance(axis_raw, str):
        layer_axis: str | tuple[float, float, float] = _convert(
            axis_raw, "str", form.sub("layer_axis"), choices=("up", "east", "north")
        )
    else:
        vec = _convert(axis_raw, "vec3", form.sub("layer_axis"))
        if np.linalg.norm(vec) < 1e-9:
            raise ScenarioError(form.sub("layer_axis"), "must not be the zero vector")
        layer_axis = (float(vec[0]), float(vec[1]), float(vec[2]))
    axis = axis_vector(layer_axis)
    safe_sep = form.get("safe_separation_m", "float", positive=True)
    baseline = form.get("baseline_m", "float", positive=True)
    if baseline >= safe_sep:
        raise ScenarioError(
            form.sub("baseline_m"),
            f"baseline l = {baseline} m must be smaller than the safe separation "
            f"ΔH = {safe_sep} m (a unit must never span two layers)",
        )
    min_sep = form.get("min_separation_m", "float", min(100.0, baseline), positive=True)
    if min_sep > baseline:
        raise ScenarioError(
            form.sub("min_separation_m"),
            f"{min_sep} m exceeds the baseline {baseline} m: adjacent UAVs are l apart",
        )
    rho_hi = form.get("rho_hi_m", "float", positive=True)
    standoff = form.get("standoff_m", "float", 0.0, nonneg=True)
    error_model = form.get("error_model", "str", "isotropic", choices=ERROR_MODELS)
    default_sigma = form.get("sigma_rad", "float", None, positive=True)

    layers: list[LayerSpec] = []
    for lt in form.tables("layers"):
        if lt.has("offset_m") == lt.has("altitude_m"):
            raise ScenarioError(lt.path, "give exactly one of offset_m or altitude_m")
        if lt.has("altitude_m"):
            if layer_axis != "up":
                raise ScenarioError(lt.sub("altitude_m"), 'altitude layers need layer_axis = "up"')
            offset = lt.get("altitude_m", "float") - origin.alt_m - float(target[2])
        else:
            offset = lt.get("offset_m", "float")
        ids = lt.get("uav_ids", "ints", None)
        count = lt.get("count", "int", None, min=1)
        if ids is None and count is None:
            raise ScenarioError(lt.path, "give count or uav_ids")
        if ids is not None and count is not None and count != len(ids):
            raise ScenarioError(lt.sub("count"), f"is {count} but uav_ids lists {len(ids)} UAVs")
        if ids is not None and not ids:
            raise ScenarioError(lt.sub("uav_ids"), "must not be empty")
        lt.done()
        layers.append(LayerSpec(offset, count if count is not None else len(ids or ()), ids))
    if not layers:
        raise ScenarioError(form.sub("layers"), "needs at least one layer")
    try:
        fm.check_layer_offsets(np.array([layer.offset_m for layer in layers]), safe_sep)
    except GeometryError as exc:
        raise ScenarioError(form.sub("layers"), str(exc)) from None
    form.done()

    uavs: list[UavSpec] = []
    seen: dict[int, str] = {}
    for ut in root.tables("uavs"):
        uid = ut.get("id", "int", min=0)
        if uid in seen:
            raise ScenarioError(ut.sub("id"), f"duplicate UAV id {uid} (also {seen[uid]})")
        seen[uid] = ut.sub("id")
        pos = _position(ut, origin)
        if default_sigma is None:
            sigma = ut.get("sigma_rad", "float", positive=True)
        else:
            sigma = ut.get("sigma_rad", "float", default_sigma, positive=True)
        layer_idx = ut.get("layer", "int", None, min=0)
        if layer_idx is not None and layer_idx >= len(layers):
            raise ScenarioError(
                ut.sub("layer"), f"is {layer_idx} but there are {len(layers)} layers"
            )
        vehicle = ut.get("vehicle", "str", None)
        ut.done()
        uavs.append(UavSpec(uid, pos, sigma, layer_idx, vehicle))
    if len(uavs) < 2:
        raise ScenarioError("uavs", f"needs at least 2 UAVs, got {len(uavs)}")
    total = sum(layer.count for layer in layers)
    if total != len(uavs):
        raise ScenarioError(
            "formation.layers",
            f"layer counts add up to {total} UAVs but the scenario lists {len(uavs)}",
        )
    for q, layer in enumerate(layers):
        for uid in layer.uav_ids or ():
            if uid not in seen:
                raise ScenarioError(f"formation.layers[{q}].uav_ids", f"UAV {uid} is not in uavs")
            u = next(u for u in uavs if u.id == uid)
            if u.layer is not None and u.layer != q:
                raise ScenarioError(
                    f"formation.layers[{q}].uav_ids",
                    f"UAV {uid} is listed in layer {q} but its own entry says layer {u.layer}",
                )
    dup = [i for q, layer in enumerate(layers) for i in (layer.uav_ids or ())]
    if len(dup) != len(set(dup)):
        raise ScenarioError("formation.layers", "a UAV is listed in more than one layer")

    objective = _objective(root.table("objective", required=False))
    dsspa = _dsspa(root.table("dsspa", required=False))
    comm = _comm(root.table("comm", required=False), set(seen))
    root.done()

    scenario = Scenario(
        name=mission_name,
        description=description,
        origin=origin,
        target_enu_m=target,
        layer_axis=layer_axis,
        safe_separation_m=safe_sep,
        baseline_m=baseline,
        min_separation_m=min_sep,
        rho_hi_m=rho_hi,
        standoff_m=standoff,
        error_model=error_model,
        layers=tuple(layers),
        uavs=tuple(uavs),
        objective=objective,
        dsspa=dsspa,
        comm=comm,
    )
    del axis
    build_formation(scenario)  # geometry checks: reachable layers, bounds
    return scenario


def _position(t: _Table, origin: GeodeticOrigin) -> np.ndarray:
    geo = [k for k in ("lat_deg", "lon_deg", "alt_m") if t.has(k)]
    if t.has("enu_m") and geo:
        raise ScenarioError(t.path, "give either enu_m or lat_deg/lon_deg/alt_m, not both")
    if t.has("enu_m"):
        return t.get("enu_m", "vec3")
    if not geo:
        raise ScenarioError(t.sub("enu_m"), "is required (or lat_deg, lon_deg and alt_m)")
    lat = t.get("lat_deg", "float", max=90.0)
    lon = t.get("lon_deg", "float", max=180.0)
    alt = t.get("alt_m", "float")
    return geodetic_to_enu(lat, lon, alt, origin)


def _objective(t: _Table | None) -> ObjectiveSpec:
    if t is None:
        return ObjectiveSpec()
    spec = ObjectiveSpec(
        name=t.get("name", "str", "paper", choices=OBJECTIVES),
        form=t.get("form", "str", "exact", choices=PAPER_FORMS),
        transit_weight=t.get("transit_weight", "float", 0.0, nonneg=True),
    )
    t.done()
    return spec


def _dsspa(t: _Table | None) -> DsspaSpec:
    if t is None:
        return DsspaSpec()
    spec = DsspaSpec(
        alpha0=t.get("alpha0", "float", DsspaSpec.alpha0, positive=True),
        max_rounds=t.get("max_rounds", "int", DsspaSpec.max_rounds, min=1),
        tolerance=t.get("tolerance", "float", DsspaSpec.tolerance, positive=True),
        patience=t.get("patience", "int", DsspaSpec.patience, min=1),
        estimate_sigma_m=t.get("estimate_sigma_m", "float", 0.0, nonneg=True),
        seed=t.get("seed", "int", 0, min=0),
        ack_window=t.get("ack_window", "int", DsspaSpec.ack_window, min=1),
    )
    t.done()
    return spec


def _comm(t: _Table | None, ids: set[int]) -> CommSpec | None:
    if t is None:
        return None
    raw_edges = t.data.get("edges")
    t.used.add("edges")
    if not isinstance(raw_edges, list) or not raw_edges:
        raise ScenarioError(t.sub("edges"), "must be a non-empty array of [a, b] UAV id pairs")
    edges: list[tuple[int, int]] = []
    for k, e in enumerate(raw_edges):
        pair = _convert(e, "ints", f"{t.sub('edges')}[{k}]")
        if len(pair) != 2 or pair[0] == pair[1]:
            raise ScenarioError(f"{t.sub('edges')}[{k}]", "must be two different UAV ids")
        for uid in pair:
            if uid not in ids:
                raise ScenarioError(f"{t.sub('edges')}[{k}]", f"UAV {uid} is not in uavs")
        edges.append((min(pair), max(pair)))
    outages = []
    for ot in t.tables("outages", required=False):
        link = ot.get("link", "ints")
        if len(link) != 2 or link[0] not in ids or link[1] not in ids:
            raise ScenarioError(ot.sub("link"), "must be two UAV ids of the scenario")
        a = ot.get("from_round", "int", min=0)
        b = ot.get("to_round", "int", min=0)
        if b <= a:
            raise ScenarioError(ot.sub("to_round"), f"must be > from_round ({a}), got {b}")
        directed = ot.data.get("directed", False)
        ot.used.add("directed")
        if not isinstance(directed, bool):
            raise ScenarioError(
                ot.sub("directed"), f"must be a boolean, got {_type_name(directed)}"
            )
        ot.done()
        outages.append(Outage((link[0], link[1]), a, b, directed))
    failures = []
    for ft in t.tables("failures", required=False):
        uid = ft.get("uav", "int")
        if uid not in ids:
            raise ScenarioError(ft.sub("uav"), f"UAV {uid} is not in uavs")
        failures.append(Failure(uid, ft.get("round", "int", min=0)))
        ft.done()
    spec = CommSpec(
        edges=tuple(sorted(set(edges))),
        drop_probability=t.get("drop_probability", "float", 0.0, nonneg=True, max=0.95),
        outages=tuple(outages),
        failures=tuple(failures),
        window=t.get("window", "int", 10, min=1),
    )
    t.done()
    return spec


# --- from scenario to formation -------------------------------------------------------------


def build_formation(scenario: Scenario) -> fm.Formation:
    """Assign UAVs to layers (exact minimum climb) and compute each layer's radius bounds."""
    basis = scenario.basis
    offsets = np.array([layer.offset_m for layer in scenario.layers])
    fixed: dict[int, int] = {}
    for row, u in enumerate(scenario.uavs):
        if u.layer is not None:
            fixed[row] = u.layer
        for q, layer in enumerate(scenario.layers):
            if layer.uav_ids and u.id in layer.uav_ids:
                fixed[row] = q
    positions = np.array([u.initial_enu_m for u in scenario.uavs])
    try:
        assignment = fm.assign_layers(
            positions,
            scenario.target_enu_m,
            basis,
            offsets,
            [layer.count for layer in scenario.layers],
            fixed,
        )
    except GeometryError as exc:
        raise ScenarioError("formation.layers", str(exc)) from None
    layers = []
    for q, spec in enumerate(scenario.layers):
        ids = tuple(u.id for row, u in enumerate(scenario.uavs) if assignment[row] == q)
        if spec.uav_ids:
            ids = tuple(spec.uav_ids)
        rho_lo = max(
            fm.nonoverlap_bound(len(ids), scenario.baseline_m),
            fm.standoff_bound(spec.offset_m, scenario.standoff_m),
        )
        if rho_lo > scenario.rho_hi_m:
            raise ScenarioError(
                f"formation.layers[{q}]",
                f"cannot hold its {len(ids)} UAVs: the ring needs ρ ≥ {rho_lo:.2f} m but "
                f"formation.rho_hi_m is {scenario.rho_hi_m} m",
            )
        layers.append(fm.Layer(q, spec.offset_m, ids, rho_lo, scenario.rho_hi_m))
    return fm.Formation(scenario.target_enu_m, basis, scenario.baseline_m, tuple(layers))


# --- re-planning without lost members ---------------------------------------------------------


def without_uavs(scenario: Scenario, lost: set[int] | frozenset[int]) -> Scenario:
    """The scenario of the formation that remains when the UAVs in ``lost`` are gone.

    Each lost UAV leaves its layer (a layer left empty is dropped), the communication graph
    keeps the links among the survivors and, if that splits it, joins consecutive pieces
    by the link between their smallest ids, so that the survivors can still agree.
    Deterministic: every survivor computes the same scenario.
    """
    lost = frozenset(lost) & frozenset(scenario.uav_ids)
    if not lost:
        return scenario
    formation = build_formation(scenario)
    layers: list[LayerSpec] = []
    for spec, layer in zip(scenario.layers, formation.layers, strict=True):
        ids = tuple(i for i in layer.uav_ids if i not in lost)
        if ids:
            layers.append(LayerSpec(spec.offset_m, len(ids), ids))
    survivors = tuple(u for u in scenario.uavs if u.id not in lost)
    layer_of = {i: q for q, spec in enumerate(layers) for i in spec.uav_ids or ()}
    uavs = tuple(
        UavSpec(u.id, u.initial_enu_m, u.sigma_rad, layer_of[u.id], u.vehicle) for u in survivors
    )
    comm = scenario.comm
    if comm is not None:
        alive = sorted(u.id for u in survivors)
        edges = {e for e in comm.edges if e[0] not in lost and e[1] not in lost}
        edges |= _reconnect(alive, edges)
        comm = CommSpec(
            edges=tuple(sorted(edges)),
            drop_probability=comm.drop_probability,
            outages=tuple(o for o in comm.outages if not set(o.link) & lost),
            failures=tuple(f for f in comm.failures if f.uav not in lost),
            window=comm.window,
        )
    remaining = Scenario(
        **{**scenario.__dict__, "layers": tuple(layers), "uavs": uavs, "comm": comm}
    )
    build_formation(remaining)
    return remaining


def _reconnect(nodes: list[int], edges: set[tuple[int, int]]) -> set[tuple[int, int]]:
    """Edges joining the connected pieces of (nodes, edges), smallest ids first."""
    parent = {i: i for i in nodes}

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in edges:
        parent[find(a)] = find(b)
    pieces = sorted({min(j for j in nodes if find(j) == find(i)) for i in nodes})
    return {(pieces[k], pieces[k + 1]) for k in range(len(pieces) - 1)}

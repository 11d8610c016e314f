"""Scenario files: one TOML document describing a mission, validated strictly.

``parse_scenario(text)`` is pure (text in, frozen :class:`Scenario` out);
``load_scenario(path)`` reads the file. Every problem raises
:class:`~planner.errors.ScenarioError` with the dotted path of the field and the reason;
unknown keys are errors. The format is documented in ``docs/scenarios.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planner.config.localisation import LocalisationSpec, parse_localisation
from planner.config.reader import Table, convert, parse_toml, read_text
from planner.config.settings import (
    CommSpec,
    DsspaSpec,
    Failure,
    ObjectiveSpec,
    Outage,
    parse_comm,
    parse_dsspa,
    parse_objective,
)
from planner.core import formation as fm
from planner.core.frames import GeodeticOrigin, axis_vector, geodetic_to_enu, layer_basis
from planner.core.gdop import ERROR_MODELS
from planner.core.objectives import OBJECTIVES, PAPER_FORMS
from planner.errors import GeometryError, ScenarioError

__all__ = [  # the section specs of planner.config.settings are read from here too
    "MAX_EXTENT_M",
    "MAX_SIGMA_RAD",
    "OBJECTIVES",
    "PAPER_FORMS",
    "CommSpec",
    "DsspaSpec",
    "Failure",
    "LayerSpec",
    "ObjectiveSpec",
    "Outage",
    "Scenario",
    "UavSpec",
    "build_formation",
    "load_scenario",
    "parse_scenario",
]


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
    localisation: LocalisationSpec | None = None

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


# --- parsing ----------------------------------------------------------------------------------

MAX_EXTENT_M = 1.0e6
"""Largest distance or coordinate a scenario may give (1000 km from the origin): the
flat ENU model and the bearing geometry mean nothing beyond it, and squared distances
of larger numbers overflow."""
MAX_SIGMA_RAD = 1.0
"""Largest bearing error a scenario may give (about 57°)."""


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    p = Path(path)
    return parse_scenario(read_text(p, "scenario file"), name=p.stem)


def parse_scenario(text: str, name: str = "scenario") -> Scenario:
    """Validate a scenario given as TOML text."""
    root = Table(parse_toml(text, "<file>"), "")
    mission_name, description, origin = _mission(_required(root, "mission"), name)
    target_t = _required(root, "target")
    target = _position(target_t, origin)
    target_t.done()
    form = _formation(_required(root, "formation"), origin, target)
    uavs = _uavs(root, form, origin)
    _check_listed(form.layers, uavs)
    objective = parse_objective(root.table("objective", required=False))
    dsspa = parse_dsspa(root.table("dsspa", required=False))
    comm = parse_comm(root.table("comm", required=False), {u.id for u in uavs})
    localisation = parse_localisation(root.table("localisation", required=False))
    root.done()
    scenario = Scenario(
        name=mission_name,
        description=description,
        origin=origin,
        target_enu_m=target,
        layer_axis=form.layer_axis,
        safe_separation_m=form.safe_separation_m,
        baseline_m=form.baseline_m,
        min_separation_m=form.min_separation_m,
        rho_hi_m=form.rho_hi_m,
        standoff_m=form.standoff_m,
        error_model=form.error_model,
        layers=form.layers,
        uavs=uavs,
        objective=objective,
        dsspa=dsspa,
        comm=comm,
        localisation=localisation,
    )
    build_formation(scenario)  # geometry checks: reachable layers, bounds
    return scenario


def _required(t: Table, key: str) -> Table:
    sub = t.table(key)
    assert sub is not None
    return sub


def _mission(mission: Table, name: str) -> tuple[str, str, GeodeticOrigin]:
    mission_name = mission.get("name", "str", name)
    description = mission.get("description", "str", "")
    origin_t = _required(mission, "origin")
    origin = GeodeticOrigin(
        origin_t.get("lat_deg", "float", min=-90.0, max=90.0),
        origin_t.get("lon_deg", "float", min=-180.0, max=180.0),
        origin_t.get("alt_m", "float", min=-MAX_EXTENT_M, max=MAX_EXTENT_M),
    )
    origin_t.done()
    mission.done()
    return mission_name, description, origin


@dataclass(frozen=True)
class _FormationFields:
    layer_axis: str | tuple[float, float, float]
    safe_separation_m: float
    baseline_m: float
    min_separation_m: float
    rho_hi_m: float
    standoff_m: float
    error_model: str
    default_sigma: float | None
    layers: tuple[LayerSpec, ...]


def _layer_axis(form: Table) -> str | tuple[float, float, float]:
    axis_raw = form.raw("layer_axis", "up")
    if isinstance(axis_raw, str):
        return convert(axis_raw, "str", form.sub("layer_axis"), choices=("up", "east", "north"))
    vec = convert(axis_raw, "vec3", form.sub("layer_axis"))
    if np.linalg.norm(vec) < 1e-9:
        raise ScenarioError(form.sub("layer_axis"), "must not be the zero vector")
    layer_axis = (float(vec[0]), float(vec[1]), float(vec[2]))
    axis_vector(layer_axis)
    return layer_axis


def _formation(form: Table, origin: GeodeticOrigin, target: np.ndarray) -> _FormationFields:
    layer_axis = _layer_axis(form)
    safe_sep = form.get("safe_separation_m", "float", positive=True, max=MAX_EXTENT_M)
    baseline = form.get("baseline_m", "float", positive=True, max=MAX_EXTENT_M)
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
    fields = dict(
        layer_axis=layer_axis,
        safe_separation_m=safe_sep,
        baseline_m=baseline,
        min_separation_m=min_sep,
        rho_hi_m=form.get("rho_hi_m", "float", positive=True, max=MAX_EXTENT_M),
        standoff_m=form.get("standoff_m", "float", 0.0, nonneg=True, max=MAX_EXTENT_M),
        error_model=form.get("error_model", "str", "isotropic", choices=ERROR_MODELS),
        default_sigma=form.get("sigma_rad", "float", None, positive=True, max=MAX_SIGMA_RAD),
    )
    layers = tuple(_layer(lt, layer_axis, origin, target) for lt in form.tables("layers"))
    if not layers:
        raise ScenarioError(form.sub("layers"), "needs at least one layer")
    try:
        fm.check_layer_offsets(np.array([layer.offset_m for layer in layers]), safe_sep)
    except GeometryError as exc:
        raise ScenarioError(form.sub("layers"), str(exc)) from None
    form.done()
    return _FormationFields(layers=layers, **fields)  # type: ignore[arg-type]


def _layer(
    lt: Table,
    layer_axis: str | tuple[float, float, float],
    origin: GeodeticOrigin,
    target: np.ndarray,
) -> LayerSpec:
    if lt.has("offset_m") == lt.has("altitude_m"):
        raise ScenarioError(lt.path, "give exactly one of offset_m or altitude_m")
    if lt.has("altitude_m"):
        if layer_axis != "up":
            raise ScenarioError(lt.sub("altitude_m"), 'altitude layers need layer_axis = "up"')
        altitude = lt.get("altitude_m", "float", min=-MAX_EXTENT_M, max=MAX_EXTENT_M)
        offset = altitude - origin.alt_m - float(target[2])
    else:
        offset = lt.get("offset_m", "float", min=-MAX_EXTENT_M, max=MAX_EXTENT_M)
    ids = lt.get("uav_ids", "ints", None)
    count = lt.get("count", "int", None, min=1)
    if ids is None and count is None:
        raise ScenarioError(lt.path, "give count or uav_ids")
    if ids is not None and count is not None and count != len(ids):
        raise ScenarioError(lt.sub("count"), f"is {count} but uav_ids lists {len(ids)} UAVs")
    if ids is not None and not ids:
        raise ScenarioError(lt.sub("uav_ids"), "must not be empty")
    lt.done()
    return LayerSpec(offset, count if count is not None else len(ids or ()), ids)


def _uavs(root: Table, form: _FormationFields, origin: GeodeticOrigin) -> tuple[UavSpec, ...]:
    uavs: list[UavSpec] = []
    seen: dict[int, str] = {}
    n_layers = len(form.layers)
    for ut in root.tables("uavs"):
        uid = ut.get("id", "int", min=0)
        if uid in seen:
            raise ScenarioError(ut.sub("id"), f"duplicate UAV id {uid} (also {seen[uid]})")
        seen[uid] = ut.sub("id")
        pos = _position(ut, origin)
        if form.default_sigma is None:
            sigma = ut.get("sigma_rad", "float", positive=True, max=MAX_SIGMA_RAD)
        else:
            sigma = ut.get(
                "sigma_rad", "float", form.default_sigma, positive=True, max=MAX_SIGMA_RAD
            )
        layer_idx = ut.get("layer", "int", None, min=0)
        if layer_idx is not None and layer_idx >= n_layers:
            raise ScenarioError(ut.sub("layer"), f"is {layer_idx} but there are {n_layers} layers")
        vehicle = ut.get("vehicle", "str", None)
        ut.done()
        uavs.append(UavSpec(uid, pos, sigma, layer_idx, vehicle))
    if len(uavs) < 2:
        raise ScenarioError("uavs", f"needs at least 2 UAVs, got {len(uavs)}")
    total = sum(layer.count for layer in form.layers)
    if total != len(uavs):
        raise ScenarioError(
            "formation.layers",
            f"layer counts add up to {total} UAVs but the scenario lists {len(uavs)}",
        )
    return tuple(uavs)


def _check_listed(layers: tuple[LayerSpec, ...], uavs: tuple[UavSpec, ...]) -> None:
    """The UAVs that layers list exist, agree with their own entries, once each."""
    by_id = {u.id: u for u in uavs}
    for q, layer in enumerate(layers):
        for uid in layer.uav_ids or ():
            if uid not in by_id:
                raise ScenarioError(f"formation.layers[{q}].uav_ids", f"UAV {uid} is not in uavs")
            u = by_id[uid]
            if u.layer is not None and u.layer != q:
                raise ScenarioError(
                    f"formation.layers[{q}].uav_ids",
                    f"UAV {uid} is listed in layer {q} but its own entry says layer {u.layer}",
                )
    dup = [i for layer in layers for i in (layer.uav_ids or ())]
    if len(dup) != len(set(dup)):
        raise ScenarioError("formation.layers", "a UAV is listed in more than one layer")


def _position(t: Table, origin: GeodeticOrigin) -> np.ndarray:
    geo = [k for k in ("lat_deg", "lon_deg", "alt_m") if t.has(k)]
    if t.has("enu_m") and geo:
        raise ScenarioError(t.path, "give either enu_m or lat_deg/lon_deg/alt_m, not both")
    if t.has("enu_m"):
        return _near(t.get("enu_m", "vec3"), t.sub("enu_m"))
    if not geo:
        raise ScenarioError(t.sub("enu_m"), "is required (or lat_deg, lon_deg and alt_m)")
    lat = t.get("lat_deg", "float", min=-90.0, max=90.0)
    lon = t.get("lon_deg", "float", min=-180.0, max=180.0)
    alt = t.get("alt_m", "float", min=-MAX_EXTENT_M, max=MAX_EXTENT_M)
    return _near(geodetic_to_enu(lat, lon, alt, origin), t.sub("lat_deg"))


def _near(enu: np.ndarray, path: str) -> np.ndarray:
    """``enu`` if within :data:`MAX_EXTENT_M` of the origin."""
    dist = float(np.max(np.abs(enu)))
    if not dist <= MAX_EXTENT_M:
        raise ScenarioError(
            path, f"is {dist:.3g} m from the origin; positions must be within {MAX_EXTENT_M:.0f} m"
        )
    return enu


# --- the scenario's geometry ----------------------------------------------------------------


def build_formation(scenario: Scenario) -> fm.Formation:
    """The scenario's layered formation (:func:`planner.core.formation.build_formation`):
    UAVs assigned to layers by exact minimum climb, each layer's radius bounds; errors
    name the scenario's fields."""
    fixed: dict[int, int] = {}
    for row, u in enumerate(scenario.uavs):
        if u.layer is not None:
            fixed[row] = u.layer
        for q, layer in enumerate(scenario.layers):
            if layer.uav_ids and u.id in layer.uav_ids:
                fixed[row] = q
    try:
        return fm.build_formation(
            scenario.target_enu_m,
            scenario.basis,
            scenario.baseline_m,
            [fm.LayerPlan(lay.offset_m, lay.count, lay.uav_ids) for lay in scenario.layers],
            scenario.uav_ids,
            np.array([u.initial_enu_m for u in scenario.uavs]),
            fixed,
            standoff_m=scenario.standoff_m,
            rho_hi_m=scenario.rho_hi_m,
        )
    except fm.RingTooSmallError as exc:
        raise ScenarioError(
            f"formation.layers[{exc.layer}]",
            f"cannot hold its {exc.size} UAVs: the ring needs ρ ≥ {exc.rho_lo_m:.2f} m but "
            f"formation.rho_hi_m is {exc.rho_hi_m} m",
        ) from None
    except GeometryError as exc:
        raise ScenarioError("formation.layers", str(exc)) from None

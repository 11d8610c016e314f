"""The page's data: a plan (and, where known, the scenario and the vehicles) turned into
JSON with degrees for the map, heights above the origin and AMSL for the side view.

:func:`formation_view` is pure; the server sends it once per plan.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from planner.apps import geometry as geo
from planner.core.frames import GeodeticOrigin, enu_to_geodetic, geodetic_to_enu
from planner.plan.document import Plan
from planner.scenario import Scenario


def _geo(enu: np.ndarray, plan: Plan) -> dict[str, float]:
    lat, lon, alt = enu_to_geodetic(np.asarray(enu, float), plan.origin)
    return {"lat": float(lat), "lon": float(lon), "alt_amsl_m": float(alt)}


def _latlon(points_enu: np.ndarray, plan: Plan) -> list[list[float]]:
    out = []
    for p in points_enu:
        lat, lon, _ = enu_to_geodetic(np.asarray(p, float), plan.origin)
        out.append([round(float(lat), 8), round(float(lon), 8)])
    return out


def _finite(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


def starts_of(
    plan: Plan, scenario: Scenario | None, vehicles: Mapping[int, Any] | None = None
) -> dict[int, np.ndarray]:
    """Where each UAV starts its transit (ENU m): its vehicle's reported position where
    known, else the scenario's start position."""
    starts: dict[int, np.ndarray] = {}
    if scenario is not None:
        for u in scenario.uavs:
            starts[u.id] = np.asarray(u.initial_enu_m, float)
    for uid, state in (vehicles or {}).items():
        pos = (state or {}).get("position") if isinstance(state, dict) else None
        if isinstance(pos, dict) and _valid_fix(pos):
            starts[uid] = geodetic_to_enu(
                float(pos["lat_deg"]), float(pos["lon_deg"]), float(pos["alt_amsl_m"]), plan.origin
            )
    return starts


def _valid_fix(pos: Mapping[str, Any]) -> bool:
    try:
        lat, lon, alt = float(pos["lat_deg"]), float(pos["lon_deg"]), float(pos["alt_amsl_m"])
    except (KeyError, TypeError, ValueError):
        return False
    return all(map(math.isfinite, (lat, lon, alt))) and (lat, lon) != (0.0, 0.0)


def _ellipse(plan: Plan) -> dict[str, Any] | None:
    ell = geo.error_ellipse(plan)
    if ell is None or plan.target_enu_m is None:
        return None
    target = np.array(plan.target_enu_m)
    pts = ell.points_en(target[:2])
    pts3 = np.column_stack([pts, np.full(len(pts), target[2])])
    return {
        "semi_major_m": ell.semi_major_m,
        "semi_minor_m": ell.semi_minor_m,
        "angle_deg_from_east": math.degrees(ell.angle_rad),
        "rms_3d_m": ell.rms_3d_m,
        "points": _latlon(pts3, plan),
    }


def _layers(plan: Plan) -> list[dict[str, Any]]:
    radii = geo.ring_radii(plan)
    n = geo.axis_of(plan)
    target = np.array(plan.target_enu_m if plan.target_enu_m is not None else (0.0, 0.0, 0.0))
    out = []
    for q in sorted({u.layer for u in plan.uavs}):
        ids = [u.id for u in plan.uavs if u.layer == q]
        offset = next((lay.offset_m for lay in plan.layers or () if lay.index == q), None)
        rho = radii.get(q)
        ring = [] if rho is None else _latlon(geo.ring_points(plan, q, rho), plan)
        height = None if offset is None else float(target @ n + offset)
        out.append(
            {
                "index": q,
                "uav_ids": ids,
                "offset_m": offset,
                "height_m": height,
                "alt_amsl_m": None if height is None else plan.origin.alt_m + height,
                "rho_m": rho,
                "ring": ring,
            }
        )
    return out


def formation_view(
    plan: Plan, scenario: Scenario | None = None, vehicles: Mapping[int, Any] | None = None
) -> dict[str, Any]:
    """The page's picture of ``plan``: target, error ellipse, layers and rings, and per UAV
    its slot, start, transit path and side-view coordinates (see docs/preview.md)."""
    starts = starts_of(plan, scenario, vehicles)
    paths = geo.transit_paths(plan, starts)
    side = geo.side_coordinates(plan) if plan.target_enu_m is not None else None
    uavs = []
    for k, u in enumerate(plan.uavs):
        path = paths.get(u.id)
        uavs.append(
            {
                "id": u.id,
                "layer": u.layer,
                "slot": {"lat": u.lat_deg, "lon": u.lon_deg, "alt_amsl_m": u.alt_m},
                "enu_m": list(u.enu_m),
                "start": None if u.id not in starts else _geo(starts[u.id], plan),
                "transit": [] if path is None else [_geo(p, plan) for p in path],
                "side_m": None if side is None else float(side[k, 0]),
                "height_m": None if side is None else float(side[k, 1]),
            }
        )
    target = None
    if plan.target_enu_m is not None:
        target = {**_geo(np.array(plan.target_enu_m), plan), "enu_m": list(plan.target_enu_m)}
    axis = plan.layer_axis
    return {
        "mission": plan.mission or (scenario.name if scenario is not None else None),
        "objective": plan.objective,
        "error_model": plan.error_model,
        "layer_axis": axis if isinstance(axis, str) or axis is None else list(axis),
        "origin": {
            "lat": plan.origin.lat_deg,
            "lon": plan.origin.lon_deg,
            "alt_amsl_m": plan.origin.alt_m,
        },
        "gdop_m": _finite(plan.gdop_m),
        "gdop_bound_m": _finite(plan.gdop_bound_m),
        "digest": plan.commit.plan_digest if plan.commit is not None else None,
        "target": target,
        "ellipse": _ellipse(plan),
        "layers": _layers(plan),
        "uavs": uavs,
        "min_separation_m": None if scenario is None else scenario.min_separation_m,
        **_side_labels(plan),
    }


_SIDE = {
    "up": ("East of the target", "height above the origin", "seen from the South"),
    "east": ("North of the target", "East of the origin", "seen from the West"),
    "north": ("Up from the target", "North of the origin", "seen from the East"),
}


def _side_labels(plan: Plan) -> dict[str, Any]:
    axis = plan.layer_axis if isinstance(plan.layer_axis, str) else None
    across, height, title = _SIDE.get(
        axis or "", ("e1 from the target", "along the layer axis", "")
    )
    target_h = None
    if plan.target_enu_m is not None:
        target_h = float(np.array(plan.target_enu_m) @ geo.axis_of(plan))
    return {
        "side_axis_label": across,
        "height_label": height,
        "side_title": title or "across the layer axis",
        "target_height_m": target_h,
    }


def scenario_frame(scenario: Scenario) -> dict[str, Any]:
    """What the map shows before a plan is known: the target and every UAV's start."""
    origin = scenario.origin

    def where(enu: np.ndarray) -> dict[str, float]:
        lat, lon, alt = enu_to_geodetic(np.asarray(enu, float), origin)
        return {"lat": float(lat), "lon": float(lon), "alt_amsl_m": float(alt)}

    return {
        "target": where(scenario.target_enu_m),
        "starts": [{"id": u.id, **where(u.initial_enu_m)} for u in scenario.uavs],
    }


def emitter_view(field: Mapping[str, Any], origin: GeodeticOrigin) -> dict[str, Any] | None:
    """The closed loop's estimate from a node's status ``emitter`` field: centre, 1-σ
    ellipse (East–North) as latitude/longitude points, √trace; None if unusable."""
    enu, cov = field.get("enu_m"), field.get("cov_m2")
    if not (isinstance(enu, list) and len(enu) == 3 and isinstance(cov, list) and len(cov) == 9):
        return None
    try:
        centre = np.array(enu, float)
        p = np.array(cov, float).reshape(3, 3)
    except (TypeError, ValueError):
        return None
    if not (np.all(np.isfinite(centre)) and np.all(np.isfinite(p))):
        return None
    ell = geo.ellipse_of(0.5 * (p + p.T))
    en = ell.points_en(centre[:2])
    pts = np.column_stack([en, np.full(len(en), centre[2])])
    lat, lon, alt = enu_to_geodetic(centre, origin)
    lats, lons, _ = enu_to_geodetic(pts, origin)
    return {
        "lat": float(lat),
        "lon": float(lon),
        "alt_amsl_m": float(alt),
        "points": [[float(a), float(b)] for a, b in zip(lats, lons, strict=True)],
        "semi_major_m": ell.semi_major_m,
        "semi_minor_m": ell.semi_minor_m,
        "sqrt_trace_m": ell.rms_3d_m,
        "bearings": field.get("bearings") if isinstance(field.get("bearings"), int) else None,
    }

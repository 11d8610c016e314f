"""The JSON shapes shared by ``parallax check``, ``parallax plan`` and the services.

A plan's UAV entry: ``id``, ``layer``, ``enu_m`` [E, N, U], ``lat_deg``, ``lon_deg``,
``alt_m`` (same datum as the origin, metres AMSL in the shipped scenarios), ``sigma_rad``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.core import formation as fm
from planner.core import gdop
from planner.core.frames import enu_to_geodetic
from planner.scenario import Scenario


def origin_json(scenario: Scenario) -> dict[str, float]:
    o = scenario.origin
    return {"lat_deg": o.lat_deg, "lon_deg": o.lon_deg, "alt_m": o.alt_m}


def scenario_json(scenario: Scenario, formation: fm.Formation) -> dict[str, Any]:
    """The scenario fields every plan document carries (check, plan, node, swarm)."""
    axis = scenario.layer_axis
    return {
        "target_enu_m": [float(v) for v in scenario.target_enu_m],
        "layer_axis": axis if isinstance(axis, str) else list(axis),
        "error_model": scenario.error_model,
        "origin": origin_json(scenario),
        "layers": layers_json(formation),
    }


def layers_json(formation: fm.Formation) -> list[dict[str, Any]]:
    return [
        {
            "index": layer.index,
            "offset_m": layer.offset_m,
            "uav_ids": list(layer.uav_ids),
            "rho_lo_m": layer.rho_lo_m,
            "rho_hi_m": layer.rho_hi_m,
        }
        for layer in formation.layers
    ]


def uavs_json(
    scenario: Scenario, formation: fm.Formation, positions_by_id: dict[int, np.ndarray]
) -> list[dict[str, Any]]:
    """One entry per UAV, sorted by id."""
    layer_of = {uid: layer.index for layer in formation.layers for uid in layer.uav_ids}
    out = []
    for uid in sorted(positions_by_id):
        p = np.asarray(positions_by_id[uid], float)
        lat, lon, alt = enu_to_geodetic(p, scenario.origin)
        out.append(
            {
                "id": uid,
                "layer": layer_of[uid],
                "enu_m": [float(v) for v in p],
                "lat_deg": float(lat),
                "lon_deg": float(lon),
                "alt_m": float(alt),
                "sigma_rad": scenario.uav(uid).sigma_rad,
            }
        )
    return out


def plan_gdop(scenario: Scenario, positions_by_id: dict[int, np.ndarray]) -> tuple[float, float]:
    """(network GDOP, physical lower bound) in metres for positions keyed by UAV id."""
    ids = sorted(positions_by_id)
    pos = np.array([positions_by_id[i] for i in ids])
    sig = np.array([scenario.uav(i).sigma_rad for i in ids])
    axis = scenario.basis[:, 2]
    return (
        gdop.network_gdop(pos, scenario.target_enu_m, sig, scenario.error_model, axis),
        gdop.gdop_bound(pos, scenario.target_enu_m, sig, scenario.error_model, axis),
    )

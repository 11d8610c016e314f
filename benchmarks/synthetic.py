"""Synthetic formations for the benchmarks: N UAVs in equal layers, a connected mesh.

``synthetic_toml(n)`` is scenario text parsed by :mod:`planner.scenario`: layers of
max(10, N/10) UAVs (10 layers from 100 UAVs on: the message size is the same at every
N), 1.5 km apart along the first axis from 25 km, UAVs scattered near a ring of 1.3 ρ_lo,
σ = 0.01 rad, and a mesh in which every UAV hears its two ring neighbours, two seeded
random UAVs of its layer and the UAV at the same angular position in the next layer.
N = 6, 9 and 19 are the paper's scenarios.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from planner.scenario import Scenario, load_scenario, parse_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
PAPER = {6: "paper-exp1", 9: "paper-exp2", 19: "paper-exp3"}


def synthetic_toml(n: int, *, per_layer: int | None = None, seed: int = 0) -> str:
    """TOML text of a synthetic n-UAV scenario (see the module doc)."""
    per = per_layer or max(10, n // 10)
    counts = [per] * (n // per) + ([n % per] if n % per else [])
    if counts[-1] < 3 and len(counts) > 1:
        counts[-2] += counts.pop()
    rng = np.random.default_rng(seed)
    base = 1000.0
    target = np.array([10000.0, 10000.0, 10000.0])
    rho_lo = [base / (2.0 * math.sin(math.pi / c)) if c > 2 else base / 2 for c in counts]
    rho_hi = 1.6 * max(rho_lo) + 2000.0
    lines = [
        "[mission]",
        f'name = "synthetic-{n}"',
        f'description = "Synthetic benchmark: {n} UAVs in {len(counts)} layers 1.5 km apart."',
        "origin = { lat_deg = 47.397742, lon_deg = 8.545594, alt_m = 488.0 }",
        "",
        "[target]",
        "enu_m = [10000.0, 10000.0, 10000.0]",
        "",
        "[formation]",
        'layer_axis = "east"',
        "safe_separation_m = 1500.0",
        f"baseline_m = {base}",
        "min_separation_m = 100.0",
        f"rho_hi_m = {rho_hi:.1f}",
        'error_model = "isotropic"',
        "sigma_rad = 0.01",
        "",
    ]
    ids_by_layer: list[list[int]] = []
    uid = 1
    for c in counts:
        ids_by_layer.append(list(range(uid, uid + c)))
        uid += c
    for q, ids in enumerate(ids_by_layer):
        lines += [
            "[[formation.layers]]",
            f"offset_m = {25000.0 + 1500.0 * q:.1f}",
            f"uav_ids = [{', '.join(map(str, ids))}]",
            "",
        ]
    lines += _uavs(ids_by_layer, rho_lo, target, rng)
    edges = _mesh(ids_by_layer, rng)
    edge_text = ", ".join(f"[{a}, {b}]" for a, b in sorted(edges) if a != b)
    lines += [
        "[objective]",
        'name = "paper"',
        'form = "exact"',
        "",
        "[dsspa]",
        "max_rounds = 3000",
        "seed = 1",
        "",
        "[comm]",
        f"edges = [{edge_text}]",
        "drop_probability = 0.0",
        "",
    ]
    return "\n".join(lines)


def _uavs(ids_by_layer: list[list[int]], rho_lo: list[float], target: np.ndarray, rng) -> list[str]:
    """The UAVs' starts: near a ring of 1.3 ρ_lo of their layer."""
    lines = []
    for q, ids in enumerate(ids_by_layer):
        c = len(ids)
        for k, i in enumerate(ids):
            a = 2.0 * math.pi * k / c + rng.normal(0.0, 0.3 / c)
            r = 1.3 * rho_lo[q] * (1.0 + rng.normal(0.0, 0.05))
            p = target + np.array(
                [25000.0 + 1500.0 * q + rng.normal(0.0, 60.0), r * math.cos(a), r * math.sin(a)]
            )
            lines += ["[[uavs]]", f"id = {i}", f"enu_m = [{p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}]", ""]
    return lines


def _mesh(ids_by_layer: list[list[int]], rng) -> set[tuple[int, int]]:
    """A ring in every layer, two random chords per UAV, one link to the next layer."""
    edges: set[tuple[int, int]] = set()
    for ids in ids_by_layer:
        c = len(ids)
        for k in range(c):
            edges.add(tuple(sorted((ids[k], ids[(k + 1) % c]))))
            if c > 4:
                for _ in range(2):
                    j = int(rng.integers(c))
                    if j != k:
                        edges.add(tuple(sorted((ids[k], ids[j]))))
    for a, b in itertools.pairwise(ids_by_layer):
        for k in range(len(a)):
            edges.add((a[k], b[min(len(b) - 1, k * len(b) // len(a))]))
    return edges


def scenario_for(n: int) -> Scenario:
    if n in PAPER:
        return load_scenario(SCENARIOS / f"{PAPER[n]}.toml")
    return parse_scenario(synthetic_toml(n), name=f"synthetic-{n}")

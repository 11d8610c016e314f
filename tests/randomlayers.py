"""Random layered scenarios as TOML text: 2–6 layers, 2–12 UAVs a layer, the target, the
layer offsets, the axis, the radius limit and the UAVs' starts drawn from one seed.

The communication graph is the shipped pattern: a ring in every layer (a chord across
layers of six or more) and two links between consecutive layers.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from planner.scenario import Scenario, parse_scenario


def random_toml(seed: int) -> str:
    """The TOML text of random scenario ``seed``."""
    rng = np.random.default_rng([2024, seed])
    layers = int(rng.integers(2, 7))
    counts = [int(rng.integers(2, 13)) for _ in range(layers)]
    axis = "up" if rng.random() < 0.5 else "east"
    target = rng.uniform([-5000.0, -5000.0, 6000.0], [5000.0, 5000.0, 12000.0])
    base = 1000.0
    gap = 1500.0 + rng.uniform(0.0, 800.0, layers - 1)
    first = -rng.uniform(1500.0, 6000.0) if axis == "up" else rng.uniform(8000.0, 30000.0)
    sign = -1.0 if axis == "up" else 1.0
    offsets = first + sign * np.concatenate([[0.0], np.cumsum(gap)])
    lo = [base / (2.0 * math.sin(math.pi / c)) if c > 2 else base / 2 for c in counts]
    rho_hi = max(lo) * rng.uniform(1.2, 2.5) + 500.0
    n_axis = np.array([0.0, 0.0, 1.0]) if axis == "up" else np.array([1.0, 0.0, 0.0])
    e1 = np.array([1.0, 0.0, 0.0]) if axis == "up" else np.array([0.0, 1.0, 0.0])
    e2 = np.cross(n_axis, e1)
    lines = [
        "[mission]",
        f'name = "random-{seed}"',
        'description = "A random layered scenario (tests/randomlayers.py)."',
        "origin = { lat_deg = 47.397742, lon_deg = 8.545594, alt_m = 488.0 }",
        "",
        "[target]",
        f"enu_m = [{target[0]:.1f}, {target[1]:.1f}, {target[2]:.1f}]",
        "",
        "[formation]",
        f'layer_axis = "{axis}"',
        "safe_separation_m = 1500.0",
        f"baseline_m = {base}",
        "min_separation_m = 100.0",
        f"rho_hi_m = {rho_hi:.1f}",
        'error_model = "isotropic"',
        "sigma_rad = 0.01",
        "",
    ]
    ids: list[list[int]] = []
    uid = 1
    for q, c in enumerate(counts):
        ids.append(list(range(uid, uid + c)))
        uid += c
        key = "altitude_m" if axis == "up" else "offset_m"
        value = target[2] + offsets[q] if axis == "up" else offsets[q]
        lines += ["[[formation.layers]]", f"{key} = {value:.1f}", f"uav_ids = {ids[-1]}", ""]
    centres = [target + o * n_axis for o in offsets]
    lines += _uav_lines(rng, ids, centres, lo, rho_hi, (n_axis, e1, e2))
    text = _edges(ids)
    lines += [
        "[objective]",
        'name = "crlb"',
        "",
        "[dsspa]",
        "max_rounds = 2000",
        "seed = 1",
        "",
        "[comm]",
        f"edges = [{text}]",
        "drop_probability = 0.0",
        "",
    ]
    return "\n".join(lines)


def _uav_lines(rng, ids, centres, lo, rho_hi, frame) -> list[str]:
    """Each UAV scattered near its slot of a ring between the layer's ρ_lo and ``rho_hi``."""
    n_axis, e1, e2 = frame
    lines: list[str] = []
    for q, layer in enumerate(ids):
        for k, i in enumerate(layer):
            a = 2.0 * math.pi * k / len(layer) + rng.normal(0.0, 0.4)
            r = rng.uniform(lo[q], rho_hi)
            p = centres[q] + r * (math.cos(a) * e1 + math.sin(a) * e2)
            p = p + n_axis * rng.normal(0.0, 80.0)
            lines += ["[[uavs]]", f"id = {i}", f"enu_m = [{p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}]", ""]
    return lines


def _edges(ids: list[list[int]]) -> str:
    """The TOML list of the shipped pattern's links among layers ``ids``."""
    edges: set[tuple[int, int]] = set()
    for layer in ids:
        c = len(layer)
        for k in range(c):
            edges.add(tuple(sorted((layer[k], layer[(k + 1) % c]))))
        if c >= 6:
            edges.add((layer[0], layer[c // 2]))
    for a, b in itertools.pairwise(ids):
        edges.add((a[0], b[0]))
        edges.add((a[len(a) // 2], b[len(b) // 2]))
    return ", ".join(f"[{a}, {b}]" for a, b in sorted(edges) if a != b)


def random_scenario(seed: int) -> Scenario:
    return parse_scenario(random_toml(seed), name=f"random-{seed}")

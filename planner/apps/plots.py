"""Pictures of a plan and of a consensus run (matplotlib, Agg backend: files, no screen).

- :func:`plot_formation_3d`: the UAV slots in ENU around the target, coloured by layer,
  each layer's ring, and the lines of sight;
- :func:`plot_formation_top`: the same seen along the layer axis (the layer plane's
  e1/e2 coordinates about the target), with the minimum separation circles;
- :func:`plot_consensus`: each node's local and global objective against the round, as
  the ground station saw them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planner.apps.drawing import pyplot, save, uav_legend
from planner.core.frames import layer_basis


def _colours(n: int) -> list[Any]:
    plt = pyplot()
    cmap = plt.get_cmap("viridis")
    return [cmap(0.15 + 0.7 * q / max(1, n - 1)) for q in range(n)]


def _ring_order(points: np.ndarray, centre: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Indices of ``points`` by angle about the layer axis through ``centre``."""
    local = (points - centre) @ basis
    return np.argsort(np.arctan2(local[:, 1], local[:, 0]))


def _title(plan: dict[str, Any]) -> str:
    return (
        f"{plan.get('objective', '?')} plan — network GDOP {plan['gdop_m']:.1f} m "
        f"(physical bound {plan['gdop_bound_m']:.1f} m, {plan.get('error_model', '')})"
    )


def plot_formation_3d(plan: dict[str, Any], path: Path, *, dpi: int = 90) -> Path:
    """3-D view of the plan's UAV slots, rings and lines of sight (ENU, km)."""
    plt = pyplot()
    target = np.array(plan["target_enu_m"]) / 1e3
    axis = plan["layer_axis"]
    basis = layer_basis(axis if isinstance(axis, str) else tuple(axis))
    uavs = plan["uavs"]
    layers = sorted({u["layer"] for u in uavs})
    colours = _colours(len(layers))
    fig = plt.figure(figsize=(7.5, 6.0))
    ax = fig.add_subplot(projection="3d")
    for q, colour in zip(layers, colours, strict=True):
        pts = np.array([u["enu_m"] for u in uavs if u["layer"] == q]) / 1e3
        pts = pts[_ring_order(pts, target, basis)]
        ax.scatter(*pts.T, color=colour, s=28, label=f"layer {q} ({len(pts)} UAVs)")
        ring = np.vstack([pts, pts[:1]])
        ax.plot(*ring.T, color=colour, lw=0.8)
        for p in pts:
            ax.plot(*np.stack([p, target]).T, color=colour, lw=0.3, alpha=0.35)
    for u in uavs:
        ax.text(*(np.array(u["enu_m"]) / 1e3), f" {u['id']}", fontsize=6)
    ax.scatter(*target, marker="*", color="crimson", s=120, label="target")
    ax.set_xlabel("East [km]")
    ax.set_ylabel("North [km]")
    ax.set_zlabel("Up [km]")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(_title(plan), fontsize=8)
    return save(fig, path, dpi=dpi)


def plot_formation_top(
    plan: dict[str, Any], path: Path, *, min_separation_m: float | None = None, dpi: int = 90
) -> Path:
    """The plan seen along the layer axis: in-plane coordinates about the target (m)."""
    plt = pyplot()
    axis = plan["layer_axis"]
    basis = layer_basis(axis if isinstance(axis, str) else tuple(axis))
    target = np.array(plan["target_enu_m"])
    uavs = plan["uavs"]
    layers = sorted({u["layer"] for u in uavs})
    colours = _colours(len(layers))
    offsets = {layer["index"]: layer["offset_m"] for layer in plan.get("layers", [])}
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    for q, colour in zip(layers, colours, strict=True):
        pts = np.array([u["enu_m"] for u in uavs if u["layer"] == q])
        pts = ((pts - target) @ basis)[_ring_order(pts, target, basis)]
        label = f"layer {q}"
        if q in offsets:
            label += f" (offset {offsets[q]:.0f} m)"
        ax.plot(*np.vstack([pts, pts[:1]])[:, :2].T, "-o", color=colour, ms=5, lw=0.8, label=label)
        if min_separation_m:
            for p in pts:
                ax.add_patch(
                    plt.Circle(
                        p[:2], min_separation_m / 2, color=colour, fill=False, lw=0.3, alpha=0.6
                    )
                )
    for u in uavs:
        p = (np.array(u["enu_m"]) - target) @ basis
        ax.annotate(str(u["id"]), p[:2], fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.plot(0, 0, "*", color="crimson", ms=12, label="target axis")
    names = {"up": ("East", "North"), "east": ("North", "Up"), "north": ("Up", "East")}
    e1, e2 = names.get(axis, ("e1", "e2")) if isinstance(axis, str) else ("e1", "e2")
    ax.set_xlabel(f"{e1} from the target [m]")
    ax.set_ylabel(f"{e2} from the target [m]")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"view along the layer axis ({axis})\n" + _title(plan), fontsize=8)
    return save(fig, path, dpi=dpi)


def plot_consensus(
    history: Sequence[tuple[int, int, float | None, float | None, float | None]],
    path: Path,
    *,
    dpi: int = 90,
) -> Path:
    """Each node's local objective and its estimate of the global one against the round.

    ``history`` rows are (node, round, local cost, global cost, disagreement).
    """
    plt = pyplot()
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(7.0, 8.0), sharex=True)
    nodes = sorted({h[0] for h in history})
    for node in nodes:
        rows = sorted((h for h in history if h[0] == node and h[1] >= 0), key=lambda h: h[1])
        r = [h[1] for h in rows]
        for ax, k in ((ax1, 2), (ax2, 3), (ax3, 4)):
            pairs = [(x, h[k]) for x, h in zip(r, rows, strict=True) if h[k] is not None]
            if pairs:
                ax.plot(*zip(*pairs, strict=True), lw=0.8, label=f"UAV {node}")
    ax1.set_ylabel("local cost f_i")
    ax2.set_ylabel("node's global cost")
    ax3.set_ylabel("disagreement")
    ax3.set_yscale("log")
    ax3.set_xlabel("round")
    uav_legend(ax1, ax1, len(nodes), most=10, fontsize=6, ncol=2)
    ax1.set_title("consensus as seen by the ground station", fontsize=9)
    for ax in (ax1, ax2, ax3):
        ax.grid(alpha=0.3)
    return save(fig, path, dpi=dpi)

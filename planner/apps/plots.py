"""Pictures of a plan and of a consensus run (matplotlib, Agg backend: files, no screen).

- :func:`plot_formation_3d`: slots, rings, lines of sight, starts and transit paths and
  the target's error ellipse in ENU, every axis at one scale;
- :func:`plot_formation_top`: the same seen along the layer axis, with the minimum
  separation circles, and an inset of the whole picture when the starts are far away;
- :func:`plot_side`: across the layer axis, to scale, each layer's height labelled above
  the origin and AMSL;
- :func:`plot_consensus`: each node's local and global objective and disagreement
  against the round, with markers, units and a legend.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planner.apps import geometry as geo
from planner.apps.drawing import pyplot, save
from planner.plan.document import Plan
from planner.scenario import Scenario

ELLIPSE_COLOUR = "crimson"
PATH_STYLE = {"color": "0.45", "lw": 0.8, "ls": "--"}


def _colours(n: int) -> list[Any]:
    cmap = pyplot().get_cmap("viridis")
    return [cmap(0.15 + 0.7 * q / max(1, n - 1)) for q in range(n)]


def _layer_colours(plan: Plan) -> dict[int, Any]:
    layers = sorted({u.layer for u in plan.uavs})
    return dict(zip(layers, _colours(len(layers)), strict=True))


def _title(plan: Plan) -> str:
    return (
        f"{plan.objective or '?'} plan — network GDOP {plan.gdop_m:.1f} m "
        f"(physical bound {plan.gdop_bound_m:.1f} m, {plan.error_model or ''})"
    )


def _starts(plan: Plan, scenario: Scenario | None) -> dict[int, np.ndarray]:
    if scenario is None:
        return {}
    return {u.id: np.asarray(u.initial_enu_m, float) for u in scenario.uavs if u.id in plan.uav_ids}


def _origin_note(plan: Plan) -> str:
    return f"origin {plan.origin.alt_m:.0f} m AMSL"


def plot_formation_3d(
    plan: Plan, path: Path, *, scenario: Scenario | None = None, dpi: int = 90
) -> Path:
    """3-D view (ENU, km, every axis at one scale) of the slots, rings, lines of sight,
    starts and transit paths, and the target with its 1-σ error ellipse."""
    plt = pyplot()
    km = 1e-3
    target = np.array(plan.target_enu_m)
    colours = _layer_colours(plan)
    fig = plt.figure(figsize=(8.0, 6.5))
    ax = fig.add_subplot(projection="3d")
    radii = geo.ring_radii(plan)
    pts_all = [target[None], geo.slots_enu(plan)]
    for q, colour in colours.items():
        slots = np.array([u.enu_m for u in plan.uavs if u.layer == q])
        ax.scatter(
            *(slots * km).T,
            color=colour,
            s=26,
            depthshade=False,
            label=f"layer {q} ({len(slots)} UAVs)",
        )
        if q in radii:
            ax.plot(*(geo.ring_points(plan, q, radii[q]) * km).T, color=colour, lw=0.8)
        for p in slots:
            ax.plot(*(np.stack([p, target]) * km).T, color=colour, lw=0.5, alpha=0.5)
    for u in plan.uavs:
        ax.text(*(np.array(u.enu_m) * km), f" {u.id}", fontsize=6)
    paths = geo.transit_paths(plan, _starts(plan, scenario))
    for k, p in enumerate(paths.values()):
        ax.plot(*(p * km).T, **PATH_STYLE, label="transit path (from start)" if k == 0 else None)
        ax.scatter(*(p[0] * km), marker="s", color="0.3", s=10, label="start" if k == 0 else None)
        pts_all.append(p)
    ell = geo.error_ellipse(plan)
    if ell is not None:
        e = ell.points_en(target)
        ax.plot(
            e[:, 0] * km,
            e[:, 1] * km,
            np.full(len(e), target[2]) * km,
            color=ELLIPSE_COLOUR,
            lw=1.2,
            label=f"1-σ error ellipse {ell.semi_major_m:.0f} × {ell.semi_minor_m:.0f} m",
        )
        pts_all.append(np.column_stack([e, np.full(len(e), target[2])]))
    ax.scatter(*(target * km), marker="*", color=ELLIPSE_COLOUR, s=120, label="target estimate")
    allp = np.vstack(pts_all) * km
    span = np.ptp(allp, axis=0)
    ax.set_box_aspect(np.maximum(span, span.max() * 0.02))  # one scale on every axis
    ax.set_xlabel("East [km]")
    ax.set_ylabel("North [km]")
    ax.set_zlabel(f"Up from the origin [km] ({_origin_note(plan)})")
    ax.legend(fontsize=6.5, loc="upper left")
    ax.set_title(_title(plan) + "\naxes to scale", fontsize=8)
    return save(fig, path, dpi=dpi)


def _in_plane(plan: Plan, points: np.ndarray) -> np.ndarray:
    """In-plane coordinates (e1, e2) about the target of ENU points ``(N, 3)``."""
    return ((points - np.array(plan.target_enu_m)) @ geo.basis_of(plan))[:, :2]


def _draw_top(ax: Any, plan: Plan, paths: dict[int, np.ndarray], min_sep: float | None) -> None:
    plt = pyplot()
    colours = _layer_colours(plan)
    offsets = {layer.index: layer.offset_m for layer in plan.layers or ()}
    radii = geo.ring_radii(plan)
    for q, colour in colours.items():
        pts = _in_plane(plan, np.array([u.enu_m for u in plan.uavs if u.layer == q]))
        label = f"layer {q}" + (f" (offset {offsets[q]:.0f} m)" if q in offsets else "")
        ax.plot(*pts.T, "o", color=colour, ms=5, label=label)
        if q in radii:
            ax.plot(*_in_plane(plan, geo.ring_points(plan, q, radii[q])).T, color=colour, lw=0.8)
        for p in pts:
            ax.plot([p[0], 0.0], [p[1], 0.0], color=colour, lw=0.4, alpha=0.5)
            if min_sep:
                ax.add_patch(plt.Circle(p, min_sep / 2, color=colour, fill=False, lw=0.3))
    for k, p in enumerate(paths.values()):
        flat = _in_plane(plan, p)
        ax.plot(*flat.T, **PATH_STYLE, label="transit path" if k == 0 else None)
        ax.plot(*flat[0], "s", color="0.3", ms=3, label="start" if k == 0 else None)
    ell = geo.error_ellipse(plan)
    if ell is not None and plan.layer_axis == "up":
        e = ell.points_en(np.zeros(2))
        ax.plot(
            *e.T,
            color=ELLIPSE_COLOUR,
            lw=1.2,
            label=f"1-σ error ellipse {ell.semi_major_m:.0f} × {ell.semi_minor_m:.0f} m",
        )
    ax.plot(0, 0, "*", color=ELLIPSE_COLOUR, ms=12, label="target")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)


def plot_formation_top(
    plan: Plan, path: Path, *, scenario: Scenario | None = None, dpi: int = 90
) -> Path:
    """The plan seen along the layer axis: in-plane coordinates about the target (m)."""
    plt = pyplot()
    paths = geo.transit_paths(plan, _starts(plan, scenario))
    min_sep = scenario.min_separation_m if scenario is not None else None
    fig, ax = plt.subplots(figsize=(7.0, 7.0))
    reach = float(np.abs(_in_plane(plan, geo.slots_enu(plan))).max())
    far = [p for p in paths.values() if np.abs(_in_plane(plan, p)).max() > 3 * reach]
    _draw_top(ax, plan, {} if far else paths, min_sep)
    if far:
        inset = ax.inset_axes((0.64, 0.64, 0.35, 0.35))
        _draw_top(inset, plan, paths, None)
        inset.set_title("whole picture: starts and transit paths", fontsize=6)
        inset.tick_params(labelsize=5)
    axis = plan.layer_axis
    names = {"up": ("East", "North"), "east": ("North", "Up"), "north": ("Up", "East")}
    e1, e2 = names.get(axis, ("e1", "e2")) if isinstance(axis, str) else ("e1", "e2")
    ax.set_xlabel(f"{e1} from the target [m]")
    ax.set_ylabel(f"{e2} from the target [m]")
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title(f"view along the layer axis ({axis}), to scale\n" + _title(plan), fontsize=8)
    return save(fig, path, dpi=dpi)


def plot_side(plan: Plan, path: Path, *, dpi: int = 90) -> Path:
    """The slots seen across the layer axis, to scale: each layer's height above the
    origin and AMSL labelled."""
    plt = pyplot()
    side = geo.side_coordinates(plan)
    n = geo.axis_of(plan)
    t_h = float(np.array(plan.target_enu_m) @ n)
    fig, ax = plt.subplots(figsize=(7.0, 6.0))
    colours = _layer_colours(plan)
    for q, colour in colours.items():
        rows = [k for k, u in enumerate(plan.uavs) if u.layer == q]
        ax.plot(side[rows, 0], side[rows, 1], "o", color=colour, ms=5)
        h = float(np.mean(side[rows, 1]))
        ax.axhline(h, color=colour, lw=0.6, ls="--")
        ax.annotate(
            f"layer {q}: {h:.0f} m above the origin ({plan.origin.alt_m + h:.0f} m AMSL)",
            (side[:, 0].min(), h),
            xytext=(0, 3),
            textcoords="offset points",
            fontsize=7,
            color=colour,
        )
    ax.plot(0, t_h, "*", color=ELLIPSE_COLOUR, ms=12, label=f"target ({t_h:.0f} m)")
    ax.axhline(0.0, color="saddlebrown", lw=0.8)
    ax.set_aspect("equal")
    ax.set_ylim(bottom=min(0.0, side[:, 1].min()) - 0.05 * abs(t_h))
    ax.grid(alpha=0.3)
    across = {
        "up": "East of the target",
        "east": "North of the target",
        "north": "Up from the target",
    }
    axis = plan.layer_axis if isinstance(plan.layer_axis, str) else ""
    ax.set_xlabel(f"{across.get(axis, 'e1 from the target')} [m]")
    ax.set_ylabel(f"height along the layer axis above the origin [m] ({_origin_note(plan)})")
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("side view, to scale (1 : 1)\n" + _title(plan), fontsize=8)
    return save(fig, path, dpi=dpi)


def plot_consensus(
    history: Sequence[tuple[int, int, float | None, float | None, float | None]],
    path: Path,
    *,
    dpi: int = 90,
) -> Path:
    """Each node's local objective, its estimate of the global one and its disagreement
    against the round, as the ground station received them (markers: one per report).

    ``history`` rows are (node, round, local cost [m], global cost [m], disagreement).
    """
    plt = pyplot()
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(8.0, 8.5), sharex=True)
    nodes = sorted({h[0] for h in history})
    colours = pyplot().get_cmap("tab20")
    for k, node in enumerate(nodes):
        rows = sorted((h for h in history if h[0] == node and h[1] >= 0), key=lambda h: h[1])
        for ax, col in ((ax1, 2), (ax2, 3), (ax3, 4)):
            pairs = [(h[1], h[col]) for h in rows if h[col] is not None and (col < 4 or h[col] > 0)]
            if pairs:
                ax.plot(
                    *zip(*pairs, strict=True),
                    "-o",
                    ms=2.5,
                    lw=0.8,
                    color=colours(k % 20),
                    label=f"UAV {node}" if ax is ax1 else None,
                )
    ax1.set_ylabel("local cost f_i [m]")
    ax2.set_ylabel("node's global cost [m]")
    ax3.set_ylabel("disagreement (relative)")
    ax3.set_yscale("log")
    ax3.set_xlabel("DSSPA round")
    if nodes:
        fig.legend(
            *ax1.get_legend_handles_labels(),
            loc="center right",
            fontsize=6.5,
            ncol=1 if len(nodes) <= 20 else 2,
            title="node",
            title_fontsize=7,
        )
    rounds = [h[1] for h in history if h[1] >= 0]
    note = f"rounds {min(rounds)}–{max(rounds)} received" if rounds else "no round received"
    ax1.set_title(f"consensus as seen by the ground station ({note})", fontsize=9)
    for ax in (ax1, ax2, ax3):
        ax.grid(alpha=0.3)
    return save(fig, path, dpi=dpi, rect=(0, 0, 0.86, 1))

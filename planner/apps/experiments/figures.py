"""The figures of one experiment, in the manner of the paper's Figs. 9–17 (matplotlib).

The J⁻¹ plotted is the reciprocal of a cost in kilometres (1000 / f with f in metres):
J_i⁻¹ = 1/f_i for node i's local cost, J⁻¹ = 1/Σ_j f_j for the global one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from planner.apps.drawing import pyplot, save, uav_legend, uav_shades
from planner.apps.experiments.cases import ACCURACY, COMPARED, OBJECTIVES
from planner.apps.experiments.runs import ExperimentResult

_METHOD_COLOURS = dict(zip(COMPARED, ("C0", "C1", "C2"), strict=True))


def _inv_km(cost_m: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return 1000.0 / np.asarray(cost_m, float)


def _panels(objectives: list[str], height: float) -> tuple[Any, Any]:
    """A figure with one panel per objective, side by side: (figure, panels)."""
    fig, axes = pyplot().subplots(1, len(objectives), figsize=(9, height), squeeze=False)
    return fig, axes[0]


def _decorate(ax: Any, title: str, xlabel: str, ylabel: str, *, legend: bool = True) -> None:
    """Title, labels, logarithmic rounds/evaluations axis, grid and (optionally) legend."""
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_xscale("log")
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(fontsize=7)


def _per_node(result: ExperimentResult, kind: str, objectives: list[str], path: Path, dpi: int):
    """Each UAV's local J_i⁻¹ (``kind="local"``) or global-J⁻¹ estimate against the round."""
    sigma0 = min(s for (_, s) in result.cases)
    ylabel = "local $J_i^{-1}$" if kind == "local" else "estimate of global $J^{-1}$"
    fig, panels = _panels(objectives, 3.4)
    for ax, obj in zip(panels, objectives, strict=True):
        tr = result.cases[(obj, sigma0)].traces
        assert tr is not None
        data = tr.local_cost if kind == "local" else tr.global_estimate
        styles = uav_shades(result.layer_of, result.layer_sizes, tr.ids)
        rounds = np.arange(1, data.shape[0] + 1)
        for col, uid in enumerate(tr.ids):
            ax.plot(rounds, _inv_km(data[:, col]), color=styles[uid], lw=1.0, label=f"UAV{uid}")
        title = f"{obj} objective, σ = {sigma0:g} rad"
        _decorate(ax, title, "round", ylabel + " (1/km)", legend=False)
    uavs = len(panels[0].get_legend_handles_labels()[1])
    right = 0.86 if uavs > 10 else 0.9
    options = {"loc": "center right", "fontsize": 6, "ncol": 1 + uavs // 10}
    if uav_legend(fig, panels[0], uavs, most=19, **options):
        fig.subplots_adjust(right=right)
    fig.suptitle(
        f"Experiment {result.number} ({result.n_uavs} UAVs): "
        + ("each UAV's local $J_i^{-1}$" if kind == "local" else "each UAV's global $J^{-1}$"),
        fontsize=10,
    )
    return save(fig, path, dpi=dpi, rect=(0, 0, right, 1))


def _sigma_figure(result: ExperimentResult, objectives: list[str], path: Path, dpi: int):
    """The median node's estimate of the global J⁻¹ per σ."""
    sigmas = sorted({s for (_, s) in result.cases})
    fig, panels = _panels(objectives, 3.2)
    for ax, obj in zip(panels, objectives, strict=True):
        for s in sigmas:
            tr = result.cases[(obj, s)].traces
            assert tr is not None
            med = np.nanmedian(tr.global_estimate, axis=1)
            ax.plot(np.arange(1, len(med) + 1), _inv_km(med), lw=1.2, label=f"σ = {s:g} rad")
        _decorate(ax, f"{obj} objective", "round", "global $J^{-1}$ (1/km)")
    fig.suptitle(f"Experiment {result.number}: DSSPA under different angle errors", fontsize=10)
    return save(fig, path, dpi=dpi)


def _methods_figure(result: ExperimentResult, objectives: list[str], path: Path, dpi: int):
    """DSSPA vs PSO vs MA: relative gap (F − F_ref) / F_ref against cost evaluations."""
    sigma0 = min(s for (_, s) in result.cases)
    fig, panels = _panels(objectives, 3.2)
    for ax, obj in zip(panels, objectives, strict=True):
        case = result.cases[(obj, sigma0)]
        ref = case.runs["reference"].cost
        for name, colour in _METHOD_COLOURS.items():
            run = case.runs[name]
            gap = np.maximum((run.trace - ref) / ref, 1e-12)
            ax.plot(run.evaluations_trace, gap, color=colour, lw=1.2, label=name)
        ax.axhline(ACCURACY[obj], color="0.5", ls=":", lw=0.8)
        ax.set_yscale("log")
        xlabel = "cost evaluations (DSSPA: local, N per round)"
        _decorate(ax, f"{obj} objective, σ = {sigma0:g} rad", xlabel, "(F − F_ref) / F_ref")
    fig.suptitle(f"Experiment {result.number}: DSSPA vs PSO vs MA", fontsize=10)
    return save(fig, path, dpi=dpi)


def plot_experiment(result: ExperimentResult, fig_dir: Path, *, dpi: int = 80) -> list[Path]:
    """Write the four figures of one experiment; returns their paths.

    ``exp<e>_local.png``, ``exp<e>_global.png`` (per UAV, smallest σ), ``exp<e>_sigma.png``
    and ``exp<e>_methods.png``, one panel per objective.
    """
    fig_dir.mkdir(parents=True, exist_ok=True)
    e = result.number
    sigma0 = min(s for (_, s) in result.cases)
    objectives = [o for o in OBJECTIVES if (o, sigma0) in result.cases]
    return [
        _per_node(result, "local", objectives, fig_dir / f"exp{e}_local.png", dpi),
        _per_node(result, "global", objectives, fig_dir / f"exp{e}_global.png", dpi),
        _sigma_figure(result, objectives, fig_dir / f"exp{e}_sigma.png", dpi),
        _methods_figure(result, objectives, fig_dir / f"exp{e}_methods.png", dpi),
    ]

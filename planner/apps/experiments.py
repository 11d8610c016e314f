"""The paper's three experiments (§6): DSSPA, PSO, MA and the centralised reference.

For each experiment (``paper-exp{1,2,3}`` scenarios) and each bearing error
σ ∈ {0.01, 0.02, 0.05} rad, and for both objectives (``paper``, the sum of unit GDOPs the
paper optimises, and ``crlb``, the network GDOP), this module runs

- DSSPA in process (:func:`planner.runtime.simulate.run_scenario`), once with per-round traces for
  the figures and once without them for the wall time;
- PSO (:mod:`planner.core.baselines.pso`) and the mayfly algorithm
  (:mod:`planner.core.baselines.mayfly`) on the global
  cost over the same constraint set;
- the centralised reference (:mod:`planner.core.baselines.reference`) and, for comparison,
  the paper's
  formation (the closed-form ``paper`` optimum, every ring at ρ_lo);

then draws figures in the manner of the paper's Figs. 9–17 and writes a markdown report.
The J⁻¹ plotted is the reciprocal of a cost in kilometres (1000 / f with f in metres):
J_i⁻¹ = 1/f_i for node i's local cost, J⁻¹ = 1/Σ_j f_j for the global one.

This module does I/O (figures, report); the computations live in the core modules.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planner.assemble import build_problem
from planner.core import formation as fm
from planner.core.baselines.mayfly import solve_mayfly
from planner.core.baselines.pso import SwarmResult, solve_pso
from planner.core.baselines.reference import solve_reference
from planner.core.objectives import Problem
from planner.runtime.simulate import Traces, run_scenario
from planner.scenario import Scenario, load_scenario

SIGMAS = (0.01, 0.02, 0.05)
OBJECTIVES = ("paper", "crlb")
EXPERIMENTS = {1: "paper-exp1", 2: "paper-exp2", 3: "paper-exp3"}
DEFAULT_SCENARIOS = Path(__file__).resolve().parents[2] / "sitl_configs" / "scenarios"
ACCURACY = {"paper": 1e-6, "crlb": 1e-3}
"""Relative accuracy (to the reference cost) at which methods are compared, per objective.

The ``paper`` cost is nearly flat in the ring radii (the chord is fixed at l and the
slant ranges are dominated by the axial offset), so 1e-6 of cost is about 0.03 % of ρ_lo;
for ``crlb`` 1e-3 is ten times tighter than the 1 % that DSSPA must meet."""

# The paper's reported figures (§6; MODEL §7). Times are the paper's simulated seconds.
PAPER_GLOBAL_J_INV = {1: 2.72, 2: 2.68, 3: 2.25}
PAPER_SIGMA_J_INV = {1: (5.05, 3.96, 2.82), 2: (4.87, 4.12, 2.75), 3: (4.36, 3.82, 2.64)}
PAPER_CONVERGENCE_S = {
    1: {"DSSPA": 10.2, "PSO": 9.3, "MA": 7.8},
    2: {"DSSPA": 10.6, "PSO": 11.6, "MA": 11.2},
    3: {"DSSPA": 12.8, "PSO": 15.2, "MA": 14.6},
}
PAPER_FIGURES = {1: "9, 10, 11", 2: "12, 13, 14", 3: "15, 16, 17"}
LINK_LOSS = 0.3
"""Drop probability per link, direction and round of the lossy DSSPA run."""


@dataclass(frozen=True)
class MethodRun:
    """One method on one (experiment, objective, σ).

    Attributes:
        method: ``"DSSPA"``, ``"PSO"``, ``"MA"``, ``"reference"`` or ``"paper formation"``.
        cost: global cost F(x) (m, or m plus the transit term).
        gdop_m, bound_m: network GDOP of x and the physical bound at its ranges (m).
        iterations: rounds (DSSPA: to commit) or iterations run.
        evaluations: cost evaluations (DSSPA: local f_i evaluations, N per round).
        wall_s: wall time of the run (DSSPA: the run without traces).
        status: the method's status message.
        trace: global cost per iteration (DSSPA: the worst node's copy, true target).
        to_accuracy: (iteration, evaluations) at which F first came within
            :data:`ACCURACY` of the reference, or None.
    """

    method: str
    cost: float
    gdop_m: float
    bound_m: float
    iterations: int
    evaluations: int
    wall_s: float
    status: str
    x: np.ndarray | None = None
    trace: np.ndarray = field(default_factory=lambda: np.zeros(0))
    evaluations_trace: np.ndarray = field(default_factory=lambda: np.zeros(0))
    to_accuracy: tuple[int, int] | None = None


@dataclass(frozen=True)
class Case:
    """All methods on one (objective, σ) of an experiment, with DSSPA's traces."""

    objective: str
    sigma_rad: float
    runs: dict[str, MethodRun]
    traces: Traces | None
    committed_identical: bool
    rounds_all_converged: int
    lossy: MethodRun | None = None
    """DSSPA under :data:`LINK_LOSS` independent, asymmetric link loss (``crlb`` only)."""


@dataclass(frozen=True)
class ExperimentResult:
    number: int
    scenario: str
    layer_sizes: tuple[int, ...]
    layer_of: dict[int, int]
    cases: dict[tuple[str, float], Case]
    layer_offsets_m: tuple[float, ...] = ()
    rho_hi_m: tuple[float, ...] = ()

    @property
    def n_uavs(self) -> int:
        return sum(self.layer_sizes)


def _first_within(trace: np.ndarray, target: float) -> int | None:
    hit = np.nonzero(np.asarray(trace) <= target)[0]
    return int(hit[0]) if len(hit) else None


def _swarm_run(name: str, res: SwarmResult, problem: Problem, ref_cost: float, wall: float):
    k = _first_within(res.trace, ref_cost * (1.0 + ACCURACY[problem.objective]))
    x = res.x
    return MethodRun(
        method=name,
        cost=res.cost,
        gdop_m=problem.gdop_m(x),
        bound_m=problem.gdop_bound_m(x),
        iterations=res.iterations,
        evaluations=res.evaluations,
        wall_s=wall,
        status=res.message,
        x=x,
        trace=res.trace,
        evaluations_trace=res.evaluations_trace,
        to_accuracy=None if k is None else (k, int(res.evaluations_trace[k])),
    )


def run_case(
    scenario: Scenario,
    objective: str,
    sigma_rad: float,
    *,
    quick: bool = False,
    seed: int = 0,
) -> Case:
    """Run DSSPA, PSO, MA, the reference and the paper formation on one (objective, σ)."""
    problem = build_problem(scenario, objective=objective, sigma_rad=sigma_rad)
    runs: dict[str, MethodRun] = {}

    t0 = time.perf_counter()
    ref = solve_reference(problem, seed=seed, x0=problem.x_init, starts=4 if quick else 16)
    runs["reference"] = MethodRun(
        "reference",
        ref.cost,
        ref.gdop_m,
        problem.gdop_bound_m(ref.x),
        ref.starts,
        ref.evaluations,
        time.perf_counter() - t0,
        ref.message,
        x=ref.x,
    )
    paper_x = fm.paper_optimum(problem.formation, problem.current_by_id)
    runs["paper formation"] = MethodRun(
        "paper formation",
        problem.global_cost(paper_x),
        problem.gdop_m(paper_x),
        problem.gdop_bound_m(paper_x),
        0,
        0,
        0.0,
        "closed form (every ring at ρ_lo)",
        x=paper_x,
    )

    max_rounds = 400 if quick else None
    t0 = time.perf_counter()
    timed = run_scenario(
        scenario, objective=objective, sigma_rad=sigma_rad, max_rounds=max_rounds, record=False
    )
    wall = time.perf_counter() - t0
    traced = run_scenario(
        scenario, objective=objective, sigma_rad=sigma_rad, max_rounds=max_rounds, record=True
    )
    res = traced.result
    tr = res.traces
    assert tr is not None
    worst = np.nanmax(tr.global_cost, axis=1)
    k = _first_within(worst, ref.cost * (1.0 + ACCURACY[objective]))
    x = res.x if res.x is not None else res.states[res.alive[0]].x
    n = problem.n_uavs
    runs["DSSPA"] = MethodRun(
        "DSSPA",
        problem.global_cost(x),
        problem.gdop_m(x),
        problem.gdop_bound_m(x),
        res.rounds,
        res.rounds * n,
        wall,
        res.message,
        x=np.asarray(x, float),
        trace=worst,
        evaluations_trace=np.arange(1, len(worst) + 1) * n,
        to_accuracy=None if k is None else (k + 1, (k + 1) * n),
    )
    identical = res.converged and timed.result.converged and res.plan == timed.result.plan

    iters = 80 if quick else 400
    for name, solver in (("PSO", solve_pso), ("MA", solve_mayfly)):
        t0 = time.perf_counter()
        sres = solver(problem, seed=seed, max_iterations=iters, x0=problem.x_init)
        runs[name] = _swarm_run(name, sres, problem, ref.cost, time.perf_counter() - t0)
    lossy = None
    if objective == "crlb":
        t0 = time.perf_counter()
        lrun = run_scenario(
            scenario,
            objective=objective,
            sigma_rad=sigma_rad,
            max_rounds=max_rounds,
            link_loss=LINK_LOSS,
            record=False,
        )
        lres = lrun.result
        lx = lres.x if lres.x is not None else lres.states[lres.alive[0]].x
        lossy = MethodRun(
            f"DSSPA, {100 * LINK_LOSS:.0f} % link loss",
            problem.global_cost(lx),
            problem.gdop_m(lx),
            problem.gdop_bound_m(lx),
            lres.rounds,
            lres.rounds * n,
            time.perf_counter() - t0,
            lres.message,
            x=np.asarray(lx, float),
        )
    return Case(objective, sigma_rad, runs, tr, bool(identical), res.all_converged, lossy)


def run_experiment(
    number: int,
    *,
    scenario_dir: Path = DEFAULT_SCENARIOS,
    sigmas: Sequence[float] = SIGMAS,
    objectives: Sequence[str] = OBJECTIVES,
    quick: bool = False,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> ExperimentResult:
    """Every (objective, σ) case of experiment ``number`` (1, 2 or 3)."""
    name = EXPERIMENTS[number]
    scenario = load_scenario(Path(scenario_dir) / f"{name}.toml")
    problem = build_problem(scenario)
    layers = problem.formation.layers
    layer_of = {uid: layer.index for layer in layers for uid in layer.uav_ids}
    cases: dict[tuple[str, float], Case] = {}
    for objective in objectives:
        for sigma in sigmas:
            if progress is not None:
                progress(f"experiment {number}: {objective} objective, σ = {sigma:g} rad")
            cases[(objective, sigma)] = run_case(scenario, objective, sigma, quick=quick, seed=seed)
    return ExperimentResult(
        number,
        name,
        tuple(lay.size for lay in layers),
        layer_of,
        cases,
        tuple(lay.offset_m for lay in layers),
        tuple(lay.rho_hi_m for lay in layers),
    )


# --- figures ---------------------------------------------------------------------------------


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _inv_km(cost_m: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return 1000.0 / np.asarray(cost_m, float)


def _node_styles(result: ExperimentResult, ids: Sequence[int]):
    plt = _pyplot()
    cmaps = [plt.get_cmap(c) for c in ("Blues", "Oranges", "Greens", "Purples", "Reds")]
    styles = {}
    count: dict[int, int] = {}
    for uid in ids:
        q = result.layer_of[uid]
        k = count.get(q, 0)
        count[q] = k + 1
        size = result.layer_sizes[q]
        styles[uid] = cmaps[q % len(cmaps)](0.45 + 0.5 * k / max(1, size - 1))
    return styles


def plot_experiment(result: ExperimentResult, fig_dir: Path, *, dpi: int = 80) -> list[Path]:
    """Write the four figures of one experiment; returns their paths."""
    plt = _pyplot()
    fig_dir.mkdir(parents=True, exist_ok=True)
    e = result.number
    sigma0 = min(s for (_, s) in result.cases)
    objectives = [o for o in OBJECTIVES if (o, sigma0) in result.cases]
    paths: list[Path] = []

    def per_node(kind: str, title: str, fname: str) -> None:
        fig, axes = plt.subplots(1, len(objectives), figsize=(9, 3.4), squeeze=False)
        for ax, obj in zip(axes[0], objectives, strict=True):
            tr = result.cases[(obj, sigma0)].traces
            assert tr is not None
            data = tr.local_cost if kind == "local" else tr.global_estimate
            styles = _node_styles(result, tr.ids)
            rounds = np.arange(1, data.shape[0] + 1)
            for col, uid in enumerate(tr.ids):
                ax.plot(rounds, _inv_km(data[:, col]), color=styles[uid], lw=1.0, label=f"UAV{uid}")
            ax.set_title(f"{obj} objective, σ = {sigma0:g} rad", fontsize=9)
            ax.set_xlabel("round")
            ax.set_ylabel(title + " (1/km)")
            ax.set_xscale("log")
            ax.grid(alpha=0.3)
        handles, labels = axes[0][0].get_legend_handles_labels()
        if len(labels) <= 19:
            fig.legend(handles, labels, loc="center right", fontsize=6, ncol=1 + len(labels) // 10)
            fig.subplots_adjust(right=0.86 if len(labels) > 10 else 0.9)
        fig.suptitle(
            f"Experiment {e} ({result.n_uavs} UAVs): "
            + ("each UAV's local $J_i^{-1}$" if kind == "local" else "each UAV's global $J^{-1}$"),
            fontsize=10,
        )
        fig.tight_layout(rect=(0, 0, 0.86 if len(labels) > 10 else 0.9, 1))
        path = fig_dir / fname
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        paths.append(path)

    per_node("local", "local $J_i^{-1}$", f"exp{e}_local.png")
    per_node("global", "estimate of global $J^{-1}$", f"exp{e}_global.png")

    # σ comparison: the median node's estimate of the global J⁻¹ per σ
    sigmas = sorted({s for (_, s) in result.cases})
    fig, axes = plt.subplots(1, len(objectives), figsize=(9, 3.2), squeeze=False)
    for ax, obj in zip(axes[0], objectives, strict=True):
        for s in sigmas:
            tr = result.cases[(obj, s)].traces
            assert tr is not None
            med = np.nanmedian(tr.global_estimate, axis=1)
            ax.plot(np.arange(1, len(med) + 1), _inv_km(med), lw=1.2, label=f"σ = {s:g} rad")
        ax.set_title(f"{obj} objective", fontsize=9)
        ax.set_xlabel("round")
        ax.set_ylabel("global $J^{-1}$ (1/km)")
        ax.set_xscale("log")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Experiment {e}: DSSPA under different angle errors", fontsize=10)
    fig.tight_layout()
    path = fig_dir / f"exp{e}_sigma.png"
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    paths.append(path)

    # DSSPA vs PSO vs MA: relative gap to the reference against evaluations
    fig, axes = plt.subplots(1, len(objectives), figsize=(9, 3.2), squeeze=False)
    for ax, obj in zip(axes[0], objectives, strict=True):
        case = result.cases[(obj, sigma0)]
        ref = case.runs["reference"].cost
        for name, colour in (("DSSPA", "C0"), ("PSO", "C1"), ("MA", "C2")):
            run = case.runs[name]
            gap = np.maximum((run.trace - ref) / ref, 1e-12)
            ax.plot(run.evaluations_trace, gap, color=colour, lw=1.2, label=name)
        ax.axhline(ACCURACY[obj], color="0.5", ls=":", lw=0.8)
        ax.set_yscale("log")
        ax.set_xscale("log")
        ax.set_title(f"{obj} objective, σ = {sigma0:g} rad", fontsize=9)
        ax.set_xlabel("cost evaluations (DSSPA: local, N per round)")
        ax.set_ylabel("(F − F_ref) / F_ref")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Experiment {e}: DSSPA vs PSO vs MA", fontsize=10)
    fig.tight_layout()
    path = fig_dir / f"exp{e}_methods.png"
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    paths.append(path)
    return paths


# --- report ------------------------------------------------------------------------------------


def _fmt(v: float, digits: int = 2) -> str:
    if v is None or not math.isfinite(v):
        return "–"
    return f"{v:,.{digits}f}"


def _methods_table(result: ExperimentResult) -> list[str]:
    lines = [
        "| objective | σ (rad) | method | final F | network GDOP (m) | bound (m) | "
        "GDOP / bound | rounds or iterations | evaluations | to accuracy (it / evals) | "
        "wall (s) | status |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for (obj, s), case in result.cases.items():
        for name in ("DSSPA", "PSO", "MA", "reference", "paper formation"):
            r = case.runs[name]
            acc = "–" if r.to_accuracy is None else f"{r.to_accuracy[0]} / {r.to_accuracy[1]}"
            if name in ("reference", "paper formation"):
                acc = ""
            it = f"{r.iterations}" + (" starts" if name == "reference" else "")
            if name == "paper formation":
                it = ""
            lines.append(
                f"| {obj} | {s:g} | {name} | {_fmt(r.cost)} | {_fmt(r.gdop_m)} | "
                f"{_fmt(r.bound_m)} | {_fmt(r.gdop_m / r.bound_m)} | {it} | "
                f"{r.evaluations if r.evaluations else ''} | {acc} | "
                f"{_fmt(r.wall_s, 3) if r.wall_s else ''} | {r.status} |"
            )
    return lines


def experiment_section(result: ExperimentResult, figure_prefix: str) -> list[str]:
    """The report's section for one experiment (markdown lines)."""
    e = result.number
    lines = [
        f"## Experiment {e}: {result.n_uavs} UAVs, layers {list(result.layer_sizes)}",
        "",
        f"Scenario `sitl_configs/scenarios/{result.scenario}.toml`; paper Figs. "
        f"{PAPER_FIGURES[e]}.",
        "",
    ]
    sig0 = min(s for (_, s) in result.cases)
    paper_cases = {s: c for (o, s), c in result.cases.items() if o == "paper"}
    crlb_cases = {s: c for (o, s), c in result.cases.items() if o == "crlb"}
    lines += [
        "| quantity | paper | ours (`paper` objective) | ours (`crlb` objective) |",
        "| --- | --- | --- | --- |",
    ]

    def inv(case: Case | None) -> str:
        if case is None:
            return "–"
        return _fmt(1000.0 / case.runs["DSSPA"].cost, 4)

    lines.append(
        f"| converged global J⁻¹ (σ = {sig0:g}) | {PAPER_GLOBAL_J_INV[e]} | "
        f"{inv(paper_cases.get(sig0))} km⁻¹ | {inv(crlb_cases.get(sig0))} km⁻¹ |"
    )
    sig_paper = " / ".join(f"{v}" for v in PAPER_SIGMA_J_INV[e])
    sig_ours_p = " / ".join(inv(paper_cases.get(s)) for s in SIGMAS)
    sig_ours_c = " / ".join(inv(crlb_cases.get(s)) for s in SIGMAS)
    lines.append(f"| J⁻¹ at σ = 0.01 / 0.02 / 0.05 | {sig_paper} | {sig_ours_p} | {sig_ours_c} |")
    conv = PAPER_CONVERGENCE_S[e]
    for name in ("DSSPA", "PSO", "MA"):
        cells = []
        for cases in (paper_cases, crlb_cases):
            c = cases.get(sig0)
            if c is None:
                cells.append("–")
                continue
            r = c.runs[name]
            acc = "not reached" if r.to_accuracy is None else f"{r.to_accuracy[0]} it"
            cells.append(f"{acc}, {r.wall_s * 1000:.0f} ms wall ({r.iterations} it run)")
        lines.append(
            f"| {name} convergence (σ = {sig0:g}; ours: iterations to accuracy, wall) | "
            f"{conv[name]} s simulated | {cells[0]} | {cells[1]} |"
        )
    same = all(c.committed_identical for c in result.cases.values())
    lines.append(
        f"| every node commits the same plan | yes (reported) | "
        f"{'yes' if all(c.committed_identical for c in paper_cases.values()) else 'NO'} | "
        f"{'yes' if all(c.committed_identical for c in crlb_cases.values()) else 'NO'} |"
    )
    del same
    lines += ["", *(_methods_table(result)), ""]
    for kind, caption in (
        ("local", "each UAV's local J_i⁻¹ over rounds (paper Figs. 9, 12, 15)"),
        ("global", "each UAV's estimate of the global J⁻¹ (paper Figs. 10, 13, 16)"),
        ("sigma", "σ comparison (paper Figs. 11, 14, 17, left)"),
        ("methods", "DSSPA vs PSO vs MA (paper Figs. 11, 14, 17, right)"),
    ):
        lines += [f"![Experiment {e}: {caption}]({figure_prefix}exp{e}_{kind}.png)", ""]
    return lines


def render_report(
    results: Sequence[ExperimentResult], *, figure_prefix: str = "figures/", quick: bool = False
) -> str:
    """The whole markdown report."""
    lines = [
        "# The paper's experiments, reproduced",
        "",
        "Generated by `parallax experiments"
        + (" --quick" if quick else "")
        + "` (`planner/experiments.py`); do not edit by hand. "
        "Each experiment is run at σ = 0.01, 0.02 and 0.05 rad with both objectives: "
        "`paper` (the sum of the in-layer unit GDOPs that the paper minimises) and `crlb` "
        "(the network GDOP, the formation's real localisation error bound). "
        "DSSPA runs in process over the scenario's communication graph with no link loss; "
        "PSO and MA optimise the global cost centrally over the same box and projection; the "
        "reference is the multi-start bounded optimum (`planner/reference.py`). "
        "J⁻¹ is 1000 / cost (cost in metres), so it is in km⁻¹. "
        "'evaluations' counts cost evaluations: for DSSPA the N local evaluations f_i per "
        "round (for `crlb` each is a full network-GDOP evaluation at the node's target "
        "estimate). 'to accuracy' is the first iteration (DSSPA: round, worst node's copy) at "
        "which the true global cost is within 1e-6 (`paper`) or 1e-3 (`crlb`) of the "
        "reference, relative; the `paper` cost is so flat in the radii that 1e-6 of cost is "
        "about 0.03 % of ρ_lo. Every method starts from the UAVs' current formation "
        "(PSO and MA have it as one particle). Wall times are from "
        "this machine, single process; DSSPA's is the whole simulation of all N nodes.",
        "",
    ]
    lines += _summary(results)
    lines += _claims(results)
    for res in results:
        lines += experiment_section(res, figure_prefix)
    return "\n".join(lines).rstrip() + "\n"


def _summary(results: Sequence[ExperimentResult]) -> list[str]:
    lines = [
        "## The paper's formation against the physical bound",
        "",
        "Network GDOP at σ = 0.01 rad of the paper's formation (the closed-form `paper` "
        "optimum: every ring the regular polygon of side l), of the `crlb` plan (the "
        "centralised reference, which DSSPA's `crlb` plan must match within 1 %), and the "
        "physical bound 3 / sqrt(2 Σ 1/(σ_i² R_i²)) at each formation's own ranges.",
        "",
        "| experiment | paper formation GDOP (m) | its bound (m) | ratio | crlb plan GDOP (m) | "
        "its bound (m) | ratio | paper / crlb | DSSPA crlb vs reference |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for res in results:
        sig0 = min(s for (_, s) in res.cases)
        case = res.cases.get(("crlb", sig0)) or next(iter(res.cases.values()))
        p, r, d = case.runs["paper formation"], case.runs["reference"], case.runs["DSSPA"]
        lines.append(
            f"| {res.number} ({res.n_uavs} UAVs) | {_fmt(p.gdop_m)} | {_fmt(p.bound_m)} | "
            f"{_fmt(p.gdop_m / p.bound_m)} | {_fmt(r.gdop_m)} | {_fmt(r.bound_m)} | "
            f"{_fmt(r.gdop_m / r.bound_m)} | {_fmt(p.gdop_m / r.gdop_m)} | "
            f"{_fmt(100.0 * (d.gdop_m / r.gdop_m - 1.0), 3)} % |"
        )
    lines.append("")
    lossy = [
        (res, s, c)
        for res in results
        for (o, s), c in res.cases.items()
        if o == "crlb" and c.lossy is not None
    ]
    if lossy:
        lines += [
            f"`crlb` plans under {100 * LINK_LOSS:.0f} % independent, asymmetric link loss "
            "(each direction of each link dropped per round, seeded), against the reference:",
            "",
            "| experiment | σ (rad) | status | rounds | GDOP (m) | reference (m) | difference |",
            "| --- | --- | --- | ---: | ---: | ---: | ---: |",
        ]
        for res, s, c in lossy:
            lo, r = c.lossy, c.runs["reference"]
            assert lo is not None
            lines.append(
                f"| {res.number} | {s:g} | {lo.status} | {lo.iterations} | {_fmt(lo.gdop_m)} | "
                f"{_fmt(r.gdop_m)} | {_fmt(100.0 * (lo.gdop_m / r.gdop_m - 1.0), 3)} % |"
            )
        lines.append("")
    return lines


def _claims(results: Sequence[ExperimentResult]) -> list[str]:
    """What of the paper's §6 we reproduce and what we cannot, decided from the results."""
    cases = [(res, key, c) for res in results for key, c in res.cases.items()]
    yes = [
        f"experiment {res.number} {obj} σ={s:g}"
        for res, (obj, s), c in cases
        if not c.committed_identical
    ]
    lines = ["## The paper's claims", ""]
    lines.append(
        "- **Each UAV's local indicator settles and all UAVs reach one global indicator** "
        "(Figs. 9/10, 12/13, 15/16): "
        + (
            "reproduced — in every run every node committed the same plan, bit for bit."
            if not yes
            else f"NOT in {', '.join(yes)}."
        )
        + " Unlike the paper's Fig. 16, our layers do not converge one after another: all "
        "copies of the decision vector are fused every round."
    )
    worst_rho = 0.0
    for _res, (obj, _), c in cases:
        if obj != "paper":
            continue
        x = c.runs["DSSPA"].x
        closed = c.runs["paper formation"].x
        if x is not None and closed is not None:
            worst_rho = max(worst_rho, float(np.max(np.abs(x[0::2] / closed[0::2] - 1.0))))
    lines.append(
        "- **The optimal formation is the regular polygon of side l in each layer** "
        "(3 UAVs ≈ 577 m, 6 ≈ 1000 m, 10 ≈ 1618 m from the axis): reproduced for the "
        f"`paper` objective — DSSPA's ring radii are within {100 * worst_rho:.2g} % of the "
        "closed form. The printed coordinates are partly garbled (e.g. '95,025'); the "
        "3-UAV triangle printed for experiments 2 and 3 is equilateral with 1 km sides but "
        "centred about 144 m off the target axis, and the printed 6- and 10-UAV sets do not "
        "lie on one circle, so they cannot be compared point by point."
    )
    ratios = []
    for res in results:
        for obj in OBJECTIVES:
            a, b = res.cases.get((obj, 0.01)), res.cases.get((obj, 0.05))
            if a is not None and b is not None:
                ratios.append(b.runs["DSSPA"].cost / a.runs["DSSPA"].cost)
    paper_ratios = ", ".join(
        f"{PAPER_SIGMA_J_INV[r.number][0] / PAPER_SIGMA_J_INV[r.number][2]:.2f}" for r in results
    )
    if ratios:
        lines.append(
            "- **J⁻¹ falls as σ grows**: reproduced, trivially. Both objectives are "
            "proportional to σ when every UAV has the same σ, so the optimum does not depend "
            f"on σ and J⁻¹(0.01)/J⁻¹(0.05) = {min(ratios):.4f}–{max(ratios):.4f} (1/σ "
            f"exactly); the paper reports {paper_ratios}. With noise-free target estimates "
            "(the scenarios' `estimate_sigma_m = 0`) DSSPA's trajectory is the same at every "
            "σ, so the rounds are too. We cannot reproduce the paper's ratios: with its "
            "equations lost, nothing in the text makes the indicator scale other than with σ."
        )
    sig0 = min(s for res in results for (_, s) in res.cases)
    by_n = []
    for res in results:
        p, c = res.cases.get(("paper", sig0)), res.cases.get(("crlb", sig0))
        by_n.append(
            (
                res.n_uavs,
                None if p is None else 1000.0 / p.runs["DSSPA"].cost,
                None if c is None else 1000.0 / c.runs["DSSPA"].cost,
            )
        )
    if len(by_n) > 1:
        cells = "; ".join(
            f"N = {n}: {_fmt(p, 4) if p else '–'} (`paper`), {_fmt(c, 3) if c else '–'} (`crlb`)"
            for n, p, c in by_n
        )
        lines.append(
            "- **The global J⁻¹ falls as N grows** (2.72 → 2.68 → 2.25): reproduced for the "
            "`paper` objective only, and only because it is a *sum* over units — more UAVs, "
            "more terms. The formation's real accuracy improves with N: 1/(network GDOP) "
            f"rises. Ours, km⁻¹ at σ = {sig0:g}: {cells}. The paper's own text (more UAVs "
            "bring the GDOP closer to GDOP_min) agrees with the `crlb` column, not with its "
            "indicator."
        )
    else:
        lines.append(
            "- **The global J⁻¹ falls as N grows**: needs more than one experiment in the run."
        )
    same = []
    for res, (obj, s), c in cases:
        ref = c.runs["reference"].cost
        for name in ("DSSPA", "PSO", "MA"):
            if c.runs[name].cost > ref * (1.0 + max(ACCURACY[obj], 1e-9)):
                same.append(f"{name} in experiment {res.number} {obj} σ={s:g}")
    lines.append(
        "- **DSSPA, PSO and MA all converge to the optimum**: "
        + (
            "reproduced — every final cost is within the comparison accuracy of the "
            "centralised reference."
            if not same
            else "not everywhere: " + ", ".join(same) + "."
        )
    )
    speed = []
    fewer_evals = faster_wall = total = 0
    for res in results:
        for obj in OBJECTIVES:
            c = res.cases.get((obj, sig0))
            if c is None:
                continue
            cells = []
            for name in ("DSSPA", "PSO", "MA"):
                r = c.runs[name]
                ev = "not reached" if r.to_accuracy is None else f"{r.to_accuracy[1]} evals"
                cells.append(f"{name} {ev}, {r.wall_s:.2f} s")
            speed.append(f"experiment {res.number} `{obj}`: " + "; ".join(cells))
            d = c.runs["DSSPA"]
            base = [c.runs[n] for n in ("PSO", "MA")]
            if d.to_accuracy is not None:
                total += 1
                fewer_evals += all(
                    b.to_accuracy is None or d.to_accuracy[1] < b.to_accuracy[1] for b in base
                )
                faster_wall += all(d.wall_s < b.wall_s for b in base)
            else:
                total += 1
    lines.append(
        "- **Convergence speed** (paper: PSO and MA faster at N = 6, DSSPA 8.6 %/5.4 % faster "
        "at N = 9 and 15.8 %/14.1 % faster at N = 19, in simulated seconds): cannot be "
        "reproduced as stated. The text gives no model of a simulated second (round "
        "duration, per-iteration compute or communication cost), so its percentages have "
        "no counterpart we could compute. What we measure instead, to the same accuracy "
        f"at σ = {sig0:g} (cost evaluations — DSSPA's are local evaluations spread over N "
        "nodes, one per node per round; a local `paper` evaluation costs about 1/N of a "
        "global one, a local `crlb` one as much as a global one; wall time of the whole "
        "run in one process, "
        "DSSPA's until every node has committed): " + " · ".join(speed) + ". "
        f"DSSPA needed fewer evaluations than both baselines in {fewer_evals} of {total} "
        f"cases and less wall time in {faster_wall} of {total}; its wall time includes "
        "simulating all N nodes and the commit rounds after convergence. Every method "
        "starts from the UAVs' current formation, which is already close to the `paper` "
        "optimum (the `paper` cost is flat in the radii)."
    )
    lines.append(
        "- **The absolute values of J⁻¹** (2.72, 5.05, …): cannot be reproduced — the "
        "equations that fix the indicator's scale were lost with the paper's text. Neither "
        "the σ-free unit cost J = sqrt(sin²γ_i + sin²γ_j)/sin²γ_ij (about 900 per unit at "
        "these 25 km ranges, so J⁻¹ ≈ 1e-3) nor the unit GDOP in metres gives numbers of "
        "that size. Our values are 1000 / cost in km⁻¹."
    )
    lines.append(
        "- **O(log T / √T) convergence**: not measured. With noise-free target estimates "
        "and a preconditioned step, DSSPA here reaches its tolerance in tens to hundreds of "
        "rounds; the rate bound concerns the noisy regime."
    )
    far = []
    at_hi = True
    offsets: list[float] = []
    for res in results:
        c = res.cases.get(("crlb", sig0))
        if c is None:
            continue
        p, r = c.runs["paper formation"], c.runs["reference"]
        offset = min(abs(h) for h in res.layer_offsets_m)
        offsets += [abs(h) for h in res.layer_offsets_m]
        at_hi = at_hi and bool(np.all(r.x[0::2] >= np.asarray(res.rho_hi_m) * (1.0 - 1e-9)))
        angle = math.degrees(math.atan2(float(np.max(r.x[0::2])), offset))
        far.append(
            f"experiment {res.number}: paper formation {p.gdop_m / p.bound_m:.1f}× the bound, "
            f"`crlb` plan {r.gdop_m / r.bound_m:.1f}× (the paper's formation is "
            f"{p.gdop_m / r.gdop_m:.2f}× worse; lines of sight within {angle:.1f}° of the "
            "layer axis)"
        )
    if far:
        lines.append(
            "- **The paper's formation is the optimal detection array**: not for the "
            "localisation error. " + "; ".join(far) + ". Neither reaches the physical bound: "
            "the bound needs lines of sight spread in all directions (a tight frame), "
            f"while layers {min(offsets) / 1000:.1f}–{max(offsets) / 1000:.1f} km from the "
            "target along the layer axis with rings of at most ρ_hi see the target almost "
            "end-on, so the error along the axis dominates; the `crlb` plan "
            + ("pushes every ring out to ρ_hi" if at_hi else "widens the rings toward ρ_hi")
            + " and turns the layers against each other to spread the rest."
        )
    lines.append("")
    return lines


def run_experiments(
    out_dir: Path,
    *,
    numbers: Sequence[int] = (1, 2, 3),
    quick: bool = False,
    scenario_dir: Path = DEFAULT_SCENARIOS,
    seed: int = 0,
    report_name: str = "experiments.md",
    extra_text: str = "",
    progress: Callable[[str], None] | None = None,
) -> tuple[list[ExperimentResult], list[Path]]:
    """Run the experiments; write ``out_dir/figures/*.png`` and ``out_dir/report_name``."""
    out_dir = Path(out_dir)
    fig_dir = out_dir / "figures"
    results: list[ExperimentResult] = []
    paths: list[Path] = []
    for n in numbers:
        res = run_experiment(
            n, scenario_dir=scenario_dir, quick=quick, seed=seed, progress=progress
        )
        results.append(res)
        paths += plot_experiment(res, fig_dir)
    report = render_report(results, figure_prefix="figures/", quick=quick)
    if extra_text:
        report += "\n" + extra_text.rstrip() + "\n"
    out_dir.mkdir(parents=True, exist_ok=True)
    report_path = out_dir / report_name
    tmp = report_path.with_suffix(".tmp")
    tmp.write_text(report, encoding="utf-8")
    os.replace(tmp, report_path)
    paths.append(report_path)
    return results, paths

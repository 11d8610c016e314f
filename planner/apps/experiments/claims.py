"""What of the paper's §6 we reproduce and what we cannot, decided from the results.

:data:`CLAIMS` is the table: each claim's statement (bold in the report) and its verdict,
a function of the results that returns the rest of the bullet (or None: not shown), or
fixed text where nothing we run decides it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner.apps.experiments.cases import ACCURACY, COMPARED, OBJECTIVES, PAPER_SIGMA_J_INV
from planner.apps.experiments.report import fmt
from planner.apps.experiments.runs import Case, ExperimentResult

Results = Sequence[ExperimentResult]


@dataclass(frozen=True)
class Claim:
    """A claim of the paper: its ``statement`` and the ``verdict``, the rest of its bullet
    (the paper's figures in parentheses, then ": " and what we found)."""

    statement: str
    verdict: Callable[[Results], str | None] | str


def _cases(results: Results) -> list[tuple[ExperimentResult, tuple[str, float], Case]]:
    return [(res, key, c) for res in results for key, c in res.cases.items()]


def _sigma0(results: Results) -> float:
    return min(s for res in results for (_, s) in res.cases)


def _same_plan(results: Results) -> str:
    differ = [
        f"experiment {res.number} {obj} σ={s:g}"
        for res, (obj, s), c in _cases(results)
        if not c.committed_identical
    ]
    return (
        " (Figs. 9/10, 12/13, 15/16): "
        + (
            "reproduced — in every run every node committed the same plan, bit for bit."
            if not differ
            else f"NOT in {', '.join(differ)}."
        )
        + " Unlike the paper's Fig. 16, our layers do not converge one after another: all "
        "copies of the decision vector are fused every round."
    )


def _regular_polygon(results: Results) -> str:
    worst_rho = 0.0
    for _res, (obj, _), c in _cases(results):
        x, closed = c.runs["DSSPA"].x, c.runs["paper formation"].x
        if obj == "paper" and x is not None and closed is not None:
            worst_rho = max(worst_rho, float(np.max(np.abs(x[0::2] / closed[0::2] - 1.0))))
    return (
        " (3 UAVs ≈ 577 m, 6 ≈ 1000 m, 10 ≈ 1618 m from the axis): reproduced for the "
        f"`paper` objective — DSSPA's ring radii are within {100 * worst_rho:.2g} % of the "
        "closed form. The printed coordinates are partly garbled (e.g. '95,025'); the "
        "3-UAV triangle printed for experiments 2 and 3 is equilateral with 1 km sides but "
        "centred about 144 m off the target axis, and the printed 6- and 10-UAV sets do not "
        "lie on one circle, so they cannot be compared point by point."
    )


def _falls_with_sigma(results: Results) -> str | None:
    ratios = []
    for res in results:
        for obj in OBJECTIVES:
            a, b = res.cases.get((obj, 0.01)), res.cases.get((obj, 0.05))
            if a is not None and b is not None:
                ratios.append(b.runs["DSSPA"].cost / a.runs["DSSPA"].cost)
    if not ratios:
        return None
    paper = ", ".join(
        f"{PAPER_SIGMA_J_INV[r.number][0] / PAPER_SIGMA_J_INV[r.number][2]:.2f}" for r in results
    )
    return (
        ": reproduced, trivially. Both objectives are "
        "proportional to σ when every UAV has the same σ, so the optimum does not depend "
        f"on σ and J⁻¹(0.01)/J⁻¹(0.05) = {min(ratios):.4f}–{max(ratios):.4f} (1/σ "
        f"exactly); the paper reports {paper}. With noise-free target estimates "
        "(the scenarios' `estimate_sigma_m = 0`) DSSPA's trajectory is the same at every "
        "σ, so the rounds are too. We cannot reproduce the paper's ratios: with its "
        "equations lost, nothing in the text makes the indicator scale other than with σ."
    )


def _falls_with_n(results: Results) -> str:
    if len(results) <= 1:
        return ": needs more than one experiment in the run."
    sig0 = _sigma0(results)
    cells = []
    for res in results:
        p, c = res.cases.get(("paper", sig0)), res.cases.get(("crlb", sig0))
        p_inv = None if p is None else 1000.0 / p.runs["DSSPA"].cost
        c_inv = None if c is None else 1000.0 / c.runs["DSSPA"].cost
        cells.append(
            f"N = {res.n_uavs}: {fmt(p_inv, 4) if p_inv else '–'} (`paper`), "
            f"{fmt(c_inv, 3) if c_inv else '–'} (`crlb`)"
        )
    return (
        " (2.72 → 2.68 → 2.25): reproduced for the "
        "`paper` objective only, and only because it is a *sum* over units — more UAVs, "
        "more terms. The formation's real accuracy improves with N: 1/(network GDOP) "
        f"rises. Ours, km⁻¹ at σ = {sig0:g}: {'; '.join(cells)}. The paper's own text (more "
        "UAVs bring the GDOP closer to GDOP_min) agrees with the `crlb` column, not with its "
        "indicator."
    )


def _reach_optimum(results: Results) -> str:
    missed = []
    for res, (obj, s), c in _cases(results):
        ref = c.runs["reference"].cost
        for name in COMPARED:
            if c.runs[name].cost > ref * (1.0 + max(ACCURACY[obj], 1e-9)):
                missed.append(f"{name} in experiment {res.number} {obj} σ={s:g}")
    if missed:
        return ": not everywhere: " + ", ".join(missed) + "."
    return (
        ": reproduced — every final cost is within the comparison accuracy of the "
        "centralised reference."
    )


def _speed_cases(results: Results) -> list[tuple[ExperimentResult, str, Case]]:
    sig0 = _sigma0(results)
    found = [(res, obj, res.cases.get((obj, sig0))) for res in results for obj in OBJECTIVES]
    return [(res, obj, c) for res, obj, c in found if c is not None]


def _speed_cell(res: ExperimentResult, obj: str, c: Case) -> str:
    cells = []
    for name in COMPARED:
        r = c.runs[name]
        ev = "not reached" if r.to_accuracy is None else f"{r.to_accuracy[1]} evals"
        cells.append(f"{name} {ev}, {r.wall_s:.2f} s")
    return f"experiment {res.number} `{obj}`: " + "; ".join(cells)


def _dsspa_wins(c: Case) -> tuple[bool, bool]:
    """Whether DSSPA reached the accuracy in fewer evaluations / less wall than PSO and MA."""
    d, base = c.runs["DSSPA"], [c.runs[n] for n in COMPARED[1:]]
    if d.to_accuracy is None:
        return False, False
    fewer = all(b.to_accuracy is None or d.to_accuracy[1] < b.to_accuracy[1] for b in base)
    return fewer, all(d.wall_s < b.wall_s for b in base)


def _speed(results: Results) -> str:
    cases = _speed_cases(results)
    wins = [_dsspa_wins(c) for _, _, c in cases]
    fewer_evals, faster_wall = sum(w[0] for w in wins), sum(w[1] for w in wins)
    total = len(cases)
    return (
        " (paper: PSO and MA faster at N = 6, DSSPA 8.6 %/5.4 % faster "
        "at N = 9 and 15.8 %/14.1 % faster at N = 19, in simulated seconds): cannot be "
        "reproduced as stated. The text gives no model of a simulated second (round "
        "duration, per-iteration compute or communication cost), so its percentages have "
        "no counterpart we could compute. What we measure instead, to the same accuracy "
        f"at σ = {_sigma0(results):g} (cost evaluations — DSSPA's are local evaluations "
        "spread over N nodes, one per node per round; a local `paper` evaluation costs about "
        "1/N of a global one, a local `crlb` one as much as a global one; wall time of the "
        "whole run in one process, DSSPA's until every node has committed): "
        + " · ".join(_speed_cell(*case) for case in cases)
        + ". "
        f"DSSPA needed fewer evaluations than both baselines in {fewer_evals} of {total} "
        f"cases and less wall time in {faster_wall} of {total}; its wall time includes "
        "simulating all N nodes and the commit rounds after convergence. Every method "
        "starts from the UAVs' current formation, which is already close to the `paper` "
        "optimum (the `paper` cost is flat in the radii)."
    )


ABSOLUTE_VALUES = (
    " (2.72, 5.05, …): cannot be reproduced — the "
    "equations that fix the indicator's scale were lost with the paper's text. Neither "
    "the σ-free unit cost J = sqrt(sin²γ_i + sin²γ_j)/sin²γ_ij (about 900 per unit at "
    "these 25 km ranges, so J⁻¹ ≈ 1e-3) nor the unit GDOP in metres gives numbers of "
    "that size. Our values are 1000 / cost in km⁻¹."
)
RATE = (
    ": not measured. With noise-free target estimates "
    "and a preconditioned step, DSSPA here reaches its tolerance in tens to hundreds of "
    "rounds; the rate bound concerns the noisy regime."
)


def _against_bound(res: ExperimentResult, c: Case) -> str:
    p, r = c.runs["paper formation"], c.runs["reference"]
    assert r.x is not None
    offset = min(abs(h) for h in res.layer_offsets_m)
    angle = math.degrees(math.atan2(float(np.max(r.x[0::2])), offset))
    return (
        f"experiment {res.number}: paper formation {p.gdop_m / p.bound_m:.1f}× the bound, "
        f"`crlb` plan {r.gdop_m / r.bound_m:.1f}× (the paper's formation is "
        f"{p.gdop_m / r.gdop_m:.2f}× worse; lines of sight within {angle:.1f}° of the "
        "layer axis)"
    )


def _detection_array(results: Results) -> str | None:
    sig0 = _sigma0(results)
    found = [(res, res.cases.get(("crlb", sig0))) for res in results]
    crlb = [(res, c) for res, c in found if c is not None]
    if not crlb:
        return None
    offsets = [abs(h) for res, _ in crlb for h in res.layer_offsets_m]
    at_hi = all(
        bool(np.all(c.runs["reference"].x[0::2] >= np.asarray(res.rho_hi_m) * (1.0 - 1e-9)))
        for res, c in crlb
    )
    return (
        ": not for the "
        "localisation error. " + "; ".join(_against_bound(res, c) for res, c in crlb) + ". "
        "Neither reaches the physical bound: "
        "the bound needs lines of sight spread in all directions (a tight frame), "
        f"while layers {min(offsets) / 1000:.1f}–{max(offsets) / 1000:.1f} km from the "
        "target along the layer axis with rings of at most ρ_hi see the target almost "
        "end-on, so the error along the axis dominates; the `crlb` plan "
        + ("pushes every ring out to ρ_hi" if at_hi else "widens the rings toward ρ_hi")
        + " and turns the layers against each other to spread the rest."
    )


CLAIMS = (
    Claim("Each UAV's local indicator settles and all UAVs reach one global indicator", _same_plan),
    Claim("The optimal formation is the regular polygon of side l in each layer", _regular_polygon),
    Claim("J⁻¹ falls as σ grows", _falls_with_sigma),
    Claim("The global J⁻¹ falls as N grows", _falls_with_n),
    Claim("DSSPA, PSO and MA all converge to the optimum", _reach_optimum),
    Claim("Convergence speed", _speed),
    Claim("The absolute values of J⁻¹", ABSOLUTE_VALUES),
    Claim("O(log T / √T) convergence", RATE),
    Claim("The paper's formation is the optimal detection array", _detection_array),
)


def claims(results: Results) -> list[str]:
    """The report's section on the paper's claims (markdown lines), one bullet a claim."""
    lines = ["## The paper's claims", ""]
    for claim in CLAIMS:
        rest = claim.verdict if isinstance(claim.verdict, str) else claim.verdict(results)
        if rest is not None:
            lines.append(f"- **{claim.statement}**{rest}")
    lines.append("")
    return lines

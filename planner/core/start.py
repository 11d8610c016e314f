"""What every node computes before round 0, from the problem alone: start, model, step.

1. **The start** x_s: ``scan`` (default) takes the best point of the layer scan
   (:mod:`planner.core.scan`) and polishes it by Levenberg–Marquardt on the global cost
   (:func:`polish`; centralised, the same on every node) — the global start, in the
   optimum's basin; ``current`` keeps the UAVs' formation ``x_init`` (the paper's start,
   which the experiments reproduce).
2. **The model** at x_s (:func:`planner.core.surrogate.network_model`): the totals the
   trackers are measured against.
3. **The step** (:func:`descent_matrix`): S = α (P/N)^½ (I − V Vᵀ) (P/N)^½ with the diagonal
   preconditioner P, the constant step α = 1/λ_max of the preconditioned Hessian
   K = (P/N)^½ H (P/N)^½ and V its flat eigenvectors (|λ| ≤ 1e-7 λ_max: the common rotation,
   every rotation of ``paper``), along which the cost does not change and noisy estimates
   would otherwise walk the copies at random.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.core import formation as fm
from planner.core.objectives import Problem
from planner.core.scan import layer_scan
from planner.core.surrogate import NetworkModel, descent_matrix, held, network_model

START_MODES = ("scan", "current")
"""``scan``: the global start of the layer scan; ``current``: the UAVs' formation."""


@dataclass(frozen=True)
class Start:
    """The common start of every node, the network's model there, and the step.

    Attributes:
        x: the start x_s ``(n,)``.
        model: the network's model at x_s (:class:`planner.core.surrogate.NetworkModel`).
        cost: Φ(x_s).
        precond: the diagonal preconditioner P ``(n,)``.
        alpha: the step α.
        step: the step matrix S ``(n, n)`` (:func:`descent_matrix`).
        evaluations: sensor evaluations spent, in units of one evaluation of the global
            cost (N sensors): the scan's tables, the polish, the model's differences.
        mode: ``scan`` or ``current``.
    """

    x: np.ndarray
    model: NetworkModel
    cost: float
    precond: np.ndarray
    alpha: float
    step: np.ndarray
    evaluations: float
    mode: str


def compute_start(
    problem: Problem, mode: str = "scan", *, scale: float = 1.0, reach: float = 30.0
) -> Start:
    """The :class:`Start` of ``problem`` (a pure function: the same on every node);
    ``scale`` multiplies the step α."""
    if mode not in START_MODES:
        raise ValueError(f"start must be one of {START_MODES}, got {mode!r}")
    evaluations = 0.0
    x = np.array(problem.x_init, float)
    if mode == "scan":
        x, evaluations = layer_scan(problem)
        x, model, spent = polish(problem, x)
        evaluations += spent
    else:
        model = network_model(problem, x)
    p, alpha, step = descent_matrix(problem, x, model, scale=scale, reach=reach)
    cost = problem.global_cost(x)
    return Start(x, model, cost, p, alpha, step, evaluations + model.evaluations + 1.0, mode)


def polish(
    problem: Problem, x0: np.ndarray, *, iterations: int = 60
) -> tuple[np.ndarray, NetworkModel, float]:
    """Projected Levenberg–Marquardt from x0 on the global cost, centralised (the same on
    every node): (end, the network model there, evaluations spent).

    Per iteration, with g and H of :func:`~planner.core.surrogate.network_model`: the
    radii at a bound whose gradient points out are held; on the others, in the scaling
    D = |diag H|, d = −(H_FF + μ D_FF)⁻¹ g_F with μ ≥ −λ_min + 1e-2 λ_max at first (so that
    the matrix is positive definite where the start sits near a saddle); the step
    x ← Ω(x + d) is taken if the cost falls by at least a quarter of the model's prediction
    −(gᵀd + ½ dᵀHd) (then μ ← μ/3, never below −λ_min + 1e-9 λ_max), else μ ← 4μ.
    Stops when the relative step is below 1e-13, the predicted gain below 1e-15 of the cost,
    or after ``iterations``.
    """
    x = problem.project(np.asarray(x0, float))
    model = network_model(problem, x)
    spent = model.evaluations
    cost = problem.global_cost(x)
    mu = None
    for _ in range(iterations):
        d, mu, floor = _lm_direction(problem, x, model, mu)
        trial = problem.project(x + d)
        step = trial - x
        step[1::2] = fm.wrap_angle(step[1::2])
        predicted = -float(model.gradient @ step + 0.5 * step @ model.hessian @ step)
        if 0.0 <= predicted < 1e-15 * abs(cost) and mu <= 10.0 * floor:  # nothing to gain
            break
        c = problem.global_cost(trial)
        spent += 1.0
        if predicted > 0.0 and cost - c >= 0.25 * predicted:
            small = _relative_step(trial, x) < 1e-13
            x, cost = trial, c
            model = network_model(problem, x)
            spent += model.evaluations
            mu = max(mu / 3.0, floor)
            if small:
                break
        else:
            if _relative_step(trial, x) < 1e-13:
                break
            mu *= 4.0
    return x, model, spent


def _lm_direction(
    problem: Problem, x: np.ndarray, model: NetworkModel, mu: float | None
) -> tuple[np.ndarray, float, float]:
    """(the step of :func:`polish` at x, the μ used, μ's floor)."""
    g = model.gradient
    free = ~held(problem, x, g)
    h = 0.5 * (model.hessian + model.hessian.T)[np.ix_(free, free)]
    scale = np.sqrt(np.maximum(np.abs(np.diag(h)), 1e-300))
    hs = h / np.outer(scale, scale)
    lam = np.linalg.eigvalsh(hs) if len(hs) else np.zeros(1)
    top = max(float(np.max(np.abs(lam))), 1e-300)
    floor = max(0.0, -float(lam[0])) + 1e-9 * top
    if mu is None:
        mu = max(0.0, -float(lam[0])) + 1e-2 * top
    mu = max(mu, floor)
    d = np.zeros(problem.dim)
    if len(hs):
        d[free] = -np.linalg.solve(hs + mu * np.eye(len(hs)), g[free] / scale) / scale
    return d, mu, floor


def _relative_step(a: np.ndarray, b: np.ndarray) -> float:
    d_rho = np.abs(a[0::2] - b[0::2]) / np.maximum(np.abs(a[0::2]), np.abs(b[0::2]))
    d_phi = np.abs(fm.wrap_angle(a[1::2] - b[1::2]))
    return float(max(d_rho.max(initial=0.0), d_phi.max(initial=0.0)))

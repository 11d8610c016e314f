"""Geometry kernels of the objectives: network GDOP and unit GDOPs with their gradients.

Pure numpy on arrays of slot positions; :mod:`planner.core.objectives` composes them.
Lines of sight are d = T − S; gradients are with respect to the sensor positions S.
Network GDOP G = sqrt(tr F⁻¹): dG = −tr(F⁻² dF)/(2G), so with A = F⁻²,
∂G/∂S_i = ∂_d tr(A F_i(d))/(2G). Unit GDOP (paper eq. 22), exact U = sqrt(σi²Ri² + σj²Rj²)
Ri Rj/|di × dj| or simplified U* = l sqrt(σi² + σj²)/γ², and ∂U/∂S = −U ∂log U/∂d.
"""

from __future__ import annotations

import math

import numpy as np

from planner.core import gdop


def network_gdop_and_grad(
    p: np.ndarray,
    target: np.ndarray,
    sigma: np.ndarray,
    error_model: str,
    axis: np.ndarray,
    want_grad: bool,
) -> tuple[float, np.ndarray | None]:
    """Network GDOP G of sensors ``p`` ``(N, 3)`` and ∂G/∂p ``(N, 3)``.

    dG = −trace(F⁻² dF) / (2G); with A = F⁻², ∂G/∂S_i = ∂_d tr(A F_i(d)) / (2G) at
    d = T − S_i (the minus of ∂d/∂S cancels the one of dG).
    """
    d = target - p
    r2 = np.einsum("ij,ij->i", d, d)
    s2 = sigma**2
    if error_model == "isotropic":
        # F = Σ c_i (I − u_i u_iᵀ), c_i = 1/(σ_i² R_i²)
        c = 1.0 / (s2 * r2)
        info = np.eye(3) * c.sum() - np.einsum("i,ij,ik->jk", c / r2, d, d)
    else:
        info = gdop.fisher_information(p, target, sigma, error_model, axis)
    g_val = gdop.gdop_from_information(info)
    if not want_grad:
        return g_val, None
    if not math.isfinite(g_val):
        return g_val, np.zeros_like(p)
    inv = np.linalg.inv(info)
    a_mat = inv @ inv
    if error_model == "isotropic":
        ad = d @ a_mat  # A symmetric
        dad = np.einsum("ij,ij->i", ad, d)
        tr_a = float(np.trace(a_mat))
        # φ(d) = tr A /(σ² R²) − dᵀAd /(σ² R⁴)
        grad_d = (
            (-2.0 * tr_a / (s2 * r2**2))[:, None] * d
            - (2.0 / (s2 * r2**2))[:, None] * ad
            + (4.0 * dad / (s2 * r2**3))[:, None] * d
        )
    else:
        grad_d = _azel_trace_grad(d, sigma, a_mat, axis)
    return g_val, grad_d / (2.0 * g_val)


def network_gdop_batch(
    p: np.ndarray, targets: np.ndarray, sigma: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Isotropic network GDOP of many formations ``(M, N, 3)`` and ∂G/∂p ``(M, N, 3)``."""
    d = targets[:, None, :] - p
    r2 = np.einsum("mij,mij->mi", d, d)
    s2 = (sigma**2)[None, :]
    c = 1.0 / (s2 * r2)
    info = np.eye(3)[None] * c.sum(axis=1)[:, None, None] - np.einsum(
        "mi,mij,mik->mjk", c / r2, d, d
    )
    eig = np.linalg.eigvalsh(0.5 * (info + np.swapaxes(info, 1, 2)))
    ok = (eig[:, 0] > eig[:, -1] * 1e-14) & (eig[:, 0] > 0.0)
    g_val = np.full(len(p), np.inf)
    grad = np.zeros_like(p)
    if not np.any(ok):
        return g_val, grad
    inv = np.linalg.inv(info[ok])
    g_val[ok] = np.sqrt(np.sum(1.0 / eig[ok], axis=1))
    a_mat = inv @ inv
    dd = d[ok]
    rr = r2[ok]
    ss = np.broadcast_to(s2, rr.shape)
    ad = np.einsum("mij,mjk->mik", dd, a_mat)
    dad = np.einsum("mij,mij->mi", ad, dd)
    tr_a = np.trace(a_mat, axis1=1, axis2=2)[:, None]
    grad_d = (
        (-2.0 * tr_a / (ss * rr**2))[..., None] * dd
        - (2.0 / (ss * rr**2))[..., None] * ad
        + (4.0 * dad / (ss * rr**3))[..., None] * dd
    )
    grad[ok] = grad_d / (2.0 * g_val[ok])[:, None, None]
    return g_val, grad


def unit_kernel(
    di: np.ndarray, dj: np.ndarray, si2: np.ndarray, sj2: np.ndarray, form: str, base: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit GDOPs of lines of sight ``di``, ``dj`` (``(..., 3)``, d = T − S) and ∂U/∂S_i,
    ∂U/∂S_j (``(..., 3)``); σ² arrays broadcast against ``di[..., 0]``."""
    w = _cross(di, dj)
    m = np.sqrt(np.einsum("...k,...k->...", w, w))
    ri2 = np.einsum("...k,...k->...", di, di)
    rj2 = np.einsum("...k,...k->...", dj, dj)
    with np.errstate(divide="ignore", invalid="ignore"):
        if form == "exact":
            nn = si2 * ri2 + sj2 * rj2
            cost = np.sqrt(nn) * np.sqrt(ri2) * np.sqrt(rj2) / m
            dm_di = _cross(dj, w) / m[..., None]
            dm_dj = _cross(w, di) / m[..., None]
            dlog_di = (si2 / nn)[..., None] * di + di / ri2[..., None] - dm_di / m[..., None]
            dlog_dj = (sj2 / nn)[..., None] * dj + dj / rj2[..., None] - dm_dj / m[..., None]
        else:
            c = np.einsum("...k,...k->...", di, dj)
            gamma = np.arctan2(m, c)
            cost = base * np.sqrt(si2 + sj2) / gamma**2
            denom = (m**2 + c**2)[..., None]
            dg_di = (c[..., None] * _cross(dj, w) / m[..., None] - m[..., None] * dj) / denom
            dg_dj = (c[..., None] * _cross(w, di) / m[..., None] - m[..., None] * di) / denom
            dlog_di = -2.0 * dg_di / gamma[..., None]
            dlog_dj = -2.0 * dg_dj / gamma[..., None]
    return cost, -cost[..., None] * dlog_di, -cost[..., None] * dlog_dj


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of ``(N, 3)`` arrays (faster than ``np.cross`` for small N)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _azel_info_trace(d: np.ndarray, sigma: np.ndarray, a_mat: np.ndarray, n: np.ndarray):
    """tr(A F_i(d)) of the azel model for each row of d (works on complex input)."""
    along = d @ n
    horiz = d - along[:, None] * n
    rho = np.sqrt(np.sum(horiz * horiz, axis=1))
    r2 = rho**2 + along**2
    u_h = horiz / rho[:, None]
    g_phi = np.cross(n, u_h) / rho[:, None]
    g_theta = (rho[:, None] * n - along[:, None] * u_h) / r2[:, None]
    q_phi = np.einsum("ij,jk,ik->i", g_phi, a_mat, g_phi)
    q_theta = np.einsum("ij,jk,ik->i", g_theta, a_mat, g_theta)
    return (q_phi + q_theta) / sigma**2


def _azel_trace_grad(d: np.ndarray, sigma: np.ndarray, a_mat: np.ndarray, n: np.ndarray):
    """∂_d tr(A F_i(d)) ``(N, 3)`` by complex-step differentiation (step 1e-20 · |d|)."""
    out = np.empty_like(d)
    scale = np.linalg.norm(d, axis=1)
    h = 1e-20 * scale
    for k in range(3):
        dc = d.astype(complex)
        dc[:, k] += 1j * h
        out[:, k] = _azel_info_trace(dc, sigma, a_mat, n).imag / h
    return out


def unit_costs(
    p: np.ndarray,
    target: np.ndarray,
    sigma: np.ndarray,
    units: np.ndarray,
    form: str,
    baseline_m: float,
    want_grad: bool,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Unit GDOPs ``(U,)`` of the slot-row pairs ``units`` ``(U, 2)`` of sensors ``p``
    ``(N, 3)`` and, if asked, the gradient of their sum w.r.t. p ``(N, 3)``."""
    if len(units) == 0:
        return np.zeros(0), (np.zeros_like(p) if want_grad else None)
    i, j = units[:, 0], units[:, 1]
    di, dj = target - p[i], target - p[j]
    si2, sj2 = sigma[i] ** 2, sigma[j] ** 2
    if not want_grad:
        return unit_cost_only(di, dj, si2, sj2, form, baseline_m), None
    cost, g_i, g_j = unit_kernel(di, dj, si2, sj2, form, baseline_m)
    dp = np.zeros_like(p)
    np.add.at(dp, i, g_i)
    np.add.at(dp, j, g_j)
    return cost, dp


def unit_cost_only(
    di: np.ndarray, dj: np.ndarray, si2: np.ndarray, sj2: np.ndarray, form: str, base: float
) -> np.ndarray:
    """The unit GDOPs of :func:`unit_kernel` without their gradients."""
    w = _cross(di, dj)
    m = np.sqrt(np.einsum("...k,...k->...", w, w))
    ri2 = np.einsum("...k,...k->...", di, di)
    rj2 = np.einsum("...k,...k->...", dj, dj)
    with np.errstate(divide="ignore", invalid="ignore"):
        if form == "exact":
            return np.sqrt(si2 * ri2 + sj2 * rj2) * np.sqrt(ri2) * np.sqrt(rj2) / m
        gamma = np.arctan2(m, np.einsum("...k,...k->...", di, dj))
        return base * np.sqrt(si2 + sj2) / gamma**2

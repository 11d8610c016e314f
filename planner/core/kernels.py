"""Geometry kernels of the objectives: Fisher information, network and unit GDOPs, gradients.

Pure numpy on arrays of slot positions; :mod:`planner.core.objectives` and
:mod:`planner.core.terms` compose them. Lines of sight are d = T − S; gradients are with
respect to the sensor positions S. Network GDOP G = sqrt(tr F⁻¹), F = Σ_i F_i:
dG = −tr(F⁻² dF)/(2G), so with A = F⁻², ∂G/∂S_i = ∂_d tr(A F_i(d))/(2G) (the minus of
∂d/∂S cancels the one of dG). Unit GDOP (paper eq. 22), exact U = sqrt(σi²Ri² + σj²Rj²)
Ri Rj/|di × dj| or simplified U* = l sqrt(σi² + σj²)/γ², and ∂U/∂S = −U ∂log U/∂d.
A symmetric 3 × 3 matrix travels as 6 numbers (xx, yy, zz, xy, xz, yz): :func:`sym_pack`.
"""

from __future__ import annotations

import math

import numpy as np

_IJ = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
_ROWS = np.array([i for i, _ in _IJ])
_COLS = np.array([j for _, j in _IJ])


def sym_pack(m: np.ndarray) -> np.ndarray:
    """Symmetric matrices ``(..., 3, 3)`` as ``(..., 6)``: (xx, yy, zz, xy, xz, yz)."""
    return np.asarray(m)[..., _ROWS, _COLS]


def sym_unpack(v: np.ndarray) -> np.ndarray:
    """The inverse of :func:`sym_pack`: ``(..., 6)`` → ``(..., 3, 3)``."""
    v = np.asarray(v, float)
    out = np.empty((*v.shape[:-1], 3, 3))
    out[..., _ROWS, _COLS] = v
    out[..., _COLS, _ROWS] = v
    return out


def sensor_information(
    d: np.ndarray, sigma: np.ndarray, error_model: str, axis: np.ndarray
) -> np.ndarray:
    """Each sensor's own Fisher information F_i ``(M, 3, 3)`` from its line of sight d ``(M, 3)``.

    isotropic: F_i = (R² I − d dᵀ)/(σ² R⁴); azel: F_i = (g_φ g_φᵀ + g_θ g_θᵀ)/σ² (MODEL §3).
    """
    d = np.asarray(d, float)
    s2 = np.asarray(sigma, float) ** 2
    if error_model == "isotropic":
        r2 = np.einsum("ij,ij->i", d, d)
        c = 1.0 / (s2 * r2)
        out = -(c / r2)[:, None, None] * (d[:, :, None] * d[:, None, :])
        out[:, [0, 1, 2], [0, 1, 2]] += c[:, None]
        return out
    g_phi, g_theta = _azel_rows(d, axis)
    return (g_phi[:, :, None] * g_phi[:, None, :] + g_theta[:, :, None] * g_theta[:, None, :]) / s2[
        :, None, None
    ]


def trace_gradient(
    d: np.ndarray, sigma: np.ndarray, a_mat: np.ndarray, error_model: str, axis: np.ndarray
) -> np.ndarray:
    """∂_d tr(A F_i(d)) ``(M, 3)`` of each sensor; A symmetric, ``(3, 3)`` or ``(M, 3, 3)``.

    isotropic: tr(A F_i) = tr A/(σ²R²) − dᵀAd/(σ²R⁴), so
    ∂_d = −2 tr A d/(σ²R⁴) − 2 A d/(σ²R⁴) + 4 dᵀAd d/(σ²R⁶); azel: complex-step
    differentiation (exact to rounding).
    """
    d = np.asarray(d, float)
    a = np.broadcast_to(np.asarray(a_mat, float), (len(d), 3, 3))
    s2 = np.asarray(sigma, float) ** 2
    if error_model != "isotropic":
        return _azel_trace_grad(d, np.sqrt(s2), a, axis)
    r2 = np.einsum("ij,ij->i", d, d)
    ad = np.einsum("ij,ijk->ik", d, a)
    dad = np.einsum("ij,ij->i", ad, d)
    tr_a = a[:, 0, 0] + a[:, 1, 1] + a[:, 2, 2]
    k = 1.0 / (s2 * r2**2)
    return (
        (-2.0 * tr_a * k)[:, None] * d - (2.0 * k)[:, None] * ad + (4.0 * dad * k / r2)[:, None] * d
    )


def gdop_and_weight(info: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """G = sqrt(tr F⁻¹) ``(M,)`` and A = F⁻² ``(M, 3, 3)`` of information matrices ``(M, 3, 3)``.

    Where F is not finite or not positive definite (Sylvester's criterion on the leading
    minors), G is ``inf`` and A is zero.
    """
    f = np.asarray(info, float)
    ok = np.all(np.isfinite(f), axis=(1, 2))
    f = np.where(ok[:, None, None], f, 0.0)
    m2 = f[:, 0, 0] * f[:, 1, 1] - f[:, 0, 1] * f[:, 1, 0]
    ok &= (f[:, 0, 0] > 0.0) & (m2 > 0.0) & (np.linalg.det(f) > 0.0)
    g = np.full(len(f), math.inf)
    a = np.zeros_like(f)
    if np.any(ok):
        inv = np.linalg.inv(f[ok])
        g[ok] = np.sqrt(inv[:, 0, 0] + inv[:, 1, 1] + inv[:, 2, 2])
        a[ok] = inv @ inv
    return g, a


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
    d = T − S_i.
    """
    d = target - p
    info = sensor_information(d, sigma, error_model, axis).sum(axis=0)
    g, a = gdop_and_weight(info[None])
    g_val = float(g[0])
    if not want_grad:
        return g_val, None
    if not math.isfinite(g_val):
        return g_val, np.zeros_like(p)
    return g_val, trace_gradient(d, sigma, a[0], error_model, axis) / (2.0 * g_val)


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
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _azel_rows(d: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """g_φ = u_⊥/ρ and g_θ = (ρ n − (d·n) u_h)/R² of each row of d (complex input works)."""
    along = d @ n
    horiz = d - along[:, None] * n
    rho = np.sqrt(np.sum(horiz * horiz, axis=1))
    r2 = rho**2 + along**2
    u_h = horiz / rho[:, None]
    g_phi = _cross(np.broadcast_to(n, u_h.shape), u_h) / rho[:, None]
    g_theta = (rho[:, None] * n - along[:, None] * u_h) / r2[:, None]
    return g_phi, g_theta


def _azel_info_trace(d: np.ndarray, sigma: np.ndarray, a_mat: np.ndarray, n: np.ndarray):
    """tr(A_m F_m(d_m)) of the azel model for each row of d (works on complex input)."""
    g_phi, g_theta = _azel_rows(d, n)
    q_phi = np.einsum("ij,ijk,ik->i", g_phi, a_mat, g_phi)
    q_theta = np.einsum("ij,ijk,ik->i", g_theta, a_mat, g_theta)
    return (q_phi + q_theta) / sigma**2


def _azel_trace_grad(d: np.ndarray, sigma: np.ndarray, a_mat: np.ndarray, n: np.ndarray):
    """∂_d tr(A F_i(d)) ``(N, 3)`` by complex-step differentiation (step 1e-20 · |d|)."""
    out = np.empty_like(d)
    h = 1e-20 * np.linalg.norm(d, axis=1)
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

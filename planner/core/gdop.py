"""Geometric dilution of precision of a bearing-only formation.

Network GDOP (metres) = sqrt(trace(F⁻¹)), F = Σ_i F_i the Fisher information of the
whole formation about the target position — the root-mean-square error bound (CRLB) of
any unbiased position estimate.

Per-sensor information, d_i = T − S_i, R_i = |d_i|, u_i = d_i / R_i:

- ``isotropic``: F_i = (I − u_i u_iᵀ) / (σ_i² R_i²)
- ``azel``: F_i = (g_φ g_φᵀ + g_θ g_θᵀ) / σ_i² with g_φ = u_⊥/ρ_i and
  g_θ = (ρ_i n − (d_i·n) u_h)/R_i² (ρ_i the distance in the layer plane, u_h the in-plane
  unit vector toward T, u_⊥ = n × u_h).

The isotropic model works in 2-D too (points ``(N, 2)``): then F_i = u_⊥ u_⊥ᵀ/(σ_i²R_i²)
and two sensors give exactly the unit formula of :func:`unit_gdop`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from planner.errors import GeometryError

ERROR_MODELS = ("isotropic", "azel")


def _geometry(sensors: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s = np.atleast_2d(np.asarray(sensors, float))
    d = np.asarray(target, float) - s
    r = np.linalg.norm(d, axis=1)
    if np.any(r <= 0.0):
        raise GeometryError("a sensor coincides with the target")
    return s, d, r


def fisher_information(
    sensors_enu: np.ndarray,
    target_enu: np.ndarray,
    sigma_rad: np.ndarray | float,
    model: str = "isotropic",
    axis: np.ndarray | None = None,
) -> np.ndarray:
    """Fisher information F (``(D, D)``, 1/m²) of sensors ``(N, D)`` about the target ``(D,)``.

    ``axis`` (unit layer normal, ENU) is needed by ``azel`` only.
    """
    s, d, r = _geometry(sensors_enu, target_enu)
    sigma = np.broadcast_to(np.asarray(sigma_rad, float), (len(s),))
    dim = s.shape[1]
    if model == "isotropic":
        u = d / r[:, None]
        c = 1.0 / (sigma * r) ** 2
        proj = np.eye(dim)[None] - u[:, :, None] * u[:, None, :]
        return np.einsum("i,ijk->jk", c, proj)
    if model == "azel":
        if axis is None or dim != 3:
            raise ValueError("the azel model needs 3-D positions and the layer axis")
        n = np.asarray(axis, float)
        along = d @ n
        horiz = d - along[:, None] * n
        rho = np.linalg.norm(horiz, axis=1)
        if np.any(rho < 1e-9 * r):
            raise GeometryError("a line of sight is along the layer axis: azimuth undefined")
        u_h = horiz / rho[:, None]
        g_phi = np.cross(n, u_h) / rho[:, None]
        g_theta = (rho[:, None] * n - along[:, None] * u_h) / (r**2)[:, None]
        w = 1.0 / sigma**2
        return np.einsum("i,ij,ik->jk", w, g_phi, g_phi) + np.einsum(
            "i,ij,ik->jk", w, g_theta, g_theta
        )
    raise ValueError(f"error model must be one of {ERROR_MODELS}, got {model!r}")


def gdop_from_information(info: np.ndarray) -> float:
    """sqrt(trace(F⁻¹)); ``inf`` where F is singular (target unobservable)."""
    eig = np.linalg.eigvalsh(0.5 * (info + info.T))
    if eig[0] <= eig[-1] * 1e-14 or eig[0] <= 0.0:
        return float("inf")
    return float(np.sqrt(np.sum(1.0 / eig)))


def network_gdop(
    sensors_enu: np.ndarray,
    target_enu: np.ndarray,
    sigma_rad: np.ndarray | float,
    model: str = "isotropic",
    axis: np.ndarray | None = None,
) -> float:
    """Network GDOP in metres: sqrt(trace(F⁻¹)) of the whole formation."""
    return gdop_from_information(
        fisher_information(sensors_enu, target_enu, sigma_rad, model, axis)
    )


def gdop_bound(
    sensors_enu: np.ndarray,
    target_enu: np.ndarray,
    sigma_rad: np.ndarray | float,
    model: str = "isotropic",
    axis: np.ndarray | None = None,
) -> float:
    """Lower bound on the network GDOP at the sensors' ranges, whatever their directions.

    trace(F⁻¹) ≥ D² / trace(F) (harmonic–arithmetic mean of the eigenvalues), equality
    only when F is a multiple of I (a tight frame of lines of sight). For ``isotropic`` in
    3-D trace(F_i) = 2 c_i, c_i = 1/(σ_i² R_i²), so GDOP ≥ 3 / sqrt(2 Σ c_i) =
    3σR/sqrt(2N) at a common range; for ``azel`` trace(F_i) = (1/ρ_i² + 1/R_i²)/σ_i².
    """
    return _bound_of(fisher_information(sensors_enu, target_enu, sigma_rad, model, axis))


def _bound_of(info: np.ndarray) -> float:
    """D / sqrt(trace F): the bound of :func:`gdop_bound` from the information F."""
    return float(info.shape[0] / np.sqrt(np.trace(info)))


def gdop_and_bound(
    positions_by_id: Mapping[int, np.ndarray],
    sigma_by_id: Mapping[int, float],
    target_enu: np.ndarray,
    model: str = "isotropic",
    axis: np.ndarray | None = None,
) -> tuple[float, float]:
    """(network GDOP, physical lower bound) in metres of sensors keyed by UAV id, each with
    its σ (rad): the GDOP figures of a plan."""
    ids = sorted(positions_by_id)
    sensors = np.array([positions_by_id[i] for i in ids])
    sigma = np.array([sigma_by_id[i] for i in ids])
    info = fisher_information(sensors, target_enu, sigma, model, axis)
    return gdop_from_information(info), _bound_of(info)


def unit_gdop(
    s_i: np.ndarray, s_j: np.ndarray, target: np.ndarray, sigma_i: float, sigma_j: float
) -> float:
    """GDOP of one observation unit (S_i, S_j, T) as a plane triangle (paper eq. 22).

    GDOP_ij = sqrt(σ_i² R_i² + σ_j² R_j²) / |sin γ_ij|, γ_ij the apex angle at T (LSSA).
    """
    t = np.asarray(target, float)
    a = t - np.asarray(s_i, float)
    b = t - np.asarray(s_j, float)
    r_i, r_j = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    sin_g = float(np.linalg.norm(_cross(a, b))) / (r_i * r_j)
    if sin_g <= 1e-15:
        return float("inf")
    return float(np.sqrt((sigma_i * r_i) ** 2 + (sigma_j * r_j) ** 2) / sin_g)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if a.shape[-1] == 2:
        return np.array([a[0] * b[1] - a[1] * b[0]])
    return np.cross(a, b)


def unit_cost_exact(gamma_i: float, gamma_j: float, gamma_ij: float) -> float:
    """The paper's unit cost J = sqrt(sin²γ_i + sin²γ_j) / sin²γ_ij (eq. 23; GDOP = σ l J)."""
    return float(np.sqrt(np.sin(gamma_i) ** 2 + np.sin(gamma_j) ** 2) / np.sin(gamma_ij) ** 2)


def unit_cost_simplified(separation_rad: float) -> float:
    """The paper's small-angle unit cost J* = √2 / γ_ij² (eq. 26).

    γ_ij is the line-of-sight separation angle of the unit — the paper's azimuth
    difference φ_i − φ_j measured in the unit's own observation plane (the plane of
    S_i, S_j and T), not in the layer plane. Valid when γ_ij and the unit's tilt Δδ are
    small (see docs/model.md).
    """
    return float(np.sqrt(2.0) / separation_rad**2)


def triangle_angles(
    s_i: np.ndarray, s_j: np.ndarray, target: np.ndarray
) -> tuple[float, float, float]:
    """Base angles γ_i (at S_i), γ_j (at S_j) and apex angle γ_ij (at T) of the unit triangle."""
    s_i, s_j, t = (np.asarray(v, float) for v in (s_i, s_j, target))

    def angle(at: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
        u, v = p - at, q - at
        c = float(u @ v) / (np.linalg.norm(u) * np.linalg.norm(v))
        return float(np.arccos(np.clip(c, -1.0, 1.0)))

    return angle(s_i, s_j, t), angle(s_j, s_i, t), angle(t, s_i, s_j)

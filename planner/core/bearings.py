"""Bearing measurements and triangulation.

A sensor at S measures the azimuth φ and elevation θ of the target T about the layer
basis (see :mod:`planner.core.frames`). Two lines of sight intersect at the midpoint of their
common perpendicular; N lines are combined by weighted least squares followed by a few
Gauss–Newton steps on the measurements (maximum likelihood under Gaussian errors).

Error models (the same names as :mod:`planner.core.gdop`):

- ``isotropic``: the measured unit direction deviates from the true one by an angle of
  standard deviation σ in each direction normal to it;
- ``azel``: independent errors σ on azimuth and on elevation.
"""

from __future__ import annotations

import numpy as np

from planner.errors import GeometryError

ERROR_MODELS = ("isotropic", "azel")


def measure(
    sensors_enu: np.ndarray, target_enu: np.ndarray, basis: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """True azimuth and elevation (radians, ``(N,)``) of ``target`` from ``sensors (N, 3)``."""
    d = (np.asarray(target_enu, float) - np.atleast_2d(sensors_enu)) @ basis
    return np.arctan2(d[:, 1], d[:, 0]), np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))


def direction(azimuth_rad: np.ndarray, elevation_rad: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Unit ENU directions ``(N, 3)`` for azimuths and elevations ``(N,)``.

    u = cos θ cos φ e1 + cos θ sin φ e2 + sin θ n.
    """
    az = np.atleast_1d(azimuth_rad)
    el = np.atleast_1d(elevation_rad)
    local = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)
    return local @ basis.T


def noisy_directions(
    sensors_enu: np.ndarray,
    target_enu: np.ndarray,
    sigma_rad: np.ndarray,
    basis: np.ndarray,
    model: str,
    rng: np.random.Generator,
) -> np.ndarray:
    """One noisy measurement per sensor, returned as unit directions ``(N, 3)``.

    ``isotropic``: u' = normalise(u + σ (a b1 + c b2)), a, c ~ N(0, 1), (b1, b2) ⊥ u.
    ``azel``: φ' = φ + σ a, θ' = θ + σ c.
    """
    sensors = np.atleast_2d(sensors_enu)
    sigma = np.broadcast_to(np.asarray(sigma_rad, float), (len(sensors),))
    az, el = measure(sensors, target_enu, basis)
    if model == "azel":
        return direction(
            az + sigma * rng.standard_normal(len(sensors)),
            el + sigma * rng.standard_normal(len(sensors)),
            basis,
        )
    if model != "isotropic":
        raise ValueError(f"error model must be one of {ERROR_MODELS}, got {model!r}")
    u = direction(az, el, basis)
    b1 = direction(az + np.pi / 2, np.zeros_like(el), basis)  # horizontal, ⊥ u
    b2 = np.cross(u, b1)
    a = rng.standard_normal((len(sensors), 1))
    c = rng.standard_normal((len(sensors), 1))
    v = u + sigma[:, None] * (a * b1 + c * b2)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def intersect_two(
    s_i: np.ndarray, d_i: np.ndarray, s_j: np.ndarray, d_j: np.ndarray, *, tol: float = 1e-12
) -> np.ndarray:
    """Target estimate from two lines of sight S + t d: the midpoint of their common perpendicular.

    Solves for t_i, t_j minimising |S_i + t_i d_i − S_j − t_j d_j|; raises
    :class:`GeometryError` when the lines are parallel (|d_i × d_j| ≤ tol), which covers
    equal bearings and sensors collinear with the target.
    """
    s_i, d_i, s_j, d_j = (np.asarray(v, float) for v in (s_i, d_i, s_j, d_j))
    d_i = d_i / np.linalg.norm(d_i)
    d_j = d_j / np.linalg.norm(d_j)
    cross = np.cross(d_i, d_j)
    sin2 = float(cross @ cross)
    if sin2 <= tol:
        raise GeometryError("lines of sight are parallel: the two bearings do not intersect")
    w = s_i - s_j
    b = float(d_i @ d_j)
    den = 1.0 - b * b
    t_i = (b * float(d_j @ w) - float(d_i @ w)) / den
    t_j = (float(d_j @ w) - b * float(d_i @ w)) / den
    return 0.5 * ((s_i + t_i * d_i) + (s_j + t_j * d_j))


def _least_squares_point(sensors: np.ndarray, dirs: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """argmin_p Σ w_i |(I − d_i d_iᵀ)(p − S_i)|²: solve Σ w_i P_i p = Σ w_i P_i S_i."""
    eye = np.eye(3)
    proj = eye[None] - dirs[:, :, None] * dirs[:, None, :]
    a = np.einsum("i,ijk->jk", weights, proj)
    b = np.einsum("i,ijk,ik->j", weights, proj, sensors)
    if np.linalg.cond(a) > 1e12:
        raise GeometryError("lines of sight are (nearly) parallel: the target is not observable")
    return np.linalg.solve(a, b)


def triangulate(
    sensors_enu: np.ndarray,
    directions_enu: np.ndarray,
    sigma_rad: np.ndarray,
    basis: np.ndarray,
    model: str = "isotropic",
    *,
    gauss_newton_steps: int = 5,
) -> np.ndarray:
    """Maximum-likelihood target position from N ≥ 2 bearing measurements.

    1. weighted least squares on the lines (weights 1/σ_i², then 1/(σ_i R_i)² with the
       ranges of the first estimate);
    2. Gauss–Newton on the measurement residuals: for ``azel`` the wrapped azimuth and
       elevation errors, for ``isotropic`` the component of (m_i − u_i(p)) normal to
       u_i, each divided by σ_i.

    Args:
        sensors_enu: ``(N, 3)`` sensor positions.
        directions_enu: ``(N, 3)`` measured directions (need not be unit).
        sigma_rad: ``(N,)`` or scalar angle errors.
    Returns:
        ``(3,)`` target estimate in ENU metres.
    """
    sensors = np.atleast_2d(np.asarray(sensors_enu, float))
    dirs = np.atleast_2d(np.asarray(directions_enu, float))
    if len(sensors) < 2 or dirs.shape != sensors.shape:
        raise GeometryError("triangulation needs at least two sensors with one direction each")
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    sigma = np.broadcast_to(np.asarray(sigma_rad, float), (len(sensors),))
    p = _least_squares_point(sensors, dirs, 1.0 / sigma**2)
    ranges = np.linalg.norm(p - sensors, axis=1)
    p = _least_squares_point(sensors, dirs, 1.0 / (sigma * np.maximum(ranges, 1e-9)) ** 2)
    if model == "azel":
        meas_az, meas_el = _angles(dirs, basis)
    for _ in range(gauss_newton_steps):
        d = p - sensors
        r = np.linalg.norm(d, axis=1)
        u = d / r[:, None]
        if model == "azel":
            az, el = measure(sensors, p, basis)
            res = np.concatenate([np.angle(np.exp(1j * (meas_az - az))), meas_el - el]) / np.tile(
                sigma, 2
            )
            jac = _azel_jacobian(d, basis) / np.tile(sigma, 2)[:, None]
        else:
            proj = np.eye(3)[None] - u[:, :, None] * u[:, None, :]
            res = (np.einsum("ijk,ik->ij", proj, dirs - u) / sigma[:, None]).reshape(-1)
            jac = (proj / (r * sigma)[:, None, None]).reshape(-1, 3)
        step, *_ = np.linalg.lstsq(jac, res, rcond=None)
        p = p + step
        if np.linalg.norm(step) < 1e-10 * max(1.0, float(np.linalg.norm(p))):
            break
    return p


def _angles(dirs: np.ndarray, basis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    local = dirs @ basis
    return np.arctan2(local[:, 1], local[:, 0]), np.arctan2(
        local[:, 2], np.hypot(local[:, 0], local[:, 1])
    )


def _azel_jacobian(d: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Rows ∂φ_i/∂p then ∂θ_i/∂p (``(2N, 3)``) for d_i = p − S_i (see :mod:`planner.core.gdop`)."""
    n = basis[:, 2]
    along = d @ n
    horiz = d - along[:, None] * n
    rho = np.linalg.norm(horiz, axis=1)
    r2 = np.einsum("ij,ij->i", d, d)
    u_h = horiz / rho[:, None]
    u_perp = np.cross(n, u_h)
    d_phi = u_perp / rho[:, None]
    d_theta = (rho[:, None] * n - along[:, None] * u_h) / r2[:, None]
    return np.vstack([d_phi, d_theta])

"""Bearing-only localisation of an emitter: the measurement model, each node's
Gauss–Newton information, the fused estimate and its covariance, the CRLB of a geometry.

A bearing is the azimuth φ (from East toward North) and elevation θ (above the local
horizontal) of the emitter seen from the sensor, in the local ENU frame of the mission
origin, each with its own standard deviation (σ_φ, σ_θ), taken at time t from the
sensor's position S(t). The emitter's state x is its position p (``static``, 3 numbers)
or its position at a reference time t_r and its velocity (``constant_velocity``,
6 numbers: p(t) = p_r + (t − t_r) v).

For one bearing with d = p(t) − S, ρ = |d_EN|, R = |d| (docs/localisation.md):

    h(x) = (atan2(d_N, d_E), atan2(d_U, ρ))
    ∂φ/∂p = (−d_N, d_E, 0) / ρ²,  ∂θ/∂p = (−d_E d_U / ρ, −d_N d_U / ρ, ρ) / R²
    H = ∂h/∂x = J (static) or [J, (t − t_r) J] (constant velocity)

About a linearisation point x̄ the information form of the Gauss–Newton normal
equations of a set of bearings is Y = Σ Hᵀ R⁻¹ H and y = Σ Hᵀ R⁻¹ (r + H x̄), with
r = z − h(x̄) (the azimuth residual wrapped). Contributions add: the formation's Y and y
are the sums of the nodes', and x̂ = (Y₀ + Y)⁻¹ (y₀ + y) with a common prior (Y₀, y₀)
is one Gauss–Newton step from x̄; iterated at the new estimate it converges to the
maximum-likelihood estimate, with covariance (Y₀ + Y)⁻¹ — the CRLB of the geometry
when evaluated at the true state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import GeometryError

STATIC = "static"
MOVING = "constant_velocity"
MOTIONS = (STATIC, MOVING)


def state_dim(motion: str) -> int:
    """Length of the emitter's state for a motion model."""
    if motion == STATIC:
        return 3
    if motion == MOVING:
        return 6
    raise ValueError(f"motion must be one of {MOTIONS}, got {motion!r}")


@dataclass(frozen=True)
class Bearings:
    """N bearing measurements as arrays (ENU; radians; seconds; metres).

    Attributes:
        t_s: ``(N,)`` times of the measurements (the formation's common clock).
        sensor_enu_m: ``(N, 3)`` the sensors' positions at those times.
        azimuth_rad, elevation_rad: ``(N,)`` the measured angles.
        sigma_az_rad, sigma_el_rad: ``(N,)`` their standard deviations.
    """

    t_s: np.ndarray
    sensor_enu_m: np.ndarray
    azimuth_rad: np.ndarray
    elevation_rad: np.ndarray
    sigma_az_rad: np.ndarray
    sigma_el_rad: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)

    def take(self, mask: np.ndarray | slice) -> Bearings:
        """The bearings selected by a boolean mask or a slice."""
        return Bearings(
            self.t_s[mask],
            self.sensor_enu_m[mask],
            self.azimuth_rad[mask],
            self.elevation_rad[mask],
            self.sigma_az_rad[mask],
            self.sigma_el_rad[mask],
        )

    @staticmethod
    def empty() -> Bearings:
        z = np.zeros(0)
        return Bearings(z, np.zeros((0, 3)), z, z, z, z)

    @staticmethod
    def concat(parts: list[Bearings]) -> Bearings:
        parts = [b for b in parts if len(b)]
        if not parts:
            return Bearings.empty()
        return Bearings(
            *(
                np.concatenate([getattr(b, f) for b in parts])
                for f in (
                    "t_s",
                    "sensor_enu_m",
                    "azimuth_rad",
                    "elevation_rad",
                    "sigma_az_rad",
                    "sigma_el_rad",
                )
            )
        )


def positions_at(x: np.ndarray, t_s: np.ndarray, motion: str, t_ref_s: float) -> np.ndarray:
    """The emitter's position ``(N, 3)`` at times ``t_s`` for state ``x``."""
    x = np.asarray(x, float)
    t = np.atleast_1d(np.asarray(t_s, float))
    if motion == STATIC:
        return np.broadcast_to(x[:3], (len(t), 3))
    return x[:3][None, :] + (t - t_ref_s)[:, None] * x[3:6][None, :]


def azel(sensors_enu: np.ndarray, points_enu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (from East toward North) and elevation of ``points`` seen from ``sensors``."""
    d = np.atleast_2d(points_enu) - np.atleast_2d(sensors_enu)
    return np.arctan2(d[:, 1], d[:, 0]), np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))


def azel_jacobian(sensors_enu: np.ndarray, points_enu: np.ndarray) -> np.ndarray:
    """``(N, 2, 3)``: rows ∂φ/∂p and ∂θ/∂p of each bearing about the point.

    Raises:
        GeometryError: a point is straight above or below its sensor (azimuth undefined).
    """
    d = np.atleast_2d(points_enu) - np.atleast_2d(sensors_enu)
    rho2 = d[:, 0] ** 2 + d[:, 1] ** 2
    r2 = rho2 + d[:, 2] ** 2
    if np.any(rho2 <= 1e-12 * np.maximum(r2, 1e-300)):
        raise GeometryError("the emitter is straight above or below a sensor: azimuth undefined")
    rho = np.sqrt(rho2)
    jac = np.zeros((len(d), 2, 3))
    jac[:, 0, 0] = -d[:, 1] / rho2
    jac[:, 0, 1] = d[:, 0] / rho2
    jac[:, 1, 0] = -d[:, 0] * d[:, 2] / (rho * r2)
    jac[:, 1, 1] = -d[:, 1] * d[:, 2] / (rho * r2)
    jac[:, 1, 2] = rho / r2
    return jac


def measurement_jacobian(
    bearings: Bearings, x: np.ndarray, motion: str, t_ref_s: float
) -> np.ndarray:
    """H = ∂h/∂x, ``(N, 2, k)`` (k = :func:`state_dim`)."""
    p = positions_at(x, bearings.t_s, motion, t_ref_s)
    jac = azel_jacobian(bearings.sensor_enu_m, p)
    if motion == STATIC:
        return jac
    dt = (bearings.t_s - t_ref_s)[:, None, None]
    return np.concatenate([jac, dt * jac], axis=2)


def residuals(bearings: Bearings, x: np.ndarray, motion: str, t_ref_s: float) -> np.ndarray:
    """r = z − h(x), ``(N, 2)``, the azimuth residual wrapped to (−π, π]."""
    p = positions_at(x, bearings.t_s, motion, t_ref_s)
    az, el = azel(bearings.sensor_enu_m, p)
    d_az = np.remainder(bearings.azimuth_rad - az + np.pi, 2.0 * np.pi) - np.pi
    return np.stack([d_az, bearings.elevation_rad - el], axis=1)


def information(
    bearings: Bearings, x_lin: np.ndarray, motion: str, t_ref_s: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(Y, y): Σ Hᵀ R⁻¹ H and Σ Hᵀ R⁻¹ (r + H x̄) of ``bearings`` about ``x_lin``.

    With no bearings both are zero.
    """
    k = state_dim(motion)
    if not len(bearings):
        return np.zeros((k, k)), np.zeros(k)
    x_lin = np.asarray(x_lin, float)
    h = measurement_jacobian(bearings, x_lin, motion, t_ref_s)
    w = np.stack([bearings.sigma_az_rad**-2, bearings.sigma_el_rad**-2], axis=1)
    r = residuals(bearings, x_lin, motion, t_ref_s) + np.einsum("nak,k->na", h, x_lin)
    big_y = np.einsum("nak,na,nal->kl", h, w, h)
    small_y = np.einsum("nak,na,na->k", h, w, r)
    return 0.5 * (big_y + big_y.T), small_y


def fisher(bearings: Bearings, x_true: np.ndarray, motion: str, t_ref_s: float = 0.0) -> np.ndarray:
    """The Fisher information Σ Hᵀ R⁻¹ H of ``bearings`` about the true state."""
    return information(bearings, x_true, motion, t_ref_s)[0]


def prior_information(
    guess: np.ndarray, sigma_m: float, motion: str, speed_sigma_mps: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(Y₀, y₀) of a Gaussian prior: position ``guess`` ± ``sigma_m`` per axis and, for the
    constant-velocity model, velocity 0 ± ``speed_sigma_mps`` per axis."""
    k = state_dim(motion)
    x0 = np.zeros(k)
    x0[:3] = np.asarray(guess, float)[:3]
    diag = np.full(k, sigma_m**-2)
    if k == 6:
        diag[3:] = speed_sigma_mps**-2
    y0 = np.diag(diag)
    return y0, y0 @ x0


def fuse(big_y: np.ndarray, small_y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x̂, P) = (Y⁻¹ y, Y⁻¹) by Cholesky.

    Raises:
        GeometryError: Y is not positive definite (the emitter is not observable).
    """
    sym = 0.5 * (big_y + big_y.T)
    scale = np.sqrt(np.maximum(np.diag(sym), 1e-300))
    try:
        chol = np.linalg.cholesky(sym / np.outer(scale, scale))
    except np.linalg.LinAlgError:
        raise GeometryError("the emitter is not observable from these bearings") from None
    inv_l = np.linalg.solve(chol, np.eye(len(sym)))
    cov = (inv_l.T @ inv_l) / np.outer(scale, scale)
    return cov @ small_y, 0.5 * (cov + cov.T)


def position_now(
    x: np.ndarray, cov: np.ndarray, now_s: float, motion: str, t_ref_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """The emitter's position at ``now_s`` and its 3 × 3 covariance."""
    if motion == STATIC:
        return np.asarray(x[:3], float), cov[:3, :3]
    m = np.hstack([np.eye(3), (now_s - t_ref_s) * np.eye(3)])
    return m @ x, m @ cov @ m.T


def crlb_sqrt_trace(info: np.ndarray) -> float:
    """√trace(F⁻¹) of a position information (``inf`` if singular): the RMS error bound."""
    try:
        _, cov = fuse(info, np.zeros(len(info)))
    except GeometryError:
        return float("inf")
    return float(np.sqrt(np.trace(cov[:3, :3])))


def snapshot_fisher(
    sensors_enu: np.ndarray, emitter_enu: np.ndarray, sigma_az_rad: float, sigma_el_rad: float
) -> np.ndarray:
    """The 3 × 3 information of one bearing from each sensor at once (a formation's
    geometry): the ``azel`` Fisher information of :mod:`planner.core.gdop` about Up, with
    separate σ for azimuth and elevation."""
    s = np.atleast_2d(np.asarray(sensors_enu, float))
    n = len(s)
    snap = Bearings(
        np.zeros(n),
        s,
        np.zeros(n),
        np.zeros(n),
        np.full(n, sigma_az_rad),
        np.full(n, sigma_el_rad),
    )
    return fisher(snap, np.asarray(emitter_enu, float), STATIC)


_TRIU = {k: np.triu_indices(k) for k in (3, 6)}


def _triu(k: int) -> tuple[np.ndarray, np.ndarray]:
    return _TRIU[k] if k in _TRIU else np.triu_indices(k)


def pack_symmetric(m: np.ndarray) -> np.ndarray:
    """The upper triangle of a symmetric k × k matrix, row by row (k(k+1)/2 numbers)."""
    return m[_triu(len(m))]


def unpack_symmetric(v: np.ndarray, k: int) -> np.ndarray:
    """Inverse of :func:`pack_symmetric`."""
    m = np.zeros((k, k))
    rows, cols = _triu(k)
    m[rows, cols] = v
    m[cols, rows] = v
    return m

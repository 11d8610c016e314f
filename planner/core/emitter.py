"""The hidden emitter of a simulation and the noisy bearings a sensor takes of it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.core import localisation as loc


@dataclass(frozen=True)
class TrueEmitter:
    """An emitter at ``enu_m`` at time 0 moving at the constant ``velocity_mps``."""

    enu_m: tuple[float, float, float]
    velocity_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def at(self, t_s: float | np.ndarray) -> np.ndarray:
        """Position(s) at time(s) ``t_s``: ``(3,)`` or ``(N, 3)``."""
        t = np.asarray(t_s, float)
        p0, v = np.array(self.enu_m), np.array(self.velocity_mps)
        return p0 + t[..., None] * v if t.ndim else p0 + float(t) * v

    @property
    def moving(self) -> bool:
        return bool(np.any(np.array(self.velocity_mps) != 0.0))

    def state(self, t_ref_s: float, motion: str) -> np.ndarray:
        """The true state in the estimator's parametrisation."""
        p = self.at(t_ref_s)
        return p if motion == loc.STATIC else np.concatenate([p, self.velocity_mps])


def noisy_bearings(
    emitter: TrueEmitter,
    t_s: np.ndarray,
    sensors_enu: np.ndarray,
    sigma_az_rad: float,
    sigma_el_rad: float,
    rng: np.random.Generator,
) -> loc.Bearings:
    """One bearing per (time, sensor position) with Gaussian errors of the given σ."""
    t = np.atleast_1d(np.asarray(t_s, float))
    s = np.atleast_2d(np.asarray(sensors_enu, float))
    az, el = loc.azel(s, emitter.at(t))
    n = len(t)
    az = np.remainder(az + sigma_az_rad * rng.standard_normal(n) + np.pi, 2 * np.pi) - np.pi
    el = np.clip(el + sigma_el_rad * rng.standard_normal(n), -np.pi / 2, np.pi / 2)
    return loc.Bearings(t, s, az, el, np.full(n, sigma_az_rad), np.full(n, sigma_el_rad))

"""Per-slot constants of a formation and the slot positions with their Jacobians.

Slot k of layer q is p_k = C_q + ρ_q (cos a_k e1 + sin a_k e2), a_k = φ_q + kΔ(ρ_q),
Δ = 2 arcsin(l / 2ρ); ∂p/∂φ = ρ t_k and ∂p/∂ρ = r_k + ρ k Δ'(ρ) t_k (r, t the radial and
tangential unit vectors). :meth:`SlotGeometry.chain` turns ∂/∂p into ∂/∂x.

A layer of two UAVs has ρ_lo = l/2, where Δ = π and Δ'(ρ) = −(l/ρ²)/sqrt(1 − (l/2ρ)²) is
infinite: the chain rule there multiplies it by the tangential derivative of the cost,
which for the ``paper`` units is zero up to rounding (a unit's chord is stationary at
Δ = π), and a gradient of 1e134 came out of that 0·∞ (the re-plan after a member of a
three-UAV layer is lost, issue 9's follow-up). ``1 − (l/2ρ)²`` is therefore floored at
:data:`EDGE`: |Δ'| ≤ 1e6 l/ρ², which only changes anything within 1e-12 (relative) of the
two-UAV bound.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from planner.core import formation as fm

EDGE = 1e-12
"""The least 1 − (l/2ρ)² the slot Jacobian divides by (module doc: the two-UAV bound)."""


@dataclass(frozen=True)
class SlotGeometry:
    """Per-row constants of a problem, precomputed for fast vectorised evaluation."""

    layer: np.ndarray  # (N,) layer of each slot row
    k: np.ndarray  # (N,) index of the slot in its layer
    centre: np.ndarray  # (N, 3) ring centre T + h_q n of the row's layer
    e1: np.ndarray
    e2: np.ndarray
    multi: np.ndarray  # (Q+1,) layer has more than one UAV
    sizes: np.ndarray  # (Q+1,)
    rho_lo: np.ndarray
    rho_hi: np.ndarray
    sigma: np.ndarray  # (N,) σ of each row's owner
    units: np.ndarray  # (U, 2) all unit pairs
    units_of: dict[int, np.ndarray]  # row -> its unit pairs
    constraints: fm.ConstraintSet

    @staticmethod
    def of(
        f: fm.Formation, owner_row: Mapping[int, int], sigma_by_id: Mapping[int, float]
    ) -> SlotGeometry:
        e1, e2, n = f.basis.T
        layer = np.concatenate([np.full(lay.size, q) for q, lay in enumerate(f.layers)])
        k = np.concatenate([np.arange(lay.size) for lay in f.layers])
        centres = np.array([f.target_enu_m + lay.offset_m * n for lay in f.layers])
        sig = np.empty(len(layer))
        for uid, row in owner_row.items():
            sig[row] = sigma_by_id[uid]
        units = np.array(fm.unit_pairs(f), dtype=int).reshape(-1, 2)
        units_of = {r: units[(units[:, 0] == r) | (units[:, 1] == r)] for r in range(len(layer))}
        cs = f.constraint_set()
        return SlotGeometry(
            layer=layer,
            k=k.astype(float),
            centre=centres[layer],
            e1=e1,
            e2=e2,
            multi=np.array([lay.size > 1 for lay in f.layers]),
            sizes=np.array([lay.size for lay in f.layers]),
            rho_lo=cs.rho_lo,
            rho_hi=cs.rho_hi,
            sigma=sig,
            units=units,
            units_of=units_of,
            constraints=cs,
        )

    def slots(
        self, x: np.ndarray, baseline_m: float, want_jac: bool
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Slot positions ``(N, 3)`` and, if asked, ∂p/∂ρ and ∂p/∂φ of each row."""
        rho = x[0::2]
        phi = x[1::2]
        ratio = np.minimum(1.0, baseline_m / (2.0 * rho))
        if np.any(baseline_m / (2.0 * rho[self.multi]) > 1.0 + 1e-12):
            fm.ring_step(float(np.min(rho[self.multi])), baseline_m)  # raises
        step = np.where(self.multi, 2.0 * np.arcsin(ratio), 0.0)
        r = rho[self.layer]
        a = phi[self.layer] + step[self.layer] * self.k
        ca, sa = np.cos(a), np.sin(a)
        radial = ca[:, None] * self.e1 + sa[:, None] * self.e2
        p = self.centre + r[:, None] * radial
        if not want_jac:
            return p, None, None
        dstep = np.where(
            self.multi, -(baseline_m / rho**2) / np.sqrt(np.maximum(EDGE, 1.0 - ratio**2)), 0.0
        )
        tangent = -sa[:, None] * self.e1 + ca[:, None] * self.e2
        j_phi = r[:, None] * tangent
        j_rho = radial + (r * self.k * dstep[self.layer])[:, None] * tangent
        return p, j_rho, j_phi

    def slots_batch(
        self, xs: np.ndarray, baseline_m: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`slots` of many copies ``(M, n)``: positions and Jacobians ``(M, N, 3)``."""
        rho = xs[:, 0::2]
        phi = xs[:, 1::2]
        ratio = np.minimum(1.0, baseline_m / (2.0 * rho))
        multi = self.multi[None, :]
        if np.any((baseline_m / (2.0 * rho) > 1.0 + 1e-12) & multi):
            fm.ring_step(float(np.min(rho[:, self.multi])), baseline_m)  # raises
        step = np.where(multi, 2.0 * np.arcsin(ratio), 0.0)
        dstep = np.where(
            multi, -(baseline_m / rho**2) / np.sqrt(np.maximum(EDGE, 1.0 - ratio**2)), 0.0
        )
        r = rho[:, self.layer]
        a = phi[:, self.layer] + step[:, self.layer] * self.k
        ca, sa = np.cos(a), np.sin(a)
        radial = ca[..., None] * self.e1 + sa[..., None] * self.e2
        tangent = -sa[..., None] * self.e1 + ca[..., None] * self.e2
        p = self.centre[None] + r[..., None] * radial
        j_phi = r[..., None] * tangent
        j_rho = radial + (r * self.k * dstep[:, self.layer])[..., None] * tangent
        return p, j_rho, j_phi

    def rows_batch(
        self, xs: np.ndarray, cols: np.ndarray, baseline_m: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions and Jacobians ``(M, K, 3)`` of slot rows ``cols`` ``(M, K)``, row m of
        ``cols`` taken at copy ``xs[m]``."""
        lay = self.layer[cols]
        mi = np.arange(len(xs))[:, None]
        rho = xs[mi, 2 * lay]
        phi = xs[mi, 2 * lay + 1]
        multi = self.multi[lay]
        ratio = np.minimum(1.0, baseline_m / (2.0 * rho))
        if np.any((baseline_m / (2.0 * rho) > 1.0 + 1e-12) & multi):
            fm.ring_step(float(np.min(rho[multi])), baseline_m)  # raises
        step = np.where(multi, 2.0 * np.arcsin(ratio), 0.0)
        dstep = np.where(
            multi, -(baseline_m / rho**2) / np.sqrt(np.maximum(EDGE, 1.0 - ratio**2)), 0.0
        )
        kk = self.k[cols]
        a = phi + step * kk
        ca, sa = np.cos(a), np.sin(a)
        radial = ca[..., None] * self.e1 + sa[..., None] * self.e2
        tangent = -sa[..., None] * self.e1 + ca[..., None] * self.e2
        p = self.centre[cols] + rho[..., None] * radial
        j_phi = rho[..., None] * tangent
        j_rho = radial + (rho * kk * dstep)[..., None] * tangent
        return p, j_rho, j_phi

    def chain_batch(self, dp: np.ndarray, j_rho: np.ndarray, j_phi: np.ndarray) -> np.ndarray:
        """:meth:`chain` of many copies: ``(M, N, 3)`` → ``(M, n)``."""
        per_rho = np.einsum("mij,mij->mi", dp, j_rho)
        per_phi = np.einsum("mij,mij->mi", dp, j_phi)
        starts = np.concatenate([[0], np.cumsum(self.sizes)[:-1]])
        g = np.empty((dp.shape[0], 2 * len(self.sizes)))
        g[:, 0::2] = np.add.reduceat(per_rho, starts, axis=1)
        g[:, 1::2] = np.add.reduceat(per_phi, starts, axis=1)
        return g

    def chain(self, dp: np.ndarray, j_rho: np.ndarray, j_phi: np.ndarray) -> np.ndarray:
        """Gradient w.r.t. x from ∂/∂p ``(N, 3)``."""
        per_rho = np.einsum("ij,ij->i", dp, j_rho)
        per_phi = np.einsum("ij,ij->i", dp, j_phi)
        nq = len(self.sizes)
        g = np.empty(2 * nq)
        g[0::2] = np.bincount(self.layer, per_rho, minlength=nq)
        g[1::2] = np.bincount(self.layer, per_phi, minlength=nq)
        return g

"""Planning objectives over the decision vector x = (ρ_0, φ_0, ρ_1, φ_1, …) and their gradients.

The formation minimises F(x) = Σ_i f_i(x) over the box X (see :mod:`planner.core.formation`).
Node i evaluates its local cost f_i with its *own* estimate T̂_i of the target position;
the global cost is Σ_i f_i at the true target. Two accuracy terms are offered:

``paper`` (paper §4, eqs. 21–26): Σ over in-layer units (adjacent slots of a ring,
:func:`planner.core.formation.unit_pairs`) of the unit GDOP

- ``exact``:      U_ij = sqrt(σ_i² R_i² + σ_j² R_j²) / sin γ_ij
                  (R the slant ranges, γ_ij the apex angle at T: the unit's LOS separation)
- ``simplified``: U*_ij = l sqrt(σ_i² + σ_j²) / γ_ij²  (small-angle form, R ≈ l/γ)

Node i's share is half of each unit its slot belongs to:
f_i = ½ Σ_{units u ∋ slot(i)} U_u(T̂_i), so Σ_i f_i = Σ_u U_u. Every ring at ρ_lo,q is the
optimum (:func:`planner.core.formation.paper_optimum`); the rotations have no gradient.

``crlb``: the network GDOP G(x) = sqrt(trace(F⁻¹)) of the whole formation (MODEL §3). It
does not separate by UAV, so each node carries f_i = G(x; T̂_i) / N (N the formation's
size): Σ_i f_i = G at a common target. Nodes differ through their target estimates and
their transit terms.

Transit (both objectives, weight μ in 1/m when the accuracy term is in metres):
f_i += μ |p_i(x) − p_i,now|², p_i,now known only to UAV i.

Slot ownership. The slot that UAV i takes in f_i is fixed when the problem is built: the
minimum-transit assignment (:mod:`planner.core.assignment`) of each layer's UAVs to the
slots of the initial decision :attr:`Problem.x_init`. That keeps every f_i smooth, so its
gradient is exact. :meth:`Problem.positions` (what a plan reports and flies) re-solves the
assignment at the given x.

The common rotation. With the target on the layer axis, rotating every ring together
changes no unit GDOP and no network GDOP: it has no gradient. It is then set by the
initial copies (every node starts from :attr:`Problem.x_init`, whose rotations are the
minimum-transit rotations of the UAVs' current positions) unless a transit term pins it.

Gradients are analytic (chain rule through the slot positions
p_k = C_q + ρ (cos a_k e1 + sin a_k e2), a_k = φ + kΔ(ρ), Δ = 2 arcsin(l / 2ρ)), except the
``azel`` network GDOP's per-sensor derivative, which is taken by complex-step
differentiation (exact to rounding, no truncation error).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from planner.core import formation as fm
from planner.core import gdop, kernels
from planner.core.slots import SlotGeometry
from planner.core.transit import LARGE_LAYER, cyclic_rotation

OBJECTIVES = ("paper", "crlb")
"""The objectives (module docstring)."""
PAPER_FORMS = ("exact", "simplified")
"""The forms of the ``paper`` objective's unit cost."""


@dataclass(frozen=True)
class Problem:
    """One planning problem: formation, angle errors, objective, transit term.

    Attributes:
        formation: the layered formation (target, basis, baseline, layers).
        sigma_by_id: bearing error σ_i (rad) of each UAV id.
        error_model: ``"isotropic"`` or ``"azel"`` (MODEL §3).
        objective: ``"paper"`` or ``"crlb"``.
        form: ``"exact"`` or ``"simplified"`` (``paper`` only).
        transit_weight: μ ≥ 0 of the transit term.
        current_by_id: current position (ENU m, ``(3,)``) of each UAV id.
        x_init: the common initial decision ``(2(Q+1),)`` (see module docstring).
        owner_row: for each UAV id, its row in :func:`planner.core.formation.slot_positions`
            used by the local costs (the fixed slot ownership).
    """

    formation: fm.Formation
    sigma_by_id: dict[int, float]
    error_model: str
    objective: str
    form: str
    transit_weight: float
    current_by_id: dict[int, np.ndarray]
    x_init: np.ndarray = field(repr=False)
    owner_row: dict[int, int] = field(repr=False)
    _geo: SlotGeometry = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "_geo", SlotGeometry.of(self.formation, self.owner_row, self.sigma_by_id)
        )

    # --- derived, cached -------------------------------------------------------------

    @property
    def uav_ids(self) -> tuple[int, ...]:
        """UAV ids, sorted."""
        return tuple(sorted(self.sigma_by_id))

    @property
    def n_uavs(self) -> int:
        return len(self.sigma_by_id)

    @property
    def dim(self) -> int:
        return self.formation.dim

    @property
    def constraints(self) -> fm.ConstraintSet:
        return self._geo.constraints

    @property
    def geometry(self) -> SlotGeometry:
        """The per-slot constants (:class:`planner.core.slots.SlotGeometry`)."""
        return self._geo

    @property
    def axis(self) -> np.ndarray:
        """The layer axis n (ENU unit vector)."""
        return self.formation.basis[:, 2]

    @property
    def _base(self) -> float:
        return self.formation.baseline_m

    def _row_sigma(self) -> np.ndarray:
        """σ of the owner of each slot row, ``(N,)``."""
        return self._geo.sigma

    def project(self, x: np.ndarray) -> np.ndarray:
        """Ω_X(x) (:meth:`planner.core.formation.ConstraintSet.project`)."""
        return self.constraints.project(x)

    # --- positions ------------------------------------------------------------------

    def positions(self, x: np.ndarray) -> dict[int, np.ndarray]:
        """Slot (ENU m) of each UAV id for x: minimum-transit assignment in each layer."""
        return fm.order_slots_for_uavs(self.formation, np.asarray(x, float), self.current_by_id)

    def owned_positions(self, x: np.ndarray) -> dict[int, np.ndarray]:
        """Slot of each UAV id under the fixed ownership used by the costs."""
        p = fm.slot_positions(np.asarray(x, float), self.formation)
        return {uid: p[row] for uid, row in self.owner_row.items()}

    # --- costs ----------------------------------------------------------------------

    def local_cost(self, uav_id: int, x: np.ndarray, target_enu: np.ndarray) -> float:
        """f_i(x) with node i's own target estimate ``target_enu`` ``(3,)``."""
        return self._local(uav_id, x, target_enu, want_grad=False)[0]

    def local_gradient(self, uav_id: int, x: np.ndarray, target_enu: np.ndarray) -> np.ndarray:
        """∇f_i(x) ``(2(Q+1),)`` with node i's own target estimate."""
        g = self._local(uav_id, x, target_enu, want_grad=True)[1]
        assert g is not None
        return g

    def local_cost_and_gradient(
        self, uav_id: int, x: np.ndarray, target_enu: np.ndarray
    ) -> tuple[float, np.ndarray]:
        """(f_i(x), ∇f_i(x)) in one evaluation."""
        f, g = self._local(uav_id, x, target_enu, want_grad=True)
        assert g is not None
        return f, g

    def global_cost(self, x: np.ndarray, target_enu: np.ndarray | None = None) -> float:
        """Σ_i f_i(x), every node using ``target_enu`` (default: the true target)."""
        return self._global(x, target_enu, want_grad=False)[0]

    def global_gradient(self, x: np.ndarray, target_enu: np.ndarray | None = None) -> np.ndarray:
        """∇ Σ_i f_i(x) at ``target_enu`` (default: the true target)."""
        g = self._global(x, target_enu, want_grad=True)[1]
        assert g is not None
        return g

    def global_cost_and_gradient(
        self, x: np.ndarray, target_enu: np.ndarray | None = None
    ) -> tuple[float, np.ndarray]:
        """(:meth:`global_cost`, :meth:`global_gradient`) from one evaluation (the cost is
        the same number either way)."""
        f, g = self._global(x, target_enu, want_grad=True)
        assert g is not None
        return f, g

    def accuracy_cost(self, x: np.ndarray, target_enu: np.ndarray | None = None) -> float:
        """The accuracy part of the global cost (no transit term)."""
        t = self.formation.target_enu_m if target_enu is None else np.asarray(target_enu, float)
        p = fm.slot_positions(np.asarray(x, float), self.formation)
        if self.objective == "crlb":
            return kernels.network_gdop_and_grad(
                p, t, self._row_sigma(), self.error_model, self.axis, False
            )[0]
        units = np.array(fm.unit_pairs(self.formation), dtype=int).reshape(-1, 2)
        return float(
            np.sum(
                kernels.unit_costs(p, t, self._row_sigma(), units, self.form, self._base, False)[0]
            )
        )

    def gdop_and_bound_m(self, positions_by_id: Mapping[int, np.ndarray]) -> tuple[float, float]:
        """(network GDOP, physical lower bound) in metres of UAVs at ``positions_by_id``
        (ENU m) at the true target, with each UAV's σ (:func:`gdop.gdop_and_bound`)."""
        f = self.formation
        return gdop.gdop_and_bound(
            positions_by_id, self.sigma_by_id, f.target_enu_m, self.error_model, f.basis[:, 2]
        )

    def gdop_m(self, x: np.ndarray) -> float:
        """Network GDOP (m) of formation x (:meth:`positions`) at the true target."""
        return self.gdop_and_bound_m(self.positions(x))[0]

    def gdop_bound_m(self, x: np.ndarray) -> float:
        """Physical lower bound (m) on the network GDOP at the ranges of formation x."""
        return self.gdop_and_bound_m(self.positions(x))[1]

    # --- internals ---------------------------------------------------------------------

    def _local(
        self, uav_id: int, x: np.ndarray, target_enu: np.ndarray, want_grad: bool
    ) -> tuple[float, np.ndarray | None]:
        x = np.asarray(x, float)
        t = np.asarray(target_enu, float)
        p, j_rho, j_phi = self._geo.slots(x, self.formation.baseline_m, want_grad)
        sig = self._row_sigma()
        row = self.owner_row[uav_id]
        dp = np.zeros_like(p) if want_grad else None
        if self.objective == "crlb":
            g_val, g_dp = kernels.network_gdop_and_grad(
                p, t, sig, self.error_model, self.axis, want_grad
            )
            f = g_val / self.n_uavs
            if dp is not None and g_dp is not None:
                dp += g_dp / self.n_uavs
        else:
            units = self._geo.units_of[row]
            costs, c_dp = kernels.unit_costs(p, t, sig, units, self.form, self._base, want_grad)
            f = 0.5 * float(np.sum(costs))
            if dp is not None and c_dp is not None:
                dp += 0.5 * c_dp
        if self.transit_weight > 0.0:
            diff = p[row] - self.current_by_id[uav_id]
            f += self.transit_weight * float(diff @ diff)
            if dp is not None:
                dp[row] += 2.0 * self.transit_weight * diff
        if dp is None or j_rho is None or j_phi is None:
            return f, None
        return f, self._geo.chain(dp, j_rho, j_phi)

    def _global(
        self, x: np.ndarray, target_enu: np.ndarray | None, want_grad: bool
    ) -> tuple[float, np.ndarray | None]:
        x = np.asarray(x, float)
        t = self.formation.target_enu_m if target_enu is None else np.asarray(target_enu, float)
        p, j_rho, j_phi = self._geo.slots(x, self.formation.baseline_m, want_grad)
        sig = self._row_sigma()
        dp = np.zeros_like(p) if want_grad else None
        if self.objective == "crlb":
            f, g_dp = kernels.network_gdop_and_grad(
                p, t, sig, self.error_model, self.axis, want_grad
            )
            if dp is not None and g_dp is not None:
                dp += g_dp
        else:
            costs, c_dp = kernels.unit_costs(
                p, t, sig, self._geo.units, self.form, self._base, want_grad
            )
            f = float(np.sum(costs))
            if dp is not None and c_dp is not None:
                dp += c_dp
        if self.transit_weight > 0.0:
            ids = list(self.owner_row)
            rows = np.array([self.owner_row[i] for i in ids], dtype=int)
            now = np.array([self.current_by_id[i] for i in ids])
            diff = p[rows] - now
            f += self.transit_weight * float(np.sum(diff * diff))
            if dp is not None:
                dp[rows] += 2.0 * self.transit_weight * diff
        if dp is None or j_rho is None or j_phi is None:
            return f, None
        return f, self._geo.chain(dp, j_rho, j_phi)


# --- building -------------------------------------------------------------------------------


def initial_decision(
    formation: fm.Formation, current_by_id: dict[int, np.ndarray], *, grid: int = 720
) -> np.ndarray:
    """The common initial decision x_init from the UAVs' current positions.

    ρ_q = the layer's mean distance from the target axis, clipped to [ρ_lo,q, ρ_hi,q];
    φ_q = the minimum-transit rotation of the layer at that radius (in angular order above
    ``LARGE_LAYER`` UAVs).
    """
    x = np.empty(formation.dim)
    e1, e2, _ = formation.basis.T
    for q, layer in enumerate(formation.layers):
        cur = np.array([current_by_id[i] for i in layer.uav_ids])
        d = cur - formation.target_enu_m
        rho = float(np.mean(np.hypot(d @ e1, d @ e2)))
        rho = float(np.clip(rho, layer.rho_lo_m, layer.rho_hi_m))
        g = grid if layer.size <= 30 else max(90, grid // 4)
        x[2 * q] = rho
        if layer.size > LARGE_LAYER:
            x[2 * q + 1] = cyclic_rotation(formation, q, rho, cur)
        else:
            x[2 * q + 1] = fm.min_transit_rotation(formation, q, rho, cur, grid=g)
    return x


def make_problem(
    formation: fm.Formation,
    sigma_by_id: Mapping[int, float],
    current_by_id: Mapping[int, np.ndarray],
    *,
    error_model: str = "isotropic",
    objective: str = "paper",
    form: str = "exact",
    transit_weight: float = 0.0,
) -> Problem:
    """The :class:`Problem` of a formation: x_init from the UAVs' current positions and the
    fixed slot ownership (the minimum-transit assignment at x_init, module docstring).

    Args:
        formation: the layered formation.
        sigma_by_id: σ_i (rad) of every UAV id.
        current_by_id: current position (ENU m) of every UAV id.
        error_model, objective, form, transit_weight: as :class:`Problem`'s.

    Raises:
        ValueError: an unknown objective or form, a bad weight or σ.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if form not in PAPER_FORMS:
        raise ValueError(f"form must be one of {PAPER_FORMS}, got {form!r}")
    mu = float(transit_weight)
    if mu < 0.0 or not math.isfinite(mu):
        raise ValueError(f"transit weight must be finite and ≥ 0, got {mu}")
    for sigma in sigma_by_id.values():
        if not (sigma > 0.0 and math.isfinite(sigma)):
            raise ValueError(f"sigma_rad must be > 0, got {sigma}")
    current = {i: np.asarray(p, float) for i, p in current_by_id.items()}
    x0 = initial_decision(formation, current)
    owner: dict[int, int] = {}
    start = 0
    for q, layer in enumerate(formation.layers):
        slots = fm.layer_slots(formation, q, x0[2 * q], x0[2 * q + 1])
        cur = np.array([current[i] for i in layer.uav_ids])
        perm, _ = fm.assign_slots(slots, cur)
        for k, uid in enumerate(layer.uav_ids):
            owner[uid] = start + int(perm[k])
        start += layer.size
    x0.setflags(write=False)
    return Problem(
        formation=formation,
        sigma_by_id=dict(sigma_by_id),
        error_model=error_model,
        objective=objective,
        form=form,
        transit_weight=mu,
        current_by_id=current,
        x_init=x0,
        owner_row=owner,
    )

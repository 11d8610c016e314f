"""One node's share of the formation's emitter estimate (pure: time is an argument).

The node keeps its own bearings (a bounded buffer; for the constant-velocity model only
those of the last ``window_s`` seconds), linearises them about its current estimate
(:func:`planner.core.localisation.information`), and sums that contribution with the
other members' by push-sum (:class:`planner.core.sumconsensus.RunningPushSum`). Its
estimate is the common prior plus that sum, fused: x̂ = (Y₀ + ΣY_i)⁻¹ (y₀ + Σy_i).

When the buffer is full (static emitter) the oldest half is folded into a fixed
contribution linearised at the estimate of that moment, so memory stays bounded.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from planner.core import localisation as loc
from planner.core.sumconsensus import RunningPushSum, Total
from planner.errors import GeometryError

LIN_STEP_M = 300.0
"""The most the point a node linearises its bearings about moves at once (metres)."""


@dataclass(frozen=True)
class EstimatorConfig:
    """What every node's estimator shares.

    Attributes:
        motion: ``static`` or ``constant_velocity``.
        guess_enu_m: the prior position (the scenario's target).
        prior_sigma_m: its standard deviation per axis.
        prior_speed_sigma_mps: the prior velocity's (0 ± this per axis; moving only).
        window_s: bearings older than this are dropped (moving only; None keeps all).
        max_bearings: the buffer's size.
        relinearise_every: rounds between two linearisations of the node's bearings (and
            whenever the estimate has moved by more than its √trace since the last).
    """

    motion: str
    guess_enu_m: tuple[float, float, float]
    prior_sigma_m: float = 3000.0
    prior_speed_sigma_mps: float = 30.0
    window_s: float | None = None
    max_bearings: int = 4096
    relinearise_every: int = 1

    @property
    def dim(self) -> int:
        return loc.state_dim(self.motion)

    @property
    def size(self) -> int:
        """Length of a contribution: packed Y and y."""
        k = self.dim
        return k * (k + 1) // 2 + k


@dataclass(frozen=True)
class Estimate:
    """A node's estimate at a moment.

    Attributes:
        x: the state (position, or position at ``t_ref_s`` and velocity).
        cov: its covariance.
        position_enu_m, position_cov: the position at ``at_s`` and its 3 × 3 covariance.
        at_s: the time of ``position_enu_m``.
    """

    x: np.ndarray
    cov: np.ndarray
    position_enu_m: np.ndarray
    position_cov: np.ndarray
    at_s: float

    @property
    def sqrt_trace_m(self) -> float:
        return float(np.sqrt(np.trace(self.position_cov)))


class NodeEstimator:
    """One node's estimator.

    Args:
        config: the shared configuration.
        members: the members of the generation.
        out_degree: how many members hear this node.
        t_ref_s: the reference time of the constant-velocity state (the generation's start).
    """

    def __init__(
        self, config: EstimatorConfig, members: Iterable[int], out_degree: int, t_ref_s: float
    ) -> None:
        self.config = config
        self.prior = loc.prior_information(
            np.array(config.guess_enu_m),
            config.prior_sigma_m,
            config.motion,
            config.prior_speed_sigma_mps,
        )
        self.consensus = RunningPushSum(config.size, members, out_degree)
        self.t_ref_s = float(t_ref_s)
        self.bearings = loc.Bearings.empty()
        self.folded = np.zeros(config.size)
        self.x = self.prior[1] @ np.linalg.inv(self.prior[0])
        self.cov = np.linalg.inv(self.prior[0])
        self.taken = 0
        self._rounds = 0
        self._lin_x = self.x.copy()

    def restart(self, members: Iterable[int], out_degree: int, generation: int, now_s: float):
        """A new generation over ``members`` (a member was lost): the sum starts again from
        the node's own contribution; the estimate so far is kept as the linearisation point."""
        if self.config.motion == loc.MOVING:  # re-anchor the state at now
            pos, _ = loc.position_now(self.x, self.cov, now_s, self.config.motion, self.t_ref_s)
            self.x = np.concatenate([pos, self.x[3:]])
            self.t_ref_s = float(now_s)
            self.folded = np.zeros(self.config.size)
        self._lin_x = self.x.copy()
        self.consensus.restart(members, out_degree, generation, np.zeros(self.config.size))
        self._relinearise(now_s)

    def add(self, bearings: loc.Bearings, now_s: float) -> None:
        """Take new bearings of this node's sensor."""
        self.bearings = loc.Bearings.concat([self.bearings, bearings])
        self.taken += len(bearings)
        self._trim(now_s)

    def round(self, now_s: float) -> Total:
        """One consensus round: relinearise when due, split, return the total to send."""
        due = self._rounds % max(1, self.config.relinearise_every) == 0
        if due or self._moved():
            self._trim(now_s)
            self._relinearise(now_s)
        self._rounds += 1
        return self.consensus.emit()

    def absorb(self, sender: int, total: Total) -> bool:
        """A neighbour's total (False if ignored)."""
        return self.consensus.absorb(sender, total)

    def update(self, now_s: float) -> Estimate:
        """Fuse the prior and the consensus' sum; keep it as the next linearisation point."""
        k = self.config.dim
        tot = self.consensus.total()
        n_pack = k * (k + 1) // 2
        big_y = self.prior[0] + loc.unpack_symmetric(tot[:n_pack], k)
        small_y = self.prior[1] + tot[n_pack:]
        try:
            self.x, self.cov = loc.fuse(big_y, small_y)
        except GeometryError:  # keep the last estimate until the sum is usable
            return self.estimate(now_s)
        return self.estimate(now_s)

    def predict(self, x: np.ndarray, at_s: float) -> np.ndarray:
        """Where a state of this generation puts the emitter at ``at_s``."""
        k = len(x)
        return loc.position_now(x, np.zeros((k, k)), at_s, self.config.motion, self.t_ref_s)[0]

    def estimate(self, now_s: float) -> Estimate:
        pos, pcov = loc.position_now(self.x, self.cov, now_s, self.config.motion, self.t_ref_s)
        return Estimate(self.x.copy(), self.cov.copy(), pos, pcov, float(now_s))

    # -- internals -------------------------------------------------------------------

    def _moved(self) -> bool:
        """The estimate has moved by more than its √trace since the last linearisation
        (early on, when Gauss–Newton still takes big steps)."""
        d = self.x[:3] - self._lin_x[:3]
        return float(d @ d) > float(np.trace(self.cov[:3, :3]))

    def _relinearise(self, now_s: float) -> None:
        # a trust region: the linearisation point moves at most LIN_STEP_M at a time, so
        # that an estimate thrown far along a line of sight (few bearings, an unmixed sum)
        # does not linearise the node's bearings out there and feed that back
        step = self.x - self._lin_x
        far = float(np.linalg.norm(step[:3]))
        if far > LIN_STEP_M:
            step = step * (LIN_STEP_M / far)
        self._lin_x = self._lin_x + step
        try:
            big_y, small_y = loc.information(
                self.bearings, self._lin_x, self.config.motion, self.t_ref_s
            )
        except GeometryError:
            return  # a bearing straight below the estimate: keep the last contribution
        own = np.concatenate([loc.pack_symmetric(big_y), small_y]) + self.folded
        if np.all(np.isfinite(own)) and own.shape == (self.config.size,):
            self.consensus.set_own(own)

    def _trim(self, now_s: float) -> None:
        cfg = self.config
        if cfg.window_s is not None and len(self.bearings):
            self.bearings = self.bearings.take(self.bearings.t_s >= now_s - cfg.window_s)
        if len(self.bearings) > cfg.max_bearings:
            old = self.bearings.take(slice(0, len(self.bearings) // 2))
            self.bearings = self.bearings.take(slice(len(self.bearings) // 2, None))
            if cfg.window_s is None:  # fold the old half at today's estimate
                try:
                    big_y, small_y = loc.information(old, self.x, cfg.motion, self.t_ref_s)
                except GeometryError:
                    return
                self.folded = self.folded + np.concatenate([loc.pack_symmetric(big_y), small_y])

"""The scenario's ``[localisation]`` section: the closed loop's sensor, estimator and
re-plan rule, and ``[localisation.simulator]``, the hidden emitter of a simulation.

Validated like the rest of the scenario (:mod:`planner.config.reader`): every error
names its dotted field; unknown keys are errors. Documented in ``docs/scenarios.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.config.reader import Table
from planner.core.emitter import TrueEmitter
from planner.core.estimator import EstimatorConfig
from planner.core.localisation import MOTIONS, MOVING, STATIC
from planner.core.replan import ReplanRule
from planner.errors import ScenarioError

MAX_RATE_HZ = 100.0
MAX_SPEED_MPS = 1000.0
MAX_EXTENT_M = 1.0e6
RELINEARISE_S = 2.0
"""Seconds between two linearisations of a node's bearings (new bearings enter its
contribution then; in between, push-sum mixes)."""


@dataclass(frozen=True)
class SimulatorSpec:
    """The simulated emitter and the simulated vehicles' speeds."""

    emitter: TrueEmitter
    speed_h_mps: float = 12.0
    speed_v_mps: float = 3.0


@dataclass(frozen=True)
class LocalisationSpec:
    """The loop's settings (see docs/scenarios.md for each field)."""

    sensor_rate_hz: float = 1.0
    sigma_az_rad: float = 0.01
    sigma_el_rad: float = 0.01
    motion: str = STATIC
    window_s: float | None = None
    prior_sigma_m: float = 3000.0
    prior_speed_sigma_mps: float = 30.0
    round_period_s: float = 0.25
    decide_period_s: float = 5.0
    plan_lead_s: float = 0.0
    max_bearings: int = 4096
    replan: ReplanRule = field(default_factory=ReplanRule)
    simulator: SimulatorSpec | None = None

    def estimator(self, guess_enu_m: np.ndarray) -> EstimatorConfig:
        """The estimator configuration every node shares, about the initial guess."""
        g = np.asarray(guess_enu_m, float)
        return EstimatorConfig(
            motion=self.motion,
            guess_enu_m=(float(g[0]), float(g[1]), float(g[2])),
            prior_sigma_m=self.prior_sigma_m,
            prior_speed_sigma_mps=self.prior_speed_sigma_mps,
            window_s=self.window_s,
            max_bearings=self.max_bearings,
            relinearise_every=max(1, round(RELINEARISE_S / self.round_period_s)),
        )


def parse_localisation(t: Table | None) -> LocalisationSpec | None:
    """``[localisation]`` of a scenario, or None when absent."""
    if t is None:
        return None
    d = LocalisationSpec()
    motion = t.get("motion", "str", d.motion, choices=MOTIONS)
    window = t.get("window_s", "float", None, positive=True, max=1e6)
    if motion == MOVING and window is None:
        window = 60.0
    if motion == STATIC and window is not None:
        raise ScenarioError(t.sub("window_s"), 'applies to motion = "constant_velocity" only')
    gain = t.get("replan_gain", "float", d.replan.gain, positive=True, max=1.0)
    hyst = t.get("replan_hysteresis", "float", d.replan.hysteresis, nonneg=True)
    if hyst >= gain:
        raise ScenarioError(
            t.sub("replan_hysteresis"), f"must be smaller than replan_gain ({gain}), got {hyst}"
        )
    spec = LocalisationSpec(
        sensor_rate_hz=t.get(
            "sensor_rate_hz", "float", d.sensor_rate_hz, positive=True, max=MAX_RATE_HZ
        ),
        sigma_az_rad=t.get("sigma_az_rad", "float", d.sigma_az_rad, positive=True, max=1.0),
        sigma_el_rad=t.get("sigma_el_rad", "float", d.sigma_el_rad, positive=True, max=1.0),
        motion=motion,
        window_s=window,
        prior_sigma_m=t.get(
            "prior_sigma_m", "float", d.prior_sigma_m, positive=True, max=MAX_EXTENT_M
        ),
        prior_speed_sigma_mps=t.get(
            "prior_speed_sigma_mps",
            "float",
            d.prior_speed_sigma_mps,
            positive=True,
            max=MAX_SPEED_MPS,
        ),
        round_period_s=t.get("round_period_s", "float", d.round_period_s, positive=True, max=60.0),
        decide_period_s=t.get(
            "decide_period_s", "float", d.decide_period_s, positive=True, max=3600.0
        ),
        plan_lead_s=t.get("plan_lead_s", "float", d.plan_lead_s, nonneg=True, max=3600.0),
        max_bearings=t.get("max_bearings", "int", d.max_bearings, min=16, max=1_000_000),
        replan=ReplanRule(
            gain=gain,
            hysteresis=hyst,
            significance=t.get(
                "replan_significance", "float", d.replan.significance, nonneg=True, max=1e3
            ),
            min_interval_s=t.get(
                "replan_min_interval_s", "float", d.replan.min_interval_s, nonneg=True, max=1e6
            ),
        ),
        simulator=_simulator(t.table("simulator", required=False)),
    )
    t.done()
    return spec


def _simulator(t: Table | None) -> SimulatorSpec | None:
    if t is None:
        return None
    pos = t.get("emitter_enu_m", "vec3")
    if not float(np.max(np.abs(pos))) <= MAX_EXTENT_M:
        raise ScenarioError(t.sub("emitter_enu_m"), f"must be within {MAX_EXTENT_M:.0f} m")
    vel = t.get("velocity_enu_mps", "vec3", np.zeros(3))
    if not float(np.linalg.norm(vel)) <= MAX_SPEED_MPS:
        raise ScenarioError(t.sub("velocity_enu_mps"), f"must be under {MAX_SPEED_MPS} m/s")
    spec = SimulatorSpec(
        emitter=TrueEmitter(tuple(float(v) for v in pos), tuple(float(v) for v in vel)),
        speed_h_mps=t.get("speed_h_mps", "float", 12.0, positive=True, max=MAX_SPEED_MPS),
        speed_v_mps=t.get("speed_v_mps", "float", 3.0, positive=True, max=MAX_SPEED_MPS),
    )
    t.done()
    return spec

"""``parallax emitter``'s engine: a hidden emitter and a direction-finding receiver on
every UAV, for demos and rehearsals.

It watches the formation as an observer of the mesh (the nodes' statuses, signed like
every message, carry each vehicle's position as its node last read it over MAVLink —
a mock vehicle or SITL) and, at the scenario's sensor rate, publishes for each UAV the
bearing of the emitter from that position with Gaussian noise of the scenario's σ, on
the UAV's sensor key (:mod:`links.mesh.sensor`), stamped with the formation's clock.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from links.mesh.sensor import BearingReading, bearing_key, encode_bearing
from planner.core import localisation as loc
from planner.core.emitter import TrueEmitter
from planner.core.frames import enu_to_geodetic
from planner.errors import ScenarioError
from planner.runtime.groundstation import Observer, observer_config
from planner.scenario import Scenario


def parse_emitter(text: str, field: str = "--emitter") -> TrueEmitter:
    """``E,N,U`` or ``E,N,U,VE,VN,VU`` (ENU metres about the mission origin, m/s)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ScenarioError(field, f"expected E,N,U[,VE,VN,VU] numbers, got {text!r}") from None
    if len(values) not in (3, 6) or not all(math.isfinite(v) for v in values):
        raise ScenarioError(field, f"expected 3 or 6 finite numbers, got {text!r}")
    if max(abs(v) for v in values[:3]) > 1e6 or (
        len(values) == 6 and max(map(abs, values[3:])) > 1e3
    ):
        raise ScenarioError(field, "position within 1000 km and speed under 1000 m/s")
    vel = tuple(values[3:]) if len(values) == 6 else (0.0, 0.0, 0.0)
    return TrueEmitter(tuple(values[:3]), vel)  # type: ignore[arg-type]


@dataclass(frozen=True)
class EmitterOptions:
    """Attributes: connect (node endpoints), key, emitter (None: the scenario's
    simulator's), rate_hz (None: ``sensor_rate_hz``), seed, duration_s (None: until
    stopped), t0_s (the formation-clock time of the emitter's ``enu_m``; None: start)."""

    connect: tuple[str, ...]
    key: bytes | None = None
    emitter: TrueEmitter | None = None
    rate_hz: float | None = None
    seed: int = 0
    duration_s: float | None = None
    t0_s: float | None = None


def bearings_for(
    truth: TrueEmitter,
    positions: dict[int, list[float]],
    t_s: float,
    t0_s: float,
    scenario: Scenario,
    rng: np.random.Generator,
) -> dict[int, BearingReading]:
    """One noisy reading per UAV position (ENU) at formation time ``t_s``."""
    spec = scenario.localisation
    assert spec is not None
    out = {}
    for uid in sorted(positions):
        s = np.asarray(positions[uid], float)
        (az,), (el,) = loc.azel(s[None, :], truth.at(t_s - t0_s)[None, :])
        az = float(
            np.remainder(az + spec.sigma_az_rad * rng.standard_normal() + np.pi, 2 * np.pi) - np.pi
        )
        el = float(np.clip(el + spec.sigma_el_rad * rng.standard_normal(), -np.pi / 2, np.pi / 2))
        lat, lon, alt = enu_to_geodetic(s, scenario.origin)
        out[uid] = BearingReading(
            t_s, az, el, spec.sigma_az_rad, spec.sigma_el_rad, float(lat), float(lon), float(alt)
        )
    return out


def run_emitter(
    scenario: Scenario,
    options: EmitterOptions,
    *,
    stop: Callable[[], bool] = lambda: False,
    show: Callable[[str], None] | None = None,
) -> int:
    """Publish bearings until ``stop()`` or the duration; the number published."""
    import zenoh

    from links.mesh.zenoh_bus import ZenohBus, zenoh_config

    spec = scenario.localisation
    if spec is None:
        raise ScenarioError("localisation", "the scenario has no [localisation] section")
    truth = options.emitter or (spec.simulator.emitter if spec.simulator else None)
    if truth is None:
        raise ScenarioError("--emitter", "give the emitter (or [localisation.simulator])")
    rate = options.rate_hz or spec.sensor_rate_hz
    rng = np.random.default_rng([options.seed, 17])
    t0 = time.time() if options.t0_s is None else options.t0_s
    end = None if options.duration_s is None else time.monotonic() + options.duration_s
    sent = 0
    conf = zenoh_config(connect=list(options.connect))
    with ZenohBus(observer_config(scenario, options.key), conf) as bus:
        observer = Observer(scenario, bus)
        session = zenoh.open(zenoh_config(listen=(), connect=list(options.connect)))
        try:
            pubs = {
                u: session.declare_publisher(bearing_key(scenario.name, u))
                for u in scenario.uav_ids
            }
            next_t = time.monotonic()
            while not stop() and (end is None or time.monotonic() < end):
                observer.poll(max(0.0, next_t - time.monotonic()))
                if time.monotonic() < next_t:
                    continue
                next_t += 1.0 / rate
                positions = {
                    i: p
                    for i, s in observer.statuses.items()
                    if isinstance(p := s.get("position_enu_m"), list) and len(p) == 3
                }
                for uid, r in bearings_for(
                    truth, positions, time.time(), t0, scenario, rng
                ).items():
                    pubs[uid].put(encode_bearing(r))
                    sent += 1
                if show is not None and positions:
                    show(f"emitter: {sent} bearings to {len(positions)} UAVs")
        finally:
            session.close()
    return sent

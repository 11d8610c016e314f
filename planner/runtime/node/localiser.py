"""The node's part of the closed loop: its bearings in, its share of the emitter estimate
out (in its status), its neighbours' shares in.

Bearings arrive from the UAV's own direction-finding driver on the node's Zenoh session
(:mod:`links.mesh.sensor`), in a transport thread: each is validated, its position turned
into ENU about the mission origin, and queued in a bounded deque (the oldest dropped when
full; malformed ones counted and dropped). Every status period the node drains the queue
into its :class:`~planner.core.estimator.NodeEstimator`, takes one push-sum step and puts
the running total in its status body (``emitter.total``); the totals of its neighbours
arrive in theirs, authenticated like every status. The status also carries the estimate
and its covariance for the ground station.

Status field ``emitter``::

    {"total": {"generation": int, "count": int, "mass": [floats], "weight": float},
     "enu_m": [e, n, u], "cov_m2": [9 floats, row-major], "sqrt_trace_m": float,
     "at_s": float, "bearings": int, "malformed": int, "dropped": int,
     "replan": null | {...} (the leader's announcement, :mod:`.announce`),
     "refused": null | int (the last re-plan this node refused or abandoned)}
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from links.mesh.sensor import BearingError, bearing_key, decode_bearing
from planner.config.localisation import LocalisationSpec
from planner.core import localisation as loc
from planner.core.estimator import Estimate, NodeEstimator
from planner.core.frames import geodetic_to_enu
from planner.core.sumconsensus import Total
from planner.scenario import Scenario

QUEUE = 512
"""Bearings a node holds between two status periods (the oldest are dropped beyond)."""
MAX_FUTURE_S = 5.0
"""A bearing stamped further ahead of the node's clock than this is refused."""


def _total_from(body: Any, size: int) -> Total | None:
    """A neighbour's push-sum total from its status' ``emitter`` field, or None."""
    if not isinstance(body, dict) or not isinstance(body.get("total"), dict):
        return None
    t = body["total"]
    try:
        gen, count, weight = t["generation"], t["count"], t["weight"]
        mass = t["mass"]
        if type(gen) is not int or type(count) is not int or type(weight) not in (int, float):
            return None
        if not isinstance(mass, list) or len(mass) != size:
            return None
        if any(type(v) not in (int, float) for v in mass):
            return None
        return Total(gen, count, np.array(mass, float), float(weight))
    except KeyError:
        return None


class Localiser:
    """One node's estimator, fed by its sensor and its neighbours' statuses.

    Args:
        scenario: the formation's scenario (its ``[localisation]`` section is used).
        me: this UAV's id.
        members, out_degree: the push-sum's members and how many of them hear this node.
        clock: the formation's common clock (the bearings' ``t_s`` are on it).
    """

    def __init__(
        self,
        scenario: Scenario,
        me: int,
        members: Iterable[int],
        out_degree: int,
        clock: Callable[[], float],
    ) -> None:
        assert scenario.localisation is not None
        self.spec: LocalisationSpec = scenario.localisation
        self.scenario = scenario
        self.me = me
        self.clock = clock
        now = clock()
        self.estimator = NodeEstimator(
            self.spec.estimator(scenario.target_enu_m), members, out_degree, now
        )
        self.key = bearing_key(scenario.name, me)
        self._queue: deque[loc.Bearings] = deque(maxlen=QUEUE)
        self._lock = threading.Lock()
        self.received = self.malformed = self.dropped = 0
        self.absorbed = self.ignored = 0
        self.replan: dict[str, Any] | None = None
        self.refused: int | None = None
        self._last: dict[str, Any] | None = None

    # -- input ------------------------------------------------------------------------

    def on_bearing(self, payload: bytes) -> None:
        """A sensor message (any thread): validated and queued, or counted and dropped."""
        try:
            r = decode_bearing(payload)
            if r.t_s > self.clock() + MAX_FUTURE_S:
                raise BearingError("t_s", "is in the future")
        except BearingError:
            with self._lock:
                self.malformed += 1
            return
        enu = geodetic_to_enu(r.lat_deg, r.lon_deg, r.alt_amsl_m, self.scenario.origin)
        b = loc.Bearings(
            np.array([r.t_s]),
            np.asarray(enu, float)[None, :],
            np.array([r.azimuth_rad]),
            np.array([r.elevation_rad]),
            np.array([r.sigma_az_rad]),
            np.array([r.sigma_el_rad]),
        )
        with self._lock:
            if len(self._queue) == self._queue.maxlen:
                self.dropped += 1
            self._queue.append(b)
            self.received += 1

    def absorb(self, sender: int, emitter_field: Any) -> None:
        """A neighbour's status ``emitter`` field."""
        total = _total_from(emitter_field, self.estimator.config.size)
        if total is not None and self.estimator.absorb(sender, total):
            self.absorbed += 1
        else:
            self.ignored += 1

    def restart(self, members: Iterable[int], out_degree: int, generation: int) -> None:
        """A new member set (an epoch without a lost member): a new push-sum generation."""
        self.estimator.restart(members, out_degree, generation, self.clock())

    # -- one round --------------------------------------------------------------------

    def step(self) -> dict[str, Any]:
        """Take the queued bearings, one push-sum step, fuse; the status field."""
        now = self.clock()
        with self._lock:
            batch = list(self._queue)
            self._queue.clear()
        if batch:
            self.estimator.add(loc.Bearings.concat(batch), now)
        total = self.estimator.round(now)
        est = self.estimator.update(now)
        self._last = self._field(total, est)
        return self._last

    def estimate(self) -> Estimate:
        return self.estimator.estimate(self.clock())

    def _field(self, total: Total, est: Estimate) -> dict[str, Any]:
        cov = est.position_cov
        finite = bool(np.all(np.isfinite(cov)) and np.all(np.isfinite(est.position_enu_m)))
        return {
            "total": {
                "generation": total.generation,
                "count": total.count,
                "mass": [float(v) for v in total.mass],
                "weight": float(total.weight),
            },
            "enu_m": [float(v) for v in est.position_enu_m] if finite else None,
            "cov_m2": [float(v) for v in cov.reshape(-1)] if finite else None,
            "sqrt_trace_m": est.sqrt_trace_m
            if finite and math.isfinite(est.sqrt_trace_m)
            else None,
            "at_s": float(est.at_s),
            "bearings": self.estimator.taken,
            "malformed": self.malformed,
            "dropped": self.dropped,
            "replan": self.replan,
            "refused": self.refused,
        }

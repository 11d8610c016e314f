"""``parallax swarm SCENARIO --emitter …``: the closed loop over real node processes.

After every first mission is verified, an emitter process (``parallax emitter``, the
true emitter hidden from the nodes) publishes each UAV's noisy bearing from the position
its node last read from its mock vehicle; the nodes (started with ``--start-missions``)
fly their missions, agree on the estimate in their statuses and re-plan when their
leader says so. This module watches that through the demo's observer: the estimate's
error about the truth as it falls, each re-plan with its predicted gain, and at the end
the final error against the estimate's √trace (the CRLB of the geometry flown).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from planner.core.emitter import TrueEmitter
from planner.runtime.groundstation import Observer
from planner.scenario import Scenario

REPORT_EVERY_S = 5.0


class _Out(Protocol):
    def note(self, line: str) -> None: ...

    def show(self, headline: str, rows: Any = (), header: Any = ()) -> None: ...


@dataclass
class LoopSummary:
    """What the loop showed (metres; times from the emitter's start)."""

    ok: bool = False
    message: str = ""
    trace: list[tuple[float, float, float, float]] = field(default_factory=list)
    replans: list[dict[str, Any]] = field(default_factory=list)
    final_error_m: float | None = None
    final_sqrt_trace_m: float | None = None
    final_spread_m: float | None = None
    final_positions: dict[int, list[float]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "message": self.message,
            "trace": [
                {"t_s": t, "error_m": e, "sqrt_trace_m": s, "spread_m": d}
                for t, e, s, d in self.trace
            ],
            "replans": self.replans,
            "final_error_m": self.final_error_m,
            "final_sqrt_trace_m": self.final_sqrt_trace_m,
            "final_spread_m": self.final_spread_m,
            "final_positions_enu_m": {str(k): v for k, v in self.final_positions.items()},
        }


def emitter_command(
    scenario_path: str, connect: str, emitter: str, key_file: str | None, t0_wall: float
) -> list[str]:
    """``parallax emitter`` for the demo (the emitter at E,N,U at ``t0_wall``)."""
    cmd = ["emitter", "--scenario", scenario_path, "--connect", connect, "--emitter", emitter]
    cmd += ["--t0", repr(t0_wall)]
    return cmd + (["--key-file", key_file] if key_file else [])


def _estimates(obs: Observer) -> dict[int, tuple[np.ndarray, float]]:
    out = {}
    for i, s in obs.statuses.items():
        em = s.get("emitter")
        if isinstance(em, dict) and em.get("enu_m") and em.get("sqrt_trace_m") is not None:
            out[i] = (np.array(em["enu_m"], float), float(em["sqrt_trace_m"]))
    return out


def watch_loop(
    scenario: Scenario,
    obs: Observer,
    truth: TrueEmitter,
    t0_wall: float,
    duration_s: float,
    out: _Out,
    alive: set[int],
) -> LoopSummary:
    """Watch for ``duration_s`` s; the summary and its verdict."""
    res = LoopSummary()
    seen_replans: set[int] = set()
    start = time.monotonic()
    next_report = start + REPORT_EVERY_S
    while time.monotonic() - start < duration_s:
        obs.poll(0.5)
        for i in sorted(obs.statuses):
            a = (obs.statuses[i].get("emitter") or {}).get("replan")
            if isinstance(a, dict) and a.get("number") not in seen_replans:
                seen_replans.add(a["number"])
                res.replans.append(
                    {
                        "number": a["number"],
                        "gain": a.get("gain"),
                        "around_enu_m": a.get("around_enu_m"),
                        "by": i,
                    }
                )
                around = ", ".join(f"{v:.1f}" for v in a.get("around_enu_m") or [])
                out.note(
                    f"re-plan {a['number']} by UAV {i} around ({around}): predicted "
                    f"GDOP gain {a.get('gain', float('nan')):.3f}"
                )
        if time.monotonic() >= next_report:
            next_report += REPORT_EVERY_S
            _report(res, obs, truth, t0_wall, out, alive)
    _report(res, obs, truth, t0_wall, out, alive)
    return _verdict(res, obs, alive)


def _report(
    res: LoopSummary, obs: Observer, truth: TrueEmitter, t0_wall: float, out: _Out, alive: set[int]
) -> None:
    est = {i: v for i, v in _estimates(obs).items() if i in alive}
    if not est:
        out.show("closed loop: waiting for the first estimates…")
        return
    t = time.time() - t0_wall
    leader = min(est)
    pos, sd = est[leader]
    err = float(np.linalg.norm(pos - truth.at(t)))
    pts = np.array([p for p, _ in est.values()])
    spread = float(np.max(np.linalg.norm(pts - pos, axis=1)))
    res.trace.append((t, err, sd, spread))
    res.final_error_m, res.final_sqrt_trace_m, res.final_spread_m = err, sd, spread
    out.note(
        f"t = {t:6.1f} s: estimate error {err:8.2f} m, sqrt(trace) {sd:7.2f} m, "
        f"nodes agree within {spread:.2f} m, re-plans {len(res.replans)}"
    )


def _verdict(res: LoopSummary, obs: Observer, alive: set[int]) -> LoopSummary:
    for i in sorted(alive):
        p = (obs.statuses.get(i) or {}).get("position_enu_m")
        if isinstance(p, list) and len(p) == 3:
            res.final_positions[i] = [float(v) for v in p]
    if len(res.trace) < 2:
        res.message = "no estimates heard from the nodes"
        return res
    first, last = res.trace[0], res.trace[-1]
    replanned = {i for i in alive if (obs.statuses.get(i) or {}).get("replans", 0) >= 1}
    checks = [
        (last[1] < first[1], f"the error did not fall ({first[1]:.2f} -> {last[1]:.2f} m)"),
        (bool(res.replans), "the formation never re-planned"),
        (replanned == alive, f"UAVs {sorted(alive - replanned)} did not carry out a re-plan"),
        (last[1] < 3.0 * last[2], f"final error {last[1]:.2f} m is not below 3 x sqrt(trace)"),
    ]
    failed = [why for ok, why in checks if not ok]
    res.ok = not failed
    res.message = (
        "; ".join(failed)
        if failed
        else (
            f"error fell from {first[1]:.1f} m to {last[1]:.2f} m; CRLB sqrt(trace) "
            f"{last[2]:.2f} m; {len(res.replans)} re-plans"
        )
    )
    return res


def describe_loop(loop: LoopSummary | None) -> list[str]:
    """The summary's lines about the closed loop."""
    if loop is None:
        return ["closed loop: not run (the first missions were not all verified)"]
    lines = [f"closed loop: {'OK' if loop.ok else 'FAILED'}: {loop.message}"]
    for r in loop.replans:
        lines.append(f"  re-plan {r['number']}: predicted GDOP gain {r['gain']:.3f}")
    if loop.final_error_m is not None:
        lines.append(
            f"  final error {loop.final_error_m:.2f} m; CRLB sqrt(trace) "
            f"{loop.final_sqrt_trace_m:.2f} m; nodes agree within {loop.final_spread_m:.2f} m"
        )
    return lines

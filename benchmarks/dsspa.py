"""DSSPA benchmark: the figures of issue 9, printed as Markdown tables, in one run.

    .venv/bin/python benchmarks/dsspa.py [--sections optimum noise scale compare reduced]
        [--sizes 19 100 1000 10000] [--compare-sizes 19 100 1000] [--random 24]
        [--profile N]

Sections (each a table; see docs/benchmarks.md for what was measured and how to read it):

- ``optimum``: every shipped scenario, ``crlb``, link loss 0 and 0.3, seeds 1–3, and
  ``--random`` random layered scenarios (``tests/randomlayers.py``): the committed plan's
  network GDOP over the centralised reference's (``solve_reference``), rounds to commit.
- ``noise``: ``estimate_sigma_m`` 10 and 50 m at 19 UAVs, both objectives: rounds to
  commit, the round budget, the plan's cost over the reference's.
- ``scale``: in-process runs of ``--sizes`` UAVs (``benchmarks/synthetic.py``), both
  objectives: wall time to build the epoch (start, model, step, graph) and to simulate
  until every node committed, rounds, the arrays' time per node and round, the onboard
  per-node step (what one UAV computes per round, timed on a sample of nodes) and the
  size of their state messages (the DSSPA message, the mesh body, the body on the wire,
  the body's member runs).
- ``compare``: DSSPA, PSO and MA against the reference at ``--compare-sizes`` UAVs
  (``crlb``), with fair counts: every PSO/MA objective evaluation, and for DSSPA what
  every vehicle computes before round 0 (scan, polish, model: ``config.start_evaluations``)
  plus one local evaluation per vehicle and round, all in units of one global-cost
  evaluation (N sensors); per vehicle and in total; wall time.

- ``reduced`` (not in the default run): the re-plan after members are lost, every shipped
  scenario without each one of its UAVs and two pairs (``tests/lostmembers.py``), both
  objectives, link loss 0 and 0.3, warnings as errors: committed or not, the plan's
  network GDOP and cost over the reduced problem's reference, rounds, wall time per
  scenario (``tests/test_dsspa_reduced.py`` runs a seeded sample of these cases).

A script that prints figures, not a timed test.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import io
import json
import math
import pstats
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from lostmembers import all_cases, run_case
from randomlayers import random_scenario
from synthetic import SCENARIOS, scenario_for

from links.mesh.body import encode_body
from planner import assemble
from planner.core import dsspa
from planner.core.baselines.mayfly import solve_mayfly
from planner.core.baselines.pso import solve_pso
from planner.core.baselines.reference import solve_reference
from planner.core.message import StateMessage
from planner.runtime.fleet import Fleet
from planner.runtime.rounds import body_size
from planner.runtime.simulate import run_scenario, simulate
from planner.scenario import load_scenario

SHIPPED = ["paper-exp1", "paper-exp2", "paper-exp3", "altitude-exp1", "altitude-exp2"]
SHIPPED += ["altitude-exp3"]


def _table(header: list[str]) -> None:
    print("| " + " | ".join(header) + " |")
    print("| " + " | ".join("---" for _ in header) + " |")


def _row(cells: list[object]) -> None:
    print("| " + " | ".join(str(c) for c in cells) + " |", flush=True)


# --- optimum ------------------------------------------------------------------------------


def section_optimum(random_count: int) -> None:
    print("\n## The committed plan against the centralised optimum (crlb)\n")
    _table(["scenario", "loss", "seeds", "GDOP / reference (worst)", "rounds to commit"])
    for name in SHIPPED:
        sc = load_scenario(SCENARIOS / f"{name}.toml")
        ref = None
        for loss in (0.0, 0.3):
            ratios, rounds = [], []
            for seed in (1, 2, 3):
                run = run_scenario(sc, objective="crlb", link_loss=loss, seed=seed, record=False)
                if ref is None:
                    ref = solve_reference(run.problem, seed=0).gdop_m
                ok = run.result.converged
                ratios.append(run.problem.gdop_m(run.result.x) / ref if ok else math.inf)
                rounds.append(run.result.rounds)
            _row([name, loss, "1–3", f"{max(ratios):.6f}", f"{min(rounds)}–{max(rounds)}"])
    worst, rounds, layers = 1.0, [], []
    for seed in range(random_count):
        run = run_scenario(random_scenario(seed), record=False)
        ref = solve_reference(run.problem, seed=0).gdop_m
        ratio = run.problem.gdop_m(run.result.x) / ref if run.result.converged else math.inf
        worst, layers = max(worst, ratio), [*layers, len(run.problem.formation.layers)]
        rounds.append(run.result.rounds)
    _row(
        [
            f"{random_count} random ({min(layers)}–{max(layers)} layers)",
            0.0,
            1,
            f"{worst:.6f}",
            f"{min(rounds)}–{max(rounds)}",
        ]
    )


# --- noise --------------------------------------------------------------------------------


def section_noise() -> None:
    print("\n## Noisy target estimates, 19 UAVs, no loss\n")
    _table(["scenario", "objective", "σ_e (m)", "status", "rounds", "budget", "cost / reference"])
    for name in ("paper-exp3", "altitude-exp3"):
        base = load_scenario(SCENARIOS / f"{name}.toml")
        for objective in ("paper", "crlb"):
            for sigma in (10.0, 50.0):
                spec = dataclasses.replace(base.dsspa, estimate_sigma_m=sigma)
                run = run_scenario(
                    dataclasses.replace(base, dsspa=spec), objective=objective, record=False
                )
                ref = solve_reference(run.problem, seed=0).cost
                r = run.result
                cost = run.problem.global_cost(r.x) / ref if r.converged else math.inf
                status = "committed" if r.converged else r.message
                _row(
                    [
                        name,
                        objective,
                        sigma,
                        status,
                        r.rounds,
                        run.config.budget_rounds,
                        f"{cost:.7f}",
                    ]
                )


# --- scale --------------------------------------------------------------------------------


def _onboard_sample(epoch: assemble.Epoch, sample: int = 40) -> tuple[float, dict[str, list[int]]]:
    """(median µs of one node's step, sizes in bytes) on a sample of nodes after three
    rounds of the arrays. Sizes: ``dsspa`` its DSSPA message's JSON; ``body`` its mesh
    ``state`` body's (``StateMessage``), its ``bytes_sent``; ``wire`` that body encoded
    by the mesh (``encode_body``); ``epoch`` the member runs' JSON."""
    p, cfg, sch = epoch.problem, epoch.config, epoch.schedule
    fleet = Fleet(p, sch, cfg)
    alive = np.ones(len(sch.nodes), bool)
    for t in range(3):
        fleet.step(t, alive)
    states = fleet.states()
    col = {i: k for k, i in enumerate(sch.nodes)}
    picks = np.linspace(0, len(sch.nodes) - 1, min(sample, len(sch.nodes))).astype(int)
    times: list[float] = []
    sizes: dict[str, list[int]] = {"dsspa": [], "body": [], "wire": [], "epoch": []}
    for k in picks:
        i = sch.nodes[k]
        inbox = [fleet.message(col[j]) for j in sch.neighbours(i)]
        state = dataclasses.replace(states[i], model=dsspa.init_state(p, i, config=cfg).model)
        t0 = time.perf_counter()
        dsspa.step(state, inbox, 3, problem=p, config=cfg)
        times.append(time.perf_counter() - t0)
        body = StateMessage(fleet.message(int(k)), epoch.members).to_body()
        sizes["dsspa"].append(body_size(fleet.message(int(k)).to_body()))
        sizes["body"].append(body_size(body))
        sizes["wire"].append(len(encode_body(body)))
        sizes["epoch"].append(len(json.dumps(body["epoch"], separators=(",", ":"))))
    return 1e6 * float(np.median(times)), sizes


def _mean_max(values: list[int]) -> str:
    return f"{np.mean(values):.0f} ({max(values)})"


def section_scale(ns: list[int]) -> None:
    print("\n## In process, no loss: build, rounds, wall, per-node work, message size\n")
    _table(
        [
            "N",
            "objective",
            "status",
            "rounds",
            "epoch build (s)",
            "simulation (s)",
            "total (s)",
            "µs per node-round (arrays)",
            "onboard step (µs)",
            "DSSPA message bytes mean (max)",
            "mesh state body bytes mean (max)",
            "on the wire mean (max)",
            "epoch field bytes",
            "GDOP (m)",
        ]
    )
    for n in ns:
        sc = scenario_for(n)
        for objective in ("paper", "crlb"):
            t0 = time.perf_counter()
            epoch = assemble.build_epoch(sc, overrides=assemble.Overrides(objective=objective))
            t1 = time.perf_counter()
            res = simulate(
                epoch.problem,
                epoch.schedule,
                epoch.config,
                max_rounds=epoch.max_rounds,
                record=False,
            )
            t2 = time.perf_counter()
            step_us, sizes = _onboard_sample(epoch)
            x = res.x if res.x is not None else res.states[res.alive[0]].x
            per = 1e6 * (t2 - t1) / (res.rounds * n)
            status = "committed" if res.converged else res.message
            _row(
                [
                    n,
                    objective,
                    status,
                    res.rounds,
                    f"{t1 - t0:.2f}",
                    f"{t2 - t1:.2f}",
                    f"{t2 - t0:.2f}",
                    f"{per:.1f}",
                    f"{step_us:.0f}",
                    _mean_max(sizes["dsspa"]),
                    _mean_max(sizes["body"]),
                    _mean_max(sizes["wire"]),
                    max(sizes["epoch"]),
                    f"{epoch.problem.gdop_m(x):.3f}",
                ]
            )


# --- compare ------------------------------------------------------------------------------


def _first_within(trace: np.ndarray, goal: float) -> int | None:
    hit = np.nonzero(np.asarray(trace) <= goal)[0]
    return int(hit[0]) if len(hit) else None


def section_compare(sizes: list[int], accuracy: float) -> None:
    print(f"\n## DSSPA, PSO, MA to within {accuracy:g} of the reference cost (crlb), fair counts\n")
    print("Evaluations in units of one global-cost evaluation (N sensors).\n")
    _table(
        [
            "N",
            "method",
            "reached",
            "iterations",
            "evaluations per vehicle",
            "evaluations in total",
            "wall (s)",
        ]
    )
    for n in sizes:
        sc = scenario_for(n)
        problem = assemble.build_problem(sc, objective="crlb")
        t0 = time.perf_counter()
        ref = solve_reference(problem, x0=problem.x_init, seed=0)
        _row(
            [
                n,
                "reference",
                "—",
                ref.starts,
                f"{ref.evaluations}",
                f"{ref.evaluations}",
                f"{time.perf_counter() - t0:.2f}",
            ]
        )
        goal = ref.cost * (1.0 + accuracy)
        _compare_dsspa(sc, problem, n, goal)
        for name, solver in (("PSO", solve_pso), ("MA", solve_mayfly)):
            t0 = time.perf_counter()
            r = solver(problem, seed=0, x0=problem.x_init, target_cost=goal, max_iterations=2000)
            wall = time.perf_counter() - t0
            k = _first_within(r.trace, goal)
            reached = "yes" if k is not None else f"no ({r.cost / ref.cost - 1:.1e})"
            _row([n, name, reached, r.iterations, r.evaluations, r.evaluations, f"{wall:.2f}"])


def _compare_dsspa(sc, problem, n: int, goal: float) -> None:
    """DSSPA's row: rounds until every copy is within the goal, counts and wall to commit."""
    t0 = time.perf_counter()
    run = run_scenario(sc, objective="crlb", record=n <= 100)
    wall = time.perf_counter() - t0
    res, cfg = run.result, run.config
    if res.traces is not None:
        k = _first_within(np.nanmax(res.traces.global_cost, axis=1), goal)
        rounds = res.rounds if k is None else k + 1
    else:
        rounds = res.rounds
    reached = "yes" if res.converged and problem.global_cost(res.x) <= goal else "no"
    per_vehicle = cfg.start_evaluations + rounds / n
    total = n * cfg.start_evaluations + rounds
    _row(
        [
            n,
            "DSSPA",
            reached,
            f"{rounds} rounds ({res.rounds} to commit)",
            f"{per_vehicle:.1f}",
            f"{total:.0f}",
            f"{wall:.2f} (to commit, all N in one process)",
        ]
    )


# --- reduced ------------------------------------------------------------------------------


def section_reduced() -> None:
    print("\n## The re-plan after members are lost (every single UAV, two pairs)\n")
    _table(
        [
            "scenario",
            "objective",
            "loss",
            "cases",
            "committed",
            "GDOP / reference (worst)",
            "cost / reference (worst)",
            "rounds",
            "wall (s)",
        ]
    )
    groups: dict[tuple[str, str, float], list] = {}
    for case in all_cases():
        groups.setdefault((case.scenario, case.objective, case.loss), []).append(case)
    failures = []
    for (name, objective, loss), cases in groups.items():
        t0 = time.perf_counter()
        outs = []
        for case in cases:
            try:
                outs.append(run_case(case))
            except Exception as exc:  # a crash or a RuntimeWarning: counted, named below
                failures.append(f"{case.id}: {type(exc).__name__}: {exc}")
        ok = [o for o in outs if o.committed]
        worst_g = max((o.gdop_ratio for o in ok), default=math.inf)
        worst_c = max((o.cost_ratio for o in ok), default=math.inf)
        rounds = [o.rounds for o in ok] or [0]
        _row(
            [
                name,
                objective,
                loss,
                len(cases),
                len(ok),
                f"{worst_g:.6f}",
                f"{worst_c:.6f}",
                f"{min(rounds)}–{max(rounds)}",
                f"{time.perf_counter() - t0:.1f}",
            ]
        )
    for line in failures:
        print(f"\n- {line}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sections", nargs="+", default=["optimum", "noise", "scale", "compare"])
    ap.add_argument("--sizes", type=int, nargs="+", default=[19, 100, 1000, 10000])
    ap.add_argument("--compare-sizes", type=int, nargs="+", default=[19, 100, 1000])
    ap.add_argument("--random", type=int, default=24)
    ap.add_argument("--accuracy", type=float, default=1e-3)
    ap.add_argument("--profile", type=int, metavar="N", help="cProfile one crlb run of size N")
    args = ap.parse_args(argv)
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        run_scenario(scenario_for(args.profile), objective="crlb", record=False)
        prof.disable()
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("cumtime").print_stats(25)
        print(buf.getvalue())
        return 0
    print(f"# DSSPA benchmark ({time.strftime('%Y-%m-%d %H:%M')}, python {sys.version.split()[0]})")
    if "optimum" in args.sections:
        section_optimum(args.random)
    if "noise" in args.sections:
        section_noise()
    if "scale" in args.sections:
        section_scale(args.sizes)
    if "compare" in args.sections:
        section_compare(args.compare_sizes, args.accuracy)
    if "reduced" in args.sections:
        section_reduced()
    return 0


if __name__ == "__main__":
    sys.exit(main())

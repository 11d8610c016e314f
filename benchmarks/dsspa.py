"""DSSPA benchmark: rounds and wall time to commit, bytes per node per round, baselines.

    .venv/bin/python benchmarks/dsspa.py [--sizes 6 19 100 1000] [--objective paper crlb]
        [--compare-sizes 6 19] [--profile N]

For N = 6 and 19 the paper's scenarios (``paper-exp1``, ``paper-exp3``) are used; for
larger N a synthetic scenario is generated as TOML text and parsed by the scenario module:
layers of equal count 1.5 km apart along the first axis from 25 km, UAVs scattered near a
ring of 1.3 ρ_lo, and a connected mesh — a ring in every layer, two seeded random chords
per UAV inside its layer, and every UAV linked to the UAV at the same angular position in
the next layer (1.5 km away). With only every tenth UAV linked across layers the `paper`
objective's copies mix so slowly that 100 UAVs commit (through the agreement's fallback)
with copies still 20 % apart; one cross-layer link per UAV fixes that.

Figures printed per (N, objective), DSSPA in process with no link loss, traces off:

- rounds: rounds until every node has committed the same plan and the first round at
  which every node had converged (its own step and its disagreement with its neighbours
  under the tolerance for ``patience`` rounds); committing takes a further hold
  (:func:`planner.core.graphs.commit_hold`) in which the best proposal must stay unchanged;
- wall: wall time of the whole simulation to commit (all N nodes, one process), per
  round, and of a second run stopped at the round every node had converged;
- bytes/node/round: JSON size of the message a node sends per round
  (``Message.to_body``, compact separators; one broadcast per node per round): the mean
  over every message delivered in the run, and the mean and largest over all nodes'
  round-5 messages (before any plan proposal is attached);
- the committed plan's network GDOP against the centralised reference.

The comparison (``--compare-sizes``) measures, in the same run, how many iterations, cost
evaluations and how much wall time DSSPA, PSO and the mayfly algorithm need to bring the
true global cost within ``--accuracy`` (relative) of the centralised reference. DSSPA's
wall time to that accuracy is a second run stopped at the round the traced run reached it.
This is a script that prints figures, not a timed test.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import itertools
import json
import math
import pstats
import sys
import time
from pathlib import Path

import numpy as np

from planner import assemble
from planner.assemble import build_problem
from planner.core.baselines.mayfly import solve_mayfly
from planner.core.baselines.pso import solve_pso
from planner.core.baselines.reference import solve_reference
from planner.runtime.simulate import run_scenario
from planner.scenario import Scenario, load_scenario, parse_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
PAPER = {6: "paper-exp1", 9: "paper-exp2", 19: "paper-exp3"}


def synthetic_toml(n: int, *, per_layer: int | None = None, seed: int = 0) -> str:
    """TOML text of a synthetic n-UAV scenario (see the module doc)."""
    per = per_layer or max(10, n // 10)
    counts = [per] * (n // per) + ([n % per] if n % per else [])
    if counts[-1] < 3 and len(counts) > 1:
        counts[-2] += counts.pop()
    rng = np.random.default_rng(seed)
    base = 1000.0
    target = np.array([10000.0, 10000.0, 10000.0])
    rho_lo = [base / (2.0 * math.sin(math.pi / c)) if c > 2 else base / 2 for c in counts]
    rho_hi = 1.6 * max(rho_lo) + 2000.0
    lines = [
        "[mission]",
        f'name = "synthetic-{n}"',
        f'description = "Synthetic benchmark: {n} UAVs in {len(counts)} layers 1.5 km apart."',
        "origin = { lat_deg = 47.397742, lon_deg = 8.545594, alt_m = 488.0 }",
        "",
        "[target]",
        "enu_m = [10000.0, 10000.0, 10000.0]",
        "",
        "[formation]",
        'layer_axis = "east"',
        "safe_separation_m = 1500.0",
        f"baseline_m = {base}",
        "min_separation_m = 100.0",
        f"rho_hi_m = {rho_hi:.1f}",
        'error_model = "isotropic"',
        "sigma_rad = 0.01",
        "",
    ]
    ids_by_layer: list[list[int]] = []
    uid = 1
    for c in counts:
        ids_by_layer.append(list(range(uid, uid + c)))
        uid += c
    for q, ids in enumerate(ids_by_layer):
        lines += [
            "[[formation.layers]]",
            f"offset_m = {25000.0 + 1500.0 * q:.1f}",
            f"uav_ids = [{', '.join(map(str, ids))}]",
            "",
        ]
    for q, ids in enumerate(ids_by_layer):
        c = len(ids)
        for k, i in enumerate(ids):
            a = 2.0 * math.pi * k / c + rng.normal(0.0, 0.3 / c)
            r = 1.3 * rho_lo[q] * (1.0 + rng.normal(0.0, 0.05))
            p = target + np.array(
                [25000.0 + 1500.0 * q + rng.normal(0.0, 60.0), r * math.cos(a), r * math.sin(a)]
            )
            lines += ["[[uavs]]", f"id = {i}", f"enu_m = [{p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}]", ""]
    edges: set[tuple[int, int]] = set()
    for ids in ids_by_layer:
        c = len(ids)
        for k in range(c):
            edges.add(tuple(sorted((ids[k], ids[(k + 1) % c]))))
            if c > 4:
                for _ in range(2):
                    j = int(rng.integers(c))
                    if j != k:
                        edges.add(tuple(sorted((ids[k], ids[j]))))
    for a, b in itertools.pairwise(ids_by_layer):
        for k in range(len(a)):
            edges.add((a[k], b[min(len(b) - 1, k * len(b) // len(a))]))
    edge_text = ", ".join(f"[{a}, {b}]" for a, b in sorted(edges) if a != b)
    lines += [
        "[objective]",
        'name = "paper"',
        'form = "exact"',
        "",
        "[dsspa]",
        "max_rounds = 3000",
        "seed = 1",
        "",
        "[comm]",
        f"edges = [{edge_text}]",
        "drop_probability = 0.0",
        "",
    ]
    return "\n".join(lines)


def scenario_for(n: int) -> Scenario:
    if n in PAPER:
        return load_scenario(SCENARIOS / f"{PAPER[n]}.toml")
    return parse_scenario(synthetic_toml(n), name=f"synthetic-{n}")


def bench_convergence(
    n: int, objective: str, *, with_reference: bool, max_rounds: int | None = None
) -> dict:
    sc = scenario_for(n)
    t0 = time.perf_counter()
    run = run_scenario(
        sc, objective=objective, record=False, count_bytes=True, max_rounds=max_rounds
    )
    wall = time.perf_counter() - t0
    res = run.result
    out = {
        "n": n,
        "objective": objective,
        "status": res.message,
        "rounds": res.rounds,
        "commit": res.commit_round,
        "conv": res.all_converged,
        "wall_s": wall,
        "bytes_mean": res.message_bytes / max(1, res.messages),
        "messages": res.messages,
    }
    x = res.x if res.x is not None else res.states[res.alive[0]].x
    out["gdop_m"] = run.problem.gdop_m(x)
    out["wall_conv_s"] = math.nan
    if res.all_converged >= 0:
        t0 = time.perf_counter()
        run_scenario(sc, objective=objective, record=False, max_rounds=res.all_converged + 1)
        out["wall_conv_s"] = time.perf_counter() - t0
    if with_reference:
        ref = solve_reference(run.problem, x0=run.problem.x_init, starts=8)
        out["ref_gdop_m"] = ref.gdop_m
    return out


def outgoing_bytes(n: int, objective: str) -> tuple[float, int]:
    """Mean and max JSON size of one round's outgoing messages after a few rounds."""
    from planner.assemble import make_config
    from planner.core import dsspa

    sc = scenario_for(n)
    problem = build_problem(sc, objective=objective)
    schedule = assemble.build_schedule(sc)
    config = make_config(sc, problem, schedule)
    states = {i: dsspa.init_state(problem, i) for i in schedule.nodes}
    outbox: dict[int, dsspa.Message] = {}
    for t in range(6):
        new = {}
        for i in schedule.nodes:
            inbox = [outbox[j] for j in schedule.neighbours(i) if j in outbox]
            states[i], new[i] = dsspa.step(states[i], inbox, t, problem=problem, config=config)
        outbox = new
    sizes = [len(json.dumps(m.to_body(), separators=(",", ":"))) for m in outbox.values()]
    return float(np.mean(sizes)), int(max(sizes))


def bench_compare(n: int, objective: str, accuracy: float, seed: int = 0) -> list[dict]:
    sc = scenario_for(n)
    problem = build_problem(sc, objective=objective)
    t0 = time.perf_counter()
    ref = solve_reference(problem, x0=problem.x_init, seed=seed)
    ref_wall = time.perf_counter() - t0
    goal = ref.cost * (1.0 + accuracy)
    rows = [
        {
            "method": "reference",
            "iterations": ref.starts,
            "evaluations": ref.evaluations,
            "wall_s": ref_wall,
            "reached": True,
            "cost": ref.cost,
        }
    ]
    traced = run_scenario(sc, objective=objective, record=True)
    tr = traced.result.traces
    assert tr is not None
    worst = np.nanmax(tr.global_cost, axis=1)
    hit = np.nonzero(worst <= goal)[0]
    if len(hit):
        k = int(hit[0]) + 1
        t0 = time.perf_counter()
        run_scenario(sc, objective=objective, record=False, max_rounds=k)
        wall = time.perf_counter() - t0
        rows.append(
            {
                "method": "DSSPA",
                "iterations": k,
                "evaluations": k * problem.n_uavs,
                "wall_s": wall,
                "reached": True,
                "cost": float(worst[k - 1]),
            }
        )
    else:
        rows.append(
            {
                "method": "DSSPA",
                "iterations": traced.result.rounds,
                "evaluations": traced.result.rounds * problem.n_uavs,
                "wall_s": math.nan,
                "reached": False,
                "cost": float(worst[-1]),
            }
        )
    for name, solver in (("PSO", solve_pso), ("MA", solve_mayfly)):
        t0 = time.perf_counter()
        r = solver(problem, seed=seed, x0=problem.x_init, target_cost=goal, max_iterations=2000)
        wall = time.perf_counter() - t0
        rows.append(
            {
                "method": name,
                "iterations": r.iterations,
                "evaluations": r.evaluations,
                "wall_s": wall,
                "reached": r.cost <= goal,
                "cost": r.cost,
            }
        )
    for row in rows:
        row["n"], row["objective"] = n, objective
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[6, 19, 100, 1000])
    ap.add_argument("--objective", nargs="+", default=["paper", "crlb"])
    ap.add_argument("--compare-sizes", type=int, nargs="*", default=[6, 19])
    ap.add_argument("--accuracy", type=float, default=1e-3)
    ap.add_argument("--reference-max", type=int, default=100, help="reference only up to this N")
    ap.add_argument("--profile", type=int, metavar="N", help="cProfile one run of size N")
    ap.add_argument(
        "--max-rounds",
        nargs="+",
        metavar="N=R",
        default=[],
        help="round limit for size N (e.g. 1000=60), default the scenario's",
    )
    args = ap.parse_args(argv)

    limits = {int(a): int(b) for a, b in (v.split("=") for v in args.max_rounds)}
    if args.profile:
        sc = scenario_for(args.profile)
        prof = cProfile.Profile()
        prof.enable()
        run_scenario(
            sc, objective=args.objective[0], record=False, max_rounds=limits.get(args.profile)
        )
        prof.disable()
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(25)
        print(buf.getvalue())
        return 0

    print(f"# DSSPA benchmark ({time.strftime('%Y-%m-%d %H:%M')}, python {sys.version.split()[0]})")
    print()
    print(
        "| N | objective | status | rounds run | committed at | all converged at | "
        "wall to commit (s) | wall/round (ms) | wall to all converged (s) | "
        "bytes/node/round: run mean, round-5 mean (max) | plan GDOP (m) | "
        "reference GDOP (m) |"
    )
    print("| ---: | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for n in args.sizes:
        for obj in args.objective:
            r = bench_convergence(
                n, obj, with_reference=n <= args.reference_max, max_rounds=limits.get(n)
            )
            mean_b, max_b = outgoing_bytes(n, obj)
            ref = f"{r['ref_gdop_m']:.2f}" if "ref_gdop_m" in r else "–"
            print(
                f"| {n} | {obj} | {r['status']} | {r['rounds']} | "
                f"{r['commit'] + 1 if r['commit'] >= 0 else '–'} | "
                f"{r['conv'] + 1 if r['conv'] >= 0 else '–'} | {r['wall_s']:.2f} | "
                f"{1000 * r['wall_s'] / r['rounds']:.1f} | {r['wall_conv_s']:.2f} | "
                f"{r['bytes_mean']:.0f}, {mean_b:.0f} ({max_b}) | {r['gdop_m']:.2f} | {ref} |",
                flush=True,
            )
    if args.compare_sizes:
        print()
        print(
            f"DSSPA vs PSO vs MA to within {args.accuracy:g} (relative) of the reference cost, "
            "same run:"
        )
        print()
        print("| N | objective | method | reached | iterations | evaluations | wall (s) |")
        print("| ---: | --- | --- | --- | ---: | ---: | ---: |")
        for n in args.compare_sizes:
            for obj in args.objective:
                acc = args.accuracy if obj == "crlb" else min(args.accuracy, 1e-6)
                for row in bench_compare(n, obj, acc):
                    print(
                        f"| {n} | {obj} (acc {acc:g}) | {row['method']} | "
                        f"{'yes' if row['reached'] else 'no'} | {row['iterations']} | "
                        f"{row['evaluations']} | {row['wall_s']:.3f} |",
                        flush=True,
                    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

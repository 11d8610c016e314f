"""The committed plan on disk: its document, its digest, and the atomic write."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from planner.assemble import Epoch
from planner.plan import planfile


def plan_digest(plan: tuple[int, ...]) -> str:
    """A short digest of a committed (quantised) plan, for status and comparison."""
    return hashlib.blake2b(json.dumps(list(plan)).encode(), digest_size=8).hexdigest()


def plan_document(epoch: Epoch, x: np.ndarray, round_: int, node_id: int) -> dict[str, Any]:
    """The committed plan in the fields of ``parallax plan``'s JSON."""
    scenario, problem = epoch.scenario, epoch.problem
    formation = problem.formation  # built from this epoch's scenario already
    positions = problem.positions(x)
    gdop_m, bound_m = planfile.plan_gdop(scenario, positions)
    return {
        "objective": problem.objective,
        "converged": True,
        "rounds": round_ + 1,
        "disagreement": 0.0,
        "x": [float(v) for v in x],
        "gdop_m": gdop_m,
        "gdop_bound_m": bound_m,
        **planfile.scenario_json(scenario, formation),
        "uavs": planfile.uavs_json(scenario, formation, positions),
        "members": list(epoch.members),
        "epoch": epoch.number,
        "committed_by": node_id,
    }


def store_plan(state_dir: Path, mission: str, node_id: int, doc: dict[str, Any]) -> Path:
    """Write the plan atomically (temp file, fsync, rename) and return its path."""
    state_dir.mkdir(parents=True, exist_ok=True)
    path = state_dir / f"{mission}-uav{node_id}-plan.json"
    tmp = path.with_suffix(".json.tmp")
    with tmp.open("w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=2)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)
    return path

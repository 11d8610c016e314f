"""Corrupted plan and scenario files, generated (seeded) from good ones, for the fuzz tests.

Every file made here is wrong in a way a strict reader must notice: binary, truncated,
wrong types, missing UAVs or keys, deep nesting, huge arrays, coordinates scaled by
1e300, non-finite numbers, duplicate ids; :func:`make_fifo` adds a FIFO.
"""

from __future__ import annotations

import copy
import json
import os
import random
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

PLAN_CORPUS_SIZE = 80

Doc = dict[str, Any]


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path to a leaf or container below ``doc`` (dict keys, list indices)."""
    out = []
    items = (
        doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    )
    for k, v in items:
        out.append((*prefix, k))
        out.extend(_paths(v, (*prefix, k)))
    return out


def _get(doc: Any, path: tuple[Any, ...]) -> Any:
    for k in path:
        doc = doc[k]
    return doc


def _set(doc: Any, path: tuple[Any, ...], value: Any) -> None:
    _get(doc, path[:-1])[path[-1]] = value


def _wrong_type(value: Any) -> Any:
    if isinstance(value, bool):
        return "yes"
    if isinstance(value, int | float):
        return str(value)
    if isinstance(value, str):
        return 12345
    if isinstance(value, list):
        return {"not": "a list"}
    return [1, 2, 3]


def _required_paths(doc: Doc) -> list[tuple[Any, ...]]:
    """Paths whose value every reader needs (a wrong type there is always an error)."""
    base = ("paper_optimum",) if "paper_optimum" in doc else ()
    out = [("origin", k) for k in ("lat_deg", "lon_deg", "alt_m")]
    for i in range(len(_get(doc, (*base, "uavs")))):
        for k in ("id", "layer", "enu_m", "lat_deg", "lon_deg", "alt_m", "sigma_rad"):
            out.append((*base, "uavs", i, k))
    return out


def plan_mutations(doc: Doc, rng: random.Random) -> list[tuple[str, bytes]]:
    """:data:`PLAN_CORPUS_SIZE` corrupted copies of the plan ``doc``: (name, bytes)."""
    text = json.dumps(doc, indent=1)
    uavs = ("paper_optimum", "uavs") if "paper_optimum" in doc else ("uavs",)
    required = _required_paths(doc)
    out: list[tuple[str, bytes]] = []

    def add(name: str, data: bytes | str) -> None:
        out.append((f"{len(out):02d}-{name}", data.encode() if isinstance(data, str) else data))

    def mutated(fn: Callable[[Doc], None]) -> str:
        d = copy.deepcopy(doc)
        fn(d)
        return json.dumps(d)

    add("empty", b"")
    add("binary", bytes(rng.randrange(256) for _ in range(4096)))
    add("latin1", text.replace('"uavs"', '"uavs\u00e9"').encode("latin-1", "replace") + b"\xe9\xff")
    add("utf16", text.encode("utf-16"))
    add("deep-nesting", "[" * 3000 + "]" * 3000)
    add("deep-in-field", mutated(lambda d: _set(d, ("origin",), json.loads("[" * 50 + "]" * 50))))
    add("deep-3000", text[:-1] + ', "deep": ' + "[" * 3000 + "]" * 3000 + "}")
    add("not-an-object", json.dumps([doc]))
    add("a-number", "3.5")
    add("nan", text.replace(str(doc["origin"]["alt_m"]), "NaN", 1))
    add("huge-enu", mutated(lambda d: _set(d, (*uavs, 0, "enu_m"), [0.0] * 200_000)))
    add("huge-uavs", mutated(lambda d: _set(d, uavs, _get(d, uavs) * 2000)))
    add("no-uavs", mutated(lambda d: _set(d, uavs, [])))
    add("no-origin", mutated(lambda d: d.pop("origin")))
    add("duplicate-id", mutated(lambda d: _get(d, uavs).append(copy.deepcopy(_get(d, uavs)[0]))))
    add("unknown-key", mutated(lambda d: d.__setitem__("surprise", 1)))
    add("not-committed", mutated(lambda d: d.__setitem__("converged", False)))
    add("infinite-alt", text.replace(str(doc["origin"]["alt_m"]), "Infinity", 1))

    def scale(d: Doc, path: tuple[Any, ...]) -> None:
        v = _get(d, path)
        _set(d, path, [x * 1e300 for x in v] if isinstance(v, list) else v * 1e300)

    for k in range(4):
        add(
            f"scaled-1e300-enu{k}",
            mutated(lambda d, k=k: scale(d, (*uavs, k % len(_get(d, uavs)), "enu_m"))),
        )
    add("scaled-1e300-lat", mutated(lambda d: scale(d, ("origin", "lat_deg"))))
    add("scaled-1e300-sigma", mutated(lambda d: scale(d, (*uavs, 0, "sigma_rad"))))
    while len(out) < 50:  # truncated at random places: never a whole document
        cut = rng.randrange(1, len(text) - 2)
        add(f"truncated-{cut}", text[:cut])
    while len(out) < 68:  # a value every reader needs, of the wrong type
        path = rng.choice(required)
        add(
            "wrong-type-" + ".".join(map(str, path)),
            mutated(lambda d, p=path: _set(d, p, _wrong_type(_get(d, p)))),
        )
    while len(out) < PLAN_CORPUS_SIZE:  # a required key missing
        path = rng.choice(required)
        add(
            "missing-" + ".".join(map(str, path)),
            mutated(lambda d, p=path: _get(d, p[:-1]).pop(p[-1])),
        )
    return out


_VALUE = re.compile(r"^(\s*)([A-Za-z_]+)\s*=\s*(.+)$")


def scenario_mutations(
    name: str, text: str, rng: random.Random, count: int
) -> list[tuple[str, bytes]]:
    """``count`` corrupted copies of a scenario's TOML ``text``: (name, bytes)."""
    lines = text.splitlines()
    values = [i for i, line in enumerate(lines) if _VALUE.match(line)]
    uav_starts = [i for i, line in enumerate(lines) if line.strip() == "[[uavs]]"]
    out: list[tuple[str, bytes]] = []

    def add(kind: str, data: str | bytes) -> None:
        if data == text:  # the mutation did not apply to this scenario
            return
        out.append(
            (f"{name}-{len(out):02d}-{kind}", data.encode() if isinstance(data, str) else data)
        )

    def with_line(i: int, new: str) -> str:
        return "\n".join([*lines[:i], new, *lines[i + 1 :]]) + "\n"

    add("binary", bytes(rng.randrange(256) for _ in range(2048)))
    add("deep-nesting", text + "\ndeep = " + "[" * 3000 + "]" * 3000 + "\n")
    add("huge-array", text.replace("enu_m = [", "enu_m = [" + "0.0, " * 100_000, 1))
    add("missing-uav", "\n".join(lines[: uav_starts[-1]]) + "\n")
    add("no-uavs", "\n".join(lines[: uav_starts[0]]) + "\n")
    add(
        "enu-scaled-1e300",
        re.sub(
            r"enu_m = \[([^\]]+)\]",
            lambda m: (
                "enu_m = ["
                + ", ".join(f"{float(v) * 1e300:g}" for v in m.group(1).split(","))
                + "]"
            ),
            text,
        ),
    )
    add(
        "target-scaled-1e300",
        text.replace("[target]\nenu_m = [", "[target]\nenu_m = [1e300, ", 1).replace(
            "[1e300, ", "[1e300, 0.0, 0.0] #", 1
        ),
    )
    add("rho-1e300", re.sub(r"rho_hi_m = [0-9.e]+", "rho_hi_m = 1e300", text))
    add("nan", re.sub(r"baseline_m = [0-9.e]+", "baseline_m = nan", text))
    add("utf16", text.encode("utf-16"))
    while len(out) < count:
        roll = rng.random()
        if roll < 0.3:
            add("truncated", text[: rng.randrange(1, max(2, uav_starts[0]))] + "\n[[")
        elif roll < 0.8:
            i = rng.choice(values)
            m = _VALUE.match(lines[i])
            assert m is not None
            wrong = "12345" if m.group(3).startswith('"') else '"oops"'
            add(f"wrong-type-{m.group(2)}", with_line(i, f"{m.group(1)}{m.group(2)} = {wrong}"))
        else:
            i = rng.choice(uav_starts)
            add("duplicate-uav", "\n".join([*lines, *lines[i : i + 3]]) + "\n")
    return out


def write_corpus(folder: Path, items: list[tuple[str, bytes]], suffix: str) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, data in items:
        p = folder / f"{name}{suffix}"
        p.write_bytes(data)
        paths.append(p)
    return paths


def make_fifo(folder: Path, name: str) -> Path:
    p = folder / name
    os.mkfifo(p)
    return p

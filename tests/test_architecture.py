"""The import graph keeps the architecture: a pure core; links never imports planner."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# The numeric core: no I/O, clocks, sockets, threads or logging set-up.
CORE = [
    "frames",
    "bearings",
    "gdop",
    "formation",
    "objectives",
    "dsspa",
    "graphs",
    "agreement",
    "reference",
    "pso",
    "mayfly",
]
ALLOWED_TOP = {
    "__future__",
    "numpy",
    "scipy",
    "pymap3d",
    "math",
    "cmath",
    "dataclasses",
    "itertools",
    "functools",
    "typing",
    "collections",
    "enum",
    "abc",
    "hashlib",
    "struct",
    "operator",
    "heapq",
    "bisect",
    "numbers",
    "types",
    "warnings",
    "planner",
    "links",
}
ALLOWED_LINKS = {"links.mesh.linkmodel"}  # a pure function the simulation shares with the mesh


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module in ("planner", "links"):  # from planner import gdop
                names.update(f"{node.module}.{alias.name}" for alias in node.names)
            else:
                names.add(node.module)
    return names


def _existing_core() -> list[Path]:
    found = {p.stem: p for p in (ROOT / "planner" / "core").rglob("*.py")}
    return [found[m] for m in CORE if m in found]


def test_core_modules_exist():
    assert {"frames", "bearings", "gdop", "formation"} <= {p.stem for p in _existing_core()}


@pytest.mark.parametrize("path", _existing_core(), ids=lambda p: p.stem)
def test_core_is_pure(path):
    for name in _imports(path):
        top = name.split(".")[0]
        assert top in ALLOWED_TOP, f"{path.name} imports {name}"
        if top == "planner":
            # planner.scenario holds the validated, frozen configuration (parsing is pure)
            allowed = name.split(".")[-1] in CORE or name in (
                "planner.errors",
                "planner.scenario",
                "planner.core",
            )
            assert allowed, f"{path.name}: {name}"
        if top == "links":
            assert name in ALLOWED_LINKS, f"{path.name} imports {name}"
    source = path.read_text(encoding="utf-8")
    for call in ("open(", "print(", "time.", "random.seed", "np.random.seed"):
        assert call not in source, f"{path.name} uses {call}"


def test_links_never_imports_planner():
    offenders = []
    for path in (ROOT / "links").rglob("*.py"):
        for name in _imports(path):
            if name == "planner" or name.startswith("planner."):
                offenders.append(f"{path.relative_to(ROOT)}: {name}")
    assert not offenders

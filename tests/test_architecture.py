"""The import graph keeps the architecture that the folders show.

- ``planner/core`` (every file in it, found by walking the folder, so a file moved in or
  out is seen) imports only numpy, scipy, pymap3d, the standard library's pure modules,
  other core modules and ``planner.errors``: no I/O, clocks, sockets, threads or
  logging set-up.
- ``planner/config`` and ``planner/scenario.py`` read and validate; they never import the
  runtimes, the applications or the transports.
- ``links`` never imports ``planner``.
- ``planner/commands`` are front ends: nothing else in the project imports them.
- No module of ``planner`` or ``links`` is over 400 lines and no function over 60, but
  a front end's argparse set-up (and the files on ``SIZE_ALLOW_LIST``, each with why).
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PLANNER = ROOT / "planner"
CORE = PLANNER / "core"

CORE_ALLOWED_TOP = {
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
}
CORE_FORBIDDEN_CALLS = ("open(", "print(", "time.", "random.seed", "np.random.seed", "logging.")


def _imports(path: Path) -> set[str]:
    """Every module a file imports, wherever in the file (lazy imports count too)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                module = f"{base}.{module}" if module else base
            if module.split(".")[0] in ("planner", "links"):
                # ``from planner.core import gdop`` imports planner.core.gdop
                names.update(f"{module}.{alias.name}" for alias in node.names)
                names.add(module)
            else:
                names.add(module)
    return names


def _project_modules(names: set[str]) -> set[str]:
    return {n for n in names if n.split(".")[0] in ("planner", "links")}


def _is_module(name: str) -> bool:
    rel = Path(*name.split("."))
    return (ROOT / rel.with_suffix(".py")).exists() or (ROOT / rel / "__init__.py").exists()


def _core_files() -> list[Path]:
    return sorted(CORE.rglob("*.py"))


def test_core_holds_the_numerics():
    stems = {p.stem for p in _core_files()}
    expected = {"frames", "bearings", "gdop", "formation", "objectives", "dsspa", "agreement"}
    assert expected <= stems, sorted(expected - stems)


@pytest.mark.parametrize("path", _core_files(), ids=lambda p: str(p.relative_to(CORE)))
def test_core_is_pure(path):
    for name in _imports(path):
        top = name.split(".")[0]
        if top in ("planner", "links"):
            if not _is_module(name):
                continue  # ``from planner.core.x import Name``: Name is no module
            inside = name == "planner.core" or name.startswith("planner.core.")
            assert inside or name == "planner.errors", f"{path.name} imports {name}"
        else:
            assert top in CORE_ALLOWED_TOP, f"{path.name} imports {name}"
    source = path.read_text(encoding="utf-8")
    for call in CORE_FORBIDDEN_CALLS:
        assert call not in source, f"{path.name} uses {call}"


def _files(*places: str) -> list[Path]:
    out: list[Path] = []
    for place in places:
        p = PLANNER / place
        out.extend(sorted(p.rglob("*.py")) if p.is_dir() else [p])
    return out


@pytest.mark.parametrize(
    "path", _files("config", "scenario.py"), ids=lambda p: str(p.relative_to(PLANNER))
)
def test_configuration_imports_no_runtime(path):
    for name in _project_modules(_imports(path)):
        if not _is_module(name):
            continue
        ok = name.startswith(("planner.core", "planner.config", "planner.errors"))
        ok = ok or name in ("planner", "planner.scenario")
        assert ok, f"{path.relative_to(PLANNER)} imports {name}"


def test_links_never_imports_planner():
    offenders = []
    for path in (ROOT / "links").rglob("*.py"):
        for name in _imports(path):
            if name == "planner" or name.startswith("planner."):
                offenders.append(f"{path.relative_to(ROOT)}: {name}")
    assert not offenders


def test_commands_are_front_ends_only():
    offenders = []
    for path in PLANNER.rglob("*.py"):
        if path.is_relative_to(PLANNER / "commands") or path.name == "cli.py":
            continue
        for name in _imports(path):
            if name.startswith("planner.commands"):
                offenders.append(f"{path.relative_to(ROOT)}: {name}")
    assert not offenders


def test_the_vehicle_link_never_imports_its_mock():
    """``links/mavlink/mock`` is a package of its own: the link it imitates a vehicle
    for does not depend on it."""
    offenders = []
    for path in (ROOT / "links").rglob("*.py"):
        if path.is_relative_to(ROOT / "links" / "mavlink" / "mock"):
            continue
        for name in _imports(path):
            if name.startswith("links.mavlink.mock"):
                offenders.append(f"{path.relative_to(ROOT)}: {name}")
    assert not offenders


# --- sizes -----------------------------------------------------------------------------

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
SIZE_ALLOW_LIST: set[str] = set()  # a file may stand here only with its reason


def _project_files() -> list[Path]:
    return sorted([*PLANNER.rglob("*.py"), *(ROOT / "links").rglob("*.py")])


def _is_argparse_setup(path: Path, func: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    """A front end's parser set-up: in ``planner/commands`` or ``planner/cli.py``, and it
    declares arguments (a list of ``add_argument`` calls is long, not complex)."""
    front = path.is_relative_to(PLANNER / "commands") or path == PLANNER / "cli.py"
    calls = (
        n for n in ast.walk(func) if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
    )
    return front and any(c.func.attr == "add_argument" for c in calls)


def test_no_module_is_over_400_lines():
    over = []
    for path in _project_files():
        rel = path.relative_to(ROOT).as_posix()
        lines = len(path.read_text(encoding="utf-8").splitlines())
        if lines > MAX_MODULE_LINES and rel not in SIZE_ALLOW_LIST:
            over.append(f"{rel}: {lines} lines")
    assert not over, over


def test_no_function_is_over_60_lines_but_argparse_setup():
    over = []
    for path in _project_files():
        rel = path.relative_to(ROOT).as_posix()
        if rel in SIZE_ALLOW_LIST:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            lines = node.end_lineno - node.lineno + 1
            if lines > MAX_FUNCTION_LINES and not _is_argparse_setup(path, node):
                over.append(f"{rel}:{node.lineno} {node.name}: {lines} lines")
    assert not over, over


def test_the_size_allow_list_names_only_files_that_need_it():
    """An allow-listed file that shrank (or moved) leaves the list."""
    for rel in SIZE_ALLOW_LIST:
        path = ROOT / rel
        assert path.exists(), rel
        text = path.read_text(encoding="utf-8")
        long_function = any(
            n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES
            for n in ast.walk(ast.parse(text))
            if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)
        )
        assert len(text.splitlines()) > MAX_MODULE_LINES or long_function, rel

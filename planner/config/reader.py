"""The strict reader: files read safely, documents walked with field paths in every error.

Every problem raises :class:`~planner.errors.ScenarioError` with the dotted path of the
offending field (``uavs[3].sigma_rad``, ``origin.lat_deg``) and the reason in words.
Unknown keys are errors (:meth:`Table.done`).
"""

from __future__ import annotations

import json
import math
import os
import stat
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import ScenarioError

MAX_DOCUMENT_BYTES = 64 * 1024 * 1024
"""Largest configuration, scenario or plan file read (64 MiB)."""


def read_text(path: str | Path, what: str, *, max_bytes: int = MAX_DOCUMENT_BYTES) -> str:
    """The UTF-8 text of a regular file; one clear error for anything else.

    ``what`` names the document in the error ("scenario file", "plan"...). A FIFO, a
    device or a folder is refused before it is opened (reading a FIFO would block).
    """
    p = Path(path)
    try:
        info = os.stat(p)
    except OSError as exc:
        raise ScenarioError(str(p), f"cannot read {what}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(info.st_mode):
        raise ScenarioError(str(p), f"cannot read {what}: not a regular file")
    if info.st_size > max_bytes:
        raise ScenarioError(
            str(p), f"cannot read {what}: {info.st_size} bytes, more than {max_bytes}"
        )
    try:
        with p.open("rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ScenarioError(str(p), f"cannot read {what}: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise ScenarioError(str(p), f"cannot read {what}: more than {max_bytes} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            str(p), f"cannot read {what}: not UTF-8 text (byte {exc.start})"
        ) from None


def parse_toml(text: str, where: str = "<file>") -> dict[str, Any]:
    """Decode TOML text; errors name ``where``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(where, f"not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(where, "not valid TOML: nested too deeply") from None


def parse_json(text: str, where: str = "(file)") -> Any:
    """Decode JSON text; errors name ``where``."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError(where, f"not JSON: {exc}") from None
    except RecursionError:
        raise ScenarioError(where, "not JSON: nested too deeply") from None


def type_name(v: Any) -> str:
    """The TOML/JSON name of a decoded value's type."""
    return {
        bool: "boolean",
        int: "integer",
        float: "float",
        str: "string",
        list: "array",
        dict: "table",
        type(None): "null",
    }.get(type(v), type(v).__name__)


def convert(v: Any, kind: str, path: str, **kw: Any) -> Any:
    """Check and convert one decoded value.

    Kinds: ``float`` (finite; options ``positive``, ``nonneg``, ``min``, ``max``), ``int``
    (``min``, ``max``), ``str`` (``choices``), ``bool``, ``vec3`` (3 finite numbers,
    as an array), ``ints`` (a tuple of integers), ``strs`` (a tuple of strings).
    """
    if kind == "float":
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ScenarioError(path, f"must be a number, got {type_name(v)}")
        f = float(v)
        if not math.isfinite(f):
            raise ScenarioError(path, f"must be a finite number, got {v}")
        if kw.get("positive") and f <= 0.0:
            raise ScenarioError(path, f"must be > 0, got {f}")
        if kw.get("nonneg") and f < 0.0:
            raise ScenarioError(path, f"must be ≥ 0, got {f}")
        if "min" in kw and f < kw["min"]:
            raise ScenarioError(path, f"must be ≥ {kw['min']}, got {f}")
        if "max" in kw and f > kw["max"]:
            raise ScenarioError(path, f"must be ≤ {kw['max']}, got {f}")
        return f
    if kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(path, f"must be an integer, got {type_name(v)}")
        if "min" in kw and v < kw["min"]:
            raise ScenarioError(path, f"must be ≥ {kw['min']}, got {v}")
        if "max" in kw and v > kw["max"]:
            raise ScenarioError(path, f"must be ≤ {kw['max']}, got {v}")
        return v
    if kind == "str":
        if not isinstance(v, str):
            raise ScenarioError(path, f"must be a string, got {type_name(v)}")
        choices = kw.get("choices")
        if choices and v not in choices:
            raise ScenarioError(path, f"must be one of {', '.join(choices)}, got {v!r}")
        return v
    if kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(path, f"must be a boolean, got {type_name(v)}")
        return v
    if kind == "vec3":
        if not isinstance(v, list) or len(v) != 3:
            raise ScenarioError(path, "must be an array of 3 numbers")
        return np.array([convert(e, "float", f"{path}[{i}]") for i, e in enumerate(v)])
    if kind == "ints":
        if not isinstance(v, list):
            raise ScenarioError(path, f"must be an array of integers, got {type_name(v)}")
        return tuple(convert(e, "int", f"{path}[{i}]") for i, e in enumerate(v))
    if kind == "strs":
        if not isinstance(v, list):
            raise ScenarioError(path, f"must be an array of strings, got {type_name(v)}")
        return tuple(convert(e, "str", f"{path}[{i}]") for i, e in enumerate(v))
    raise AssertionError(kind)


class Table:
    """Reads one table (TOML table, JSON object), remembering which keys were consumed.

    ``path`` is the table's own dotted path ("" for the document's root).
    """

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, dict):
            raise ScenarioError(path or "<document>", f"must be a table, got {type_name(data)}")
        self.data = data
        self.path = path
        self.used: set[str] = set()

    def sub(self, key: str) -> str:
        """The dotted path of ``key`` in this table."""
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ...) -> Any:
        """The value of ``key`` as decoded (marked as read); ``default`` when absent."""
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise ScenarioError(self.sub(key), "is required but missing")
            return default
        return self.data[key]

    def get(self, key: str, kind: str, default: Any = ..., **kw: Any) -> Any:
        """The value of ``key`` checked as ``kind`` (:func:`convert`); ``default`` when
        absent (required when no default is given)."""
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise ScenarioError(self.sub(key), "is required but missing")
            return default
        return convert(self.data[key], kind, self.sub(key), **kw)

    def table(self, key: str, required: bool = True) -> Table | None:
        self.used.add(key)
        if key not in self.data:
            if required:
                raise ScenarioError(self.sub(key), "is required but missing")
            return None
        return Table(self.data[key], self.sub(key))

    def tables(self, key: str, required: bool = True) -> list[Table]:
        self.used.add(key)
        if key not in self.data:
            if required:
                raise ScenarioError(self.sub(key), "is required but missing")
            return []
        items = self.data[key]
        if not isinstance(items, list):
            raise ScenarioError(
                self.sub(key), f"must be an array of tables, got {type_name(items)}"
            )
        return [Table(item, f"{self.sub(key)}[{i}]") for i, item in enumerate(items)]

    def done(self) -> None:
        """Raise for the first key that was never read (an unknown key)."""
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise ScenarioError(self.sub(unknown[0]), "unknown key")

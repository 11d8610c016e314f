"""The body of a message: a JSON skeleton plus a binary block of float64 arrays.

Any body the planner sends is a JSON-like tree (objects, lists, strings, numbers,
booleans, null). On the wire every non-empty list of floats (or a numpy float array) is
taken out of the tree into one little-endian float64 block and replaced by a reference
``{"$f": [offset, count]}`` (offset and count in numbers); everything else stays JSON. A
new float array in a body therefore travels in binary without any change here, exactly
(IEEE doubles, no decimal round trip) and in 8 bytes a number instead of about 20.

Layout::

    u32 (big-endian) skeleton length S | S bytes of compact ASCII JSON | 8·k bytes block

Decoding cannot recurse or blow up: the skeleton is parsed by the standard library's C
parser (its own recursion guard is caught), then walked with an explicit stack that
refuses nesting deeper than :data:`MAX_DEPTH` and more than :data:`MAX_NODES` values;
the block is checked for non-finite values in one numpy call. Keys starting with ``$``
are reserved for references. Errors are :class:`~links.mesh.errors.WireError` with
reason ``garbage`` (shape) or ``bad_value`` (non-finite numbers).
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Mapping
from typing import Any

import numpy as np

from links.mesh.errors import Reason, WireError

MAX_DEPTH = 16
"""Deepest nesting of objects and lists a body may have."""
MAX_NODES = 100_000
"""Most values (leaves and containers) a body's skeleton may hold."""
REF = "$f"

_LEN = struct.Struct(">I")
_F64 = np.dtype("<f8")


class _NonFiniteError(Exception):
    pass


def _reject_constant(name: str) -> Any:
    raise _NonFiniteError(name)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out = dict(pairs)
    if len(out) != len(pairs):
        raise WireError(Reason.GARBAGE, "duplicate key in a body object")
    return out


_FLOAT_TYPES = frozenset({float, np.float64, np.float32, np.float16})
"""Element types of a float list recognised without ``isinstance`` (the common case)."""


def _is_float_array(value: Any) -> bool:
    if isinstance(value, np.ndarray):
        return value.ndim == 1 and value.size > 0 and value.dtype.kind == "f"
    if not isinstance(value, list | tuple) or not value:
        return False
    if type(value[0]) in _FLOAT_TYPES and _FLOAT_TYPES.issuperset(map(type, value)):
        return True
    return all(isinstance(v, float | np.floating) for v in value)


def encode_body(body: Mapping[str, Any]) -> bytes:
    """The wire form of ``body``.

    Raises:
        WireError: ``bad_value`` for a non-finite number or a value JSON cannot hold,
            ``garbage`` for a reserved key or nesting deeper than :data:`MAX_DEPTH`.
    """
    return encode_and_decode(body)[0]


def encode_and_decode(body: Mapping[str, Any]) -> tuple[bytes, dict[str, Any]]:
    """The wire form of ``body`` and what :func:`decode_body` makes of it (plain dicts,
    lists, floats), built in the same pass instead of decoding the bytes again.

    Raises:
        WireError: as :func:`encode_body`.
    """
    arrays: list[np.ndarray] = []
    offset = nodes = 0

    def count(container: Any, depth: int) -> None:  # the receiver's limits (_resolve)
        nonlocal nodes
        nodes += len(container)
        if depth >= MAX_DEPTH or nodes > MAX_NODES:
            raise WireError(Reason.GARBAGE, f"body deeper than {MAX_DEPTH} or too large")

    def take(value: Any) -> tuple[dict[str, list[int]], list[float]]:
        nonlocal offset
        arr = np.asarray(value, dtype=_F64)
        if not np.isfinite(arr).all():
            raise WireError(Reason.BAD_VALUE, "non-finite number in a float array")
        arrays.append(arr)
        ref = {REF: [offset, int(arr.size)]}
        offset += int(arr.size)
        return ref, arr.tolist()

    def convert(value: Any, depth: int) -> tuple[Any, Any]:
        """(the skeleton's value, the receiver's value)."""
        if depth > MAX_DEPTH:
            raise WireError(Reason.GARBAGE, f"body nested deeper than {MAX_DEPTH}")
        if _is_float_array(value):
            return take(value)
        if isinstance(value, Mapping):
            count(value, depth)
            skel, plain = {}, {}
            for k, v in value.items():
                if not isinstance(k, str) or k.startswith("$"):
                    raise WireError(Reason.GARBAGE, f"body key {k!r} is not allowed")
                skel[k], plain[str(k)] = convert(v, depth + 1)
            return skel, plain
        if isinstance(value, list | tuple):
            count(value, depth)
            pairs = [convert(v, depth + 1) for v in value]
            return [a for a, _ in pairs], [b for _, b in pairs]
        if isinstance(value, np.integer):
            return int(value), int(value)
        if isinstance(value, np.floating):
            return float(value), float(value)
        return value, _scalar(value)

    skeleton, plain = convert(dict(body), 0)
    try:
        text = json.dumps(skeleton, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    except (ValueError, TypeError) as exc:
        raise WireError(Reason.BAD_VALUE, f"body cannot be encoded: {exc}") from None
    raw = text.encode("ascii")
    block = np.concatenate(arrays).astype(_F64).tobytes() if arrays else b""
    return _LEN.pack(len(raw)) + raw + block, plain


def _scalar(value: Any) -> Any:
    """A JSON scalar as the receiver's parser returns it (subclasses lose their type)."""
    if value is None or type(value) in (bool, int, float, str):
        return value
    if isinstance(value, bool):
        return bool(value)
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value)
    if isinstance(value, str):
        return str(value)
    return value  # JSON cannot hold it: json.dumps of the skeleton raises


def decode_body(data: bytes | memoryview) -> dict[str, Any]:
    """The body of ``data`` (see the module docstring); plain dicts, lists and floats.

    Raises:
        WireError: ``garbage`` or ``bad_value``.
    """
    data = memoryview(data)
    if len(data) < _LEN.size:
        raise WireError(Reason.GARBAGE, "body shorter than its length field")
    (n,) = _LEN.unpack_from(data)
    if n > len(data) - _LEN.size:
        raise WireError(Reason.GARBAGE, "skeleton length beyond the body")
    block_bytes = data[_LEN.size + n :]
    if len(block_bytes) % 8:
        raise WireError(Reason.GARBAGE, "float block not a whole number of doubles")
    block = np.frombuffer(block_bytes, dtype=_F64)
    if not np.isfinite(block).all():
        raise WireError(Reason.BAD_VALUE, "non-finite number in a float array")
    try:
        doc = json.loads(
            bytes(data[_LEN.size : _LEN.size + n]).decode("ascii"),
            parse_constant=_reject_constant,
            object_pairs_hook=_no_duplicates,
        )
    except _NonFiniteError as exc:
        raise WireError(Reason.BAD_VALUE, f"non-finite literal {exc}") from None
    except (ValueError, RecursionError) as exc:
        raise WireError(Reason.GARBAGE, f"skeleton is not JSON: {type(exc).__name__}") from None
    if not isinstance(doc, dict):
        raise WireError(Reason.GARBAGE, "body is not an object")
    return _resolve(doc, block)


def _ref(value: dict[str, Any], block: np.ndarray) -> list[float] | None:
    """The floats a reference names, None if ``value`` is no reference."""
    if REF not in value:
        return None
    ref = value[REF]
    if (
        len(value) != 1
        or not isinstance(ref, list)
        or len(ref) != 2
        or not all(type(v) is int for v in ref)
    ):
        raise WireError(Reason.GARBAGE, "bad float-array reference")
    start, count = ref
    if start < 0 or count < 1 or start + count > block.size:
        raise WireError(Reason.GARBAGE, "float-array reference outside the block")
    return block[start : start + count].tolist()


def _resolve(doc: dict[str, Any], block: np.ndarray) -> dict[str, Any]:
    """Replace references in place, with an explicit stack; check depth, size, keys."""
    stack: list[tuple[Any, int]] = [(doc, 0)]
    nodes = 0
    while stack:
        container, depth = stack.pop()
        nodes += len(container)
        if depth >= MAX_DEPTH or nodes > MAX_NODES:
            raise WireError(Reason.GARBAGE, f"body deeper than {MAX_DEPTH} or too large")
        items = container.items() if isinstance(container, dict) else enumerate(container)
        for k, v in list(items):
            if isinstance(k, str) and k.startswith("$"):
                raise WireError(Reason.GARBAGE, f"reserved key {k!r} in a body")
            if isinstance(v, float) and not math.isfinite(v):
                raise WireError(Reason.BAD_VALUE, "non-finite number in the body")
            if isinstance(v, dict):
                floats = _ref(v, block)
                if floats is not None:
                    container[k] = floats
                    continue
            if isinstance(v, dict | list):
                stack.append((v, depth + 1))
    return doc

"""Mission items as values, and their comparison by meaning.

:class:`MissionItem` mirrors ``MISSION_ITEM_INT``: ``x``/``y`` are latitude/longitude in
degrees × 1e7 (int), ``z`` the altitude in metres in the item's ``frame``.

Autopilots do not hand back exactly what they were sent: ArduPilot returns an item sent
in ``MAV_FRAME_GLOBAL_RELATIVE_ALT_INT`` as ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` (same
meaning, the non-INT number), stores altitudes in centimetres and parameters as float32.
:func:`same_meaning` and :func:`compare_missions` compare what an item *means*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from links.mavlink.codec import dialect, enum_name

_M = dialect

# INT frame -> the non-INT frame of the same meaning (x/y in degrees rather than 1e7).
INT_TO_PLAIN_FRAME: dict[int, int] = {
    _M.MAV_FRAME_GLOBAL_INT: _M.MAV_FRAME_GLOBAL,
    _M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: _M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    _M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: _M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
PLAIN_TO_INT_FRAME: dict[int, int] = {v: k for k, v in INT_TO_PLAIN_FRAME.items()}

DEG_E7 = 1e7
"""Scale of ``x``/``y``: degrees × 1e7."""


def canonical_frame(frame: int) -> int:
    """The non-INT frame number meaning the same as ``frame``."""
    return INT_TO_PLAIN_FRAME.get(int(frame), int(frame))


def deg_to_e7(deg: float) -> int:
    """Degrees → int32 degrees × 1e7, rounded to nearest (quantum ≈ 1.1 cm of latitude)."""
    if not math.isfinite(deg):
        raise ValueError(f"non-finite angle {deg!r}")
    return round(deg * DEG_E7)


def e7_to_deg(value: int) -> float:
    """int degrees × 1e7 → degrees."""
    return value / DEG_E7


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item, as in ``MISSION_ITEM_INT``.

    Attributes:
        seq: index in the mission, from 0.
        frame: ``MAV_FRAME`` value.
        command: ``MAV_CMD`` value.
        current: 1 for the current item, else 0.
        autocontinue: 1 to continue to the next item when done.
        param1..param4: command parameters (meaning per ``MAV_CMD``).
        x: latitude, degrees × 1e7 (or a local x for local frames).
        y: longitude, degrees × 1e7.
        z: altitude in metres in ``frame``.
        mission_type: ``MAV_MISSION_TYPE`` value.
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = _M.MAV_MISSION_TYPE_MISSION

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees (``x`` / 1e7)."""
        return e7_to_deg(self.x)

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees (``y`` / 1e7)."""
        return e7_to_deg(self.y)

    def with_seq(self, seq: int) -> MissionItem:
        """A copy numbered ``seq``."""
        return replace(self, seq=seq)

    def describe(self) -> str:
        """One line for humans: command, frame, position."""
        return (
            f"#{self.seq} {enum_name('MAV_CMD', self.command)} "
            f"{enum_name('MAV_FRAME', self.frame)} "
            f"lat={self.lat_deg:.7f} lon={self.lon_deg:.7f} z={self.z:.2f}"
        )

    def fields(self) -> dict[str, Any]:
        """The fields by name (the names of ``MISSION_ITEM_INT`` and of MAVSDK's items)."""
        return {name: getattr(self, name) for name in _FIELD_TYPES}

    @classmethod
    def from_fields(cls, obj: Any, **override: Any) -> MissionItem:
        """From any object with the fields' names as attributes (a decoded message, a
        MAVSDK item), each converted to the field's type; ``override`` replaces some."""
        values = {n: t(getattr(obj, n)) for n, t in _FIELD_TYPES.items() if n not in override}
        return cls(**values, **override)

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        """From a decoded ``MISSION_ITEM_INT`` or (legacy) ``MISSION_ITEM`` message.

        A legacy item carries degrees as float32 in ``x``/``y``; they are scaled to 1e7.
        """
        kind = msg.get_type()
        if kind == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        elif kind == "MISSION_ITEM":
            x, y = deg_to_e7(msg.x), deg_to_e7(msg.y)
        else:
            raise TypeError(f"not a mission item message: {kind}")
        mission_type = int(getattr(msg, "mission_type", _M.MAV_MISSION_TYPE_MISSION))
        return cls.from_fields(msg, x=x, y=y, mission_type=mission_type)

    def _encode(self, encode: Any, frame: int, x: float, y: float, target: tuple[int, int]) -> Any:
        return encode(
            *target,
            self.seq,
            frame,
            self.command,
            self.current,
            self.autocontinue,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            x,
            y,
            self.z,
            self.mission_type,
        )

    def to_message(self, mav: Any, target_system: int, target_component: int) -> Any:
        """A ``MISSION_ITEM_INT`` message object built with the codec ``mav``."""
        target = (target_system, target_component)
        return self._encode(mav.mission_item_int_encode, self.frame, self.x, self.y, target)

    def to_legacy_message(self, mav: Any, target_system: int, target_component: int) -> Any:
        """A (deprecated) ``MISSION_ITEM`` message: degrees in float32, INT frame mapped."""
        return self._encode(
            mav.mission_item_encode,
            canonical_frame(self.frame),
            self.lat_deg,
            self.lon_deg,
            (target_system, target_component),
        )


_FIELD_TYPES: dict[str, type] = {
    "seq": int,
    "frame": int,
    "command": int,
    "current": int,
    "autocontinue": int,
    "param1": float,
    "param2": float,
    "param3": float,
    "param4": float,
    "x": int,
    "y": int,
    "z": float,
    "mission_type": int,
}
"""The fields of :class:`MissionItem` and their types."""


@dataclass(frozen=True, slots=True)
class Tolerance:
    """How far a read-back item may be from the uploaded one and still mean the same.

    Attributes:
        xy_e7: latitude/longitude, in 1e-7 degree units (1 ≈ 1.1 cm).
        z_m: altitude, metres (ArduPilot stores centimetres).
        param_rel: relative tolerance on parameters (float32 storage).
        param_abs: absolute tolerance on parameters.
    """

    xy_e7: int = 1
    z_m: float = 0.011
    param_rel: float = 1e-6
    param_abs: float = 1e-4


DEFAULT_TOLERANCE = Tolerance()
"""The tolerance used when none is given."""


def _close(a: float, b: float, rel: float, abs_: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


def differences(sent: MissionItem, got: MissionItem, tol: Tolerance = Tolerance()) -> list[str]:
    """What differs in meaning between two items (empty list: the same).

    Frames are compared through :func:`canonical_frame`; ``current`` is ignored (an
    autopilot sets it itself); ``x``/``y``/``z``/params within ``tol``.
    """
    out: list[str] = []
    label = f"item {sent.seq}"
    if sent.seq != got.seq:
        out.append(f"{label}: seq {sent.seq} != {got.seq}")
    if sent.command != got.command:
        out.append(
            f"{label}: command {enum_name('MAV_CMD', sent.command)} != "
            f"{enum_name('MAV_CMD', got.command)}"
        )
    if canonical_frame(sent.frame) != canonical_frame(got.frame):
        out.append(
            f"{label}: frame {enum_name('MAV_FRAME', sent.frame)} != "
            f"{enum_name('MAV_FRAME', got.frame)}"
        )
    if bool(sent.autocontinue) != bool(got.autocontinue):
        out.append(f"{label}: autocontinue {sent.autocontinue} != {got.autocontinue}")
    if sent.mission_type != got.mission_type:
        out.append(f"{label}: mission_type {sent.mission_type} != {got.mission_type}")
    for name in ("x", "y"):
        a, b = getattr(sent, name), getattr(got, name)
        if abs(a - b) > tol.xy_e7:
            out.append(f"{label}: {name} {a} != {b} (1e-7 deg)")
    if not _close(sent.z, got.z, 0.0, tol.z_m):
        out.append(f"{label}: z {sent.z:.3f} != {got.z:.3f} m")
    for name in ("param1", "param2", "param3", "param4"):
        a, b = getattr(sent, name), getattr(got, name)
        if not _close(a, b, tol.param_rel, tol.param_abs):
            out.append(f"{label}: {name} {a!r} != {b!r}")
    return out


def same_meaning(sent: MissionItem, got: MissionItem, tol: Tolerance = Tolerance()) -> bool:
    """True when ``got`` means what ``sent`` meant (see :func:`differences`)."""
    return not differences(sent, got, tol)


def compare_missions(
    sent: list[MissionItem] | tuple[MissionItem, ...],
    got: list[MissionItem] | tuple[MissionItem, ...],
    tol: Tolerance = Tolerance(),
) -> list[str]:
    """Differences between two missions, item by item (empty list: they match)."""
    out: list[str] = []
    if len(sent) != len(got):
        out.append(f"item count {len(sent)} != {len(got)}")
    for a, b in zip(sent, got, strict=False):
        out.extend(differences(a, b, tol))
    return out

"""Bearings in: the key and message a direction-finding receiver's driver publishes on
the node's own Zenoh session, and a small publisher for such drivers.

Key (one per UAV; outside the mission mesh's ``parallax/<mission>/**`` so that the
mesh's authenticated traffic and the sensor's never mix)::

    parallax-sensor/<mission>/bearing/<uav>

Message: one UTF-8 JSON object (at most :data:`MAX_BEARING_BYTES` bytes)::

    {"t_s": 1765781234.25,            # time of the measurement, the formation's clock (s)
     "azimuth_rad": 0.7853,           # local ENU: from East toward North, (-pi, pi]
     "elevation_rad": -0.31,          # above the local horizontal, [-pi/2, pi/2]
     "sigma_az_rad": 0.01,            # standard deviations, (0, 1]
     "sigma_el_rad": 0.01,
     "position": {"lat_deg": 47.39, "lon_deg": 8.54, "alt_amsl_m": 790.0}}
                                      # the UAV's (antenna's) WGS-84 position at t_s

Unknown keys, missing keys, wrong types, non-finite or out-of-range numbers are refused
by :func:`decode_bearing` with :class:`BearingError` naming the field.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

from links.mesh.keys import validate_mission, validate_node_id

ROOT = "parallax-sensor"
MAX_BEARING_BYTES = 1024
FIELDS = frozenset(
    {"t_s", "azimuth_rad", "elevation_rad", "sigma_az_rad", "sigma_el_rad", "position"}
)
POSITION_FIELDS = frozenset({"lat_deg", "lon_deg", "alt_amsl_m"})


class BearingError(ValueError):
    """A bearing message that does not follow the schema (``field``: which part)."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field


def bearing_key(mission: str, uav: int) -> str:
    """The key UAV ``uav``'s sensor publishes on."""
    return f"{ROOT}/{validate_mission(mission)}/bearing/{validate_node_id(uav, 'uav')}"


@dataclass(frozen=True)
class BearingReading:
    """One bearing as a driver reports it (see the module docstring for the units)."""

    t_s: float
    azimuth_rad: float
    elevation_rad: float
    sigma_az_rad: float
    sigma_el_rad: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float

    def to_json(self) -> dict[str, Any]:
        return {
            "t_s": self.t_s,
            "azimuth_rad": self.azimuth_rad,
            "elevation_rad": self.elevation_rad,
            "sigma_az_rad": self.sigma_az_rad,
            "sigma_el_rad": self.sigma_el_rad,
            "position": {
                "lat_deg": self.lat_deg,
                "lon_deg": self.lon_deg,
                "alt_amsl_m": self.alt_amsl_m,
            },
        }


def encode_bearing(reading: BearingReading) -> bytes:
    """The message bytes of a reading (checked: it decodes back to itself)."""
    payload = json.dumps(reading.to_json(), separators=(",", ":"), allow_nan=False).encode()
    decode_bearing(payload)
    return payload


def _number(obj: dict[str, Any], key: str, path: str, lo: float, hi: float) -> float:
    v = obj[key]
    if type(v) not in (int, float) or not math.isfinite(v):
        raise BearingError(path, f"must be a finite number, got {v!r}"[:120])
    if not lo <= v <= hi:
        raise BearingError(path, f"must be in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


def _keys(obj: Any, want: frozenset[str], path: str) -> dict[str, Any]:
    if not isinstance(obj, dict):
        raise BearingError(path, "must be a JSON object")
    missing, unknown = sorted(want - set(obj)), sorted(set(obj) - want)
    if missing:
        raise BearingError(
            f"{path}.{missing[0]}" if path != "bearing" else missing[0], "is required but missing"
        )
    if unknown:
        raise BearingError(
            f"{path}.{unknown[0]}" if path != "bearing" else unknown[0], "unknown key"
        )
    return obj


def decode_bearing(payload: bytes) -> BearingReading:
    """Validate a bearing message.

    Raises:
        BearingError: the message does not follow the schema.
    """
    if len(payload) > MAX_BEARING_BYTES:
        raise BearingError("bearing", f"is {len(payload)} bytes, at most {MAX_BEARING_BYTES}")
    try:
        obj = json.loads(payload.decode("utf-8"), parse_constant=_no_constant)
    except (UnicodeDecodeError, ValueError) as exc:
        raise BearingError("bearing", f"is not JSON: {exc}"[:160]) from None
    obj = _keys(obj, FIELDS, "bearing")
    pos = _keys(obj["position"], POSITION_FIELDS, "position")
    return BearingReading(
        t_s=_number(obj, "t_s", "t_s", 0.0, 1e11),
        azimuth_rad=_number(obj, "azimuth_rad", "azimuth_rad", -math.pi, math.pi),
        elevation_rad=_number(obj, "elevation_rad", "elevation_rad", -math.pi / 2, math.pi / 2),
        sigma_az_rad=_number(obj, "sigma_az_rad", "sigma_az_rad", 1e-9, 1.0),
        sigma_el_rad=_number(obj, "sigma_el_rad", "sigma_el_rad", 1e-9, 1.0),
        lat_deg=_number(pos, "lat_deg", "position.lat_deg", -90.0, 90.0),
        lon_deg=_number(pos, "lon_deg", "position.lon_deg", -180.0, 180.0),
        alt_amsl_m=_number(pos, "alt_amsl_m", "position.alt_amsl_m", -1e4, 1e5),
    )


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number")


class BearingPublisher:
    """What a DF receiver's driver uses: a Zenoh session that publishes one UAV's bearings.

    Args:
        mission: the mission id (the scenario's ``[mission].name``).
        uav: the UAV id.
        connect: the node's Zenoh endpoints (e.g. ``["tcp/127.0.0.1:7447"]``).
        allow_non_loopback: accept endpoints outside loopback (the field).
    """

    def __init__(
        self, mission: str, uav: int, connect: list[str], *, allow_non_loopback: bool = False
    ) -> None:
        import zenoh

        from links.mesh.zenoh_bus import zenoh_config

        self.key = bearing_key(mission, uav)
        conf = zenoh_config(
            listen=(), connect=connect, gossip=False, allow_non_loopback=allow_non_loopback
        )
        self._session = zenoh.open(conf)
        self._publisher = self._session.declare_publisher(self.key)
        self.sent = 0

    def publish(self, reading: BearingReading) -> None:
        self._publisher.put(encode_bearing(reading))
        self.sent += 1

    def close(self) -> None:
        self._publisher.undeclare()
        self._session.close()

    def __enter__(self) -> BearingPublisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

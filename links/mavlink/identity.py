"""Who the link says it is: system id, component id and heartbeat type.

A companion computer speaks with its vehicle's system id, component 191
(``MAV_COMP_ID_ONBOARD_COMPUTER``) and an ``MAV_TYPE_ONBOARD_CONTROLLER`` heartbeat
(:data:`COMPANION`, the default): it does not collide with a ground station (255/190)
and its heartbeat cannot stand in for a lost GCS link in the autopilot's GCS failsafe,
which counts heartbeats from the GCS's system id (``MAV_GCS_SYSID``, 255) only.
:meth:`Identity.ground_station` is the old behaviour, for a bench tool beside no GCS.
"""

from __future__ import annotations

from dataclasses import dataclass

from links.mavlink.codec import dialect

_M = dialect

PROVISIONAL_SYSTEM_ID = 1
"""Our system id before the vehicle's is known (only sent on links where we speak first)."""


@dataclass(frozen=True, slots=True)
class Identity:
    """Our own ids on the link.

    Attributes:
        system_id: our system id (1..255); None takes the vehicle's once its heartbeat
            is heard.
        component_id: our component id (1..255).
        mav_type: the ``MAV_TYPE`` of our heartbeat.
    """

    system_id: int | None = None
    component_id: int = _M.MAV_COMP_ID_ONBOARD_COMPUTER
    mav_type: int = _M.MAV_TYPE_ONBOARD_CONTROLLER

    def __post_init__(self) -> None:
        if self.system_id is not None and not 1 <= self.system_id <= 255:
            raise ValueError(f"source system id must be 1..255, got {self.system_id}")
        if not 1 <= self.component_id <= 255:
            raise ValueError(f"source component id must be 1..255, got {self.component_id}")

    @classmethod
    def ground_station(cls) -> Identity:
        """System 255, ``MAV_COMP_ID_MISSIONPLANNER`` (190), ``MAV_TYPE_GCS``."""
        return cls(255, _M.MAV_COMP_ID_MISSIONPLANNER, _M.MAV_TYPE_GCS)

    def system_for(self, vehicle_system_id: int | None) -> int:
        """Our system id on a link to ``vehicle_system_id`` (None: not known yet)."""
        if self.system_id is not None:
            return self.system_id
        return vehicle_system_id or PROVISIONAL_SYSTEM_ID


COMPANION = Identity()
"""The default: the vehicle's system id, component 191, onboard-controller heartbeat."""

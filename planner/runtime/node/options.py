"""What a node is told besides the scenario: ``parallax node``'s options as one value."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from planner.assemble import Overrides


@dataclass(frozen=True)
class NodeOptions:
    """Everything a node needs besides the scenario file's content.

    Attributes:
        node_id: this UAV's id.
        listen: Zenoh endpoints to listen on (loopback by default).
        connect: Zenoh endpoints of other members to connect to.
        vehicle: MAVLink URL of the autopilot, or None (simulation: no upload).
        backend: ``pymavlink`` or ``mavsdk``.
        altitude_frame: ``relative`` (to home), ``amsl``, or ``auto`` (AMSL for PX4,
            which resets home when it arms; relative otherwise).
        position_source: ``scenario`` (plan from the scenario's positions, as
            ``parallax plan`` does) or ``vehicle`` (from the vehicle's reported position).
        key: pre-shared mission key, or None.
        identity: this member's Ed25519 private key seed (32 bytes), or None.
        roster: every member's Ed25519 public key, or None (then messages are not signed
            per member: anyone with the mission key can sign as any member).
        state_dir: where the committed plan is stored.
        objective, link_loss, seed: overrides of the scenario (as ``parallax plan``'s).
        join_timeout_s: how long to wait for the other members at start.
        round_timeout_s: how long to wait for a round's expected messages.
        peer_timeout_s: silence after which a member without liveliness is lost.
        round_period_s: least wall time of a round (pacing, e.g. to spare the radio);
            0 runs rounds as fast as the messages arrive. It never changes the plan.
        status_period_s: period of the status messages.
        max_rounds: round limit per epoch (default: the scenario's).
        zenoh_config_file: a JSON5 Zenoh configuration for the field (endpoints unchecked).
        allow_non_loopback: accept non-loopback endpoints (and a vehicle URL that listens
            on every interface).
        ready_timeout_s: how long to wait for the vehicle's 3D fix, healthy estimator
            and home (a cold start), seconds.
        source_system, source_component: our MAVLink ids (None: the vehicle's system id,
            component 191, as a companion computer).
        heading: the yaw at the slot: ``hold``, ``target`` or degrees from true north.
        boresight_deg: the bearing sensor's boresight, degrees clockwise from the nose.
        log_format: ``auto``, ``text``, ``journal`` or ``json`` (see ``node/logs.py``).
        start_missions: start each uploaded mission (MAV_CMD_MISSION_START): the closed
            loop's demo with mock vehicles; off by default (a pilot starts missions).
    """

    node_id: int
    listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    connect: tuple[str, ...] = ()
    vehicle: str | None = None
    backend: str = "pymavlink"
    altitude_frame: str = "auto"
    position_source: str = "scenario"
    key: bytes | None = field(default=None, repr=False)
    identity: bytes | None = field(default=None, repr=False)
    roster: dict[int, bytes] | None = field(default=None, repr=False)
    state_dir: Path = Path("parallax-state")
    objective: str | None = None
    link_loss: float | None = None
    seed: int | None = None
    join_timeout_s: float = 30.0
    round_timeout_s: float = 2.0
    peer_timeout_s: float = 3.0
    round_period_s: float = 0.0
    status_period_s: float = 0.25
    max_rounds: int | None = None
    zenoh_config_file: Path | None = None
    allow_non_loopback: bool = False
    ready_timeout_s: float = 120.0
    source_system: int | None = None
    source_component: int | None = None
    heading: str = "hold"
    boresight_deg: float = 0.0
    log_format: str = "auto"
    start_missions: bool = False

    @property
    def overrides(self) -> Overrides:
        """The scenario overrides, as ``parallax plan`` takes them."""
        return Overrides(
            objective=self.objective,
            link_loss=self.link_loss,
            seed=self.seed,
            max_rounds=self.max_rounds,
        )

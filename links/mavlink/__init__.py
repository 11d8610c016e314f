"""MAVLink vehicle links and the mock vehicle.

Modules, one concern each:

- ``codec`` — the MAVLink 2 dialect (enums) and a codec with no file attached.
- ``errors`` — the exception tree rooted at ``MavlinkError``.
- ``items`` — ``MissionItem`` and comparison by meaning.
- ``urls`` — connection URLs (pymavlink and MAVSDK spellings).
- ``protocol`` — the mission protocol (upload, download) as I/O-free state machines.
- ``autopilots`` — ArduPilot's home item 0 and PX4's absence of it.
- ``link`` — the ``VehicleLink`` interface, positions, ``upload_and_verify``.
- ``vehicle`` — the pymavlink backend.
- ``backends`` — choosing a backend per vehicle (``open_vehicle``).
- ``mavsdk_backend`` — the MAVSDK-Python 4 backend (``mission_raw``).
- ``mock`` — the mock vehicle (its own package): behaviour and faults with no I/O, on a
  socket, or in memory.
"""

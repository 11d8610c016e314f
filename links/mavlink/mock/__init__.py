"""The mock vehicle: an imitation of ArduPilot and PX4 speaking real MAVLink 2.

Modules, one concern each (none imported by the rest of :mod:`links.mavlink`):

- ``config`` — ``MockConfig``, the ``Persona`` (ArduPilot, PX4) and the ``Faults``.
- ``missions`` — the mission protocol, vehicle side, with the injected faults.
- ``commands`` — ``COMMAND_LONG``: stream rates, message requests, arming, modes.
- ``telemetry`` — the messages it sends about itself and their stream rates.
- ``flight`` — its motion towards the current item (pymap3d geodesy).
- ``autopilot`` — ``MockAutopilot``, which composes them: messages and time in,
  messages out, no I/O.
- ``endpoint`` — ``MockVehicle``, the autopilot on a UDP or TCP socket.
- ``memory`` — ``MemoryVehicle``, the pymavlink backend joined to an autopilot in
  memory, with an injected clock.
"""

"""parallax planner: the numeric core (frames, bearings, GDOP, formation, DSSPA) and the
onboard services that compose it with the transports in :mod:`links`.

Core modules (numpy, scipy, pymap3d and the standard library only; no I/O, clocks or
sockets): ``frames``, ``bearings``, ``gdop``, ``formation``, ``scenario`` (parsing of an
already-read TOML text is pure; reading the file is done by the caller).
"""

__version__ = "0.1.0"

"""parallax: distributed formation planning for bearing-only UAVs.

The package's folders are its architecture (docs/architecture.md):

- :mod:`planner.core` — the numeric core: frames, bearings, GDOP, formation, objectives,
  DSSPA, agreement, graphs, the baselines; pure (no I/O, clocks, sockets or logging);
- :mod:`planner.config` and :mod:`planner.scenario` — reading and validating a mission;
- :mod:`planner.assemble` — a scenario composed into what DSSPA runs on;
- :mod:`planner.plan` — the plan document, the MAVLink mission and the QGC export;
- :mod:`planner.runtime` — the onboard node, the in-process simulation, the observer;
- :mod:`planner.apps` — the local demo, the preview, pictures, the paper's experiments;
- :mod:`planner.commands` — the ``parallax`` command line's front ends.

The transports are in the separate package :mod:`links`, which never imports ``planner``.
"""

__version__ = "0.1.0"

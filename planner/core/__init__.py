"""The numeric core: geometry, GDOP, the formation model, objectives, DSSPA and agreement.

Pure: numpy, scipy, pymap3d and the standard library only, no I/O, clocks, sockets,
threads or logging set-up (``tests/test_architecture.py`` checks every file here). The
runtimes and applications compose it; it imports nothing of the project but
:mod:`planner.errors`.
"""

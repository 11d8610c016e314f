"""Reading configuration: one strict reader for TOML and JSON documents.

:mod:`planner.config.reader` reads a file safely (regular files only, a size cap, UTF-8)
and walks a decoded document table by table, so that every error names the dotted path
of its field. The scenario (:mod:`planner.scenario`), the node configuration and plan
files (:mod:`planner.plan.read`) are all read with it.
"""

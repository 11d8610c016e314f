"""Front ends of ``parallax``: one module a subcommand, each with ``configure(parser)`` and
``run(args)``; :mod:`planner.cli` imports only the one being run."""

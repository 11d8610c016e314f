"""Subcommands of ``parallax``: one module each, each with ``register(subparsers)``."""

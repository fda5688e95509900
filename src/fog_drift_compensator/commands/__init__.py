"""Subcommands of ``fogdc``: one module each, with ``add_parser`` and ``run``."""

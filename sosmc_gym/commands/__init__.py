"""Subcommands of the ``sosmc-gym`` command line (one module each)."""

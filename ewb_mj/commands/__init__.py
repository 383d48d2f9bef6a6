"""Subcommands of the ``ewb-mj`` command line, one module each."""

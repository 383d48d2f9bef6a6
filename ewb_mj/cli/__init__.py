"""The ``ewb-mj`` command line: :mod:`ewb_mj.cli.main`, and one module per command,
named as the command (``scenario-table`` in :mod:`ewb_mj.cli.scenario_table`).
"""

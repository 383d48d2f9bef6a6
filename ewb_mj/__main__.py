"""``python -m ewb_mj``: the ``ewb-mj`` command line."""

from ewb_mj.cli.main import main

raise SystemExit(main())

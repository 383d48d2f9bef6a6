"""The ``ewb-mj`` command line: :mod:`ewb_mj.cli.main`, and one module per command,
named as the command (``scenario-table`` in :mod:`ewb_mj.cli.scenario_table`).

The command line runs OpenBLAS on one thread unless ``OPENBLAS_NUM_THREADS`` says otherwise
(set here, before numpy loads it; worker processes inherit it). The matrices here are 5 x 5
to a few dozen rows, too small for threads to pay: with its threads OpenBLAS kept spinning on
the second core after the controllers' design (10 % of a closed-loop profile), and the quick
validation campaign's two workers took 5 to 10 % longer (21.2 s against 19.1 to 20.3 s).
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

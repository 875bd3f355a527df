"""The bounds on the numbers that a model file and the command line both give, defined once.

The model reader refuses a file beyond them (:mod:`modelgen.model.control_section`) and the
command line an option beyond them (:mod:`modelgen.cli`), each in one located line. Nothing is
imported here, so that the command line checks its options before loading the toolchain.
"""

from __future__ import annotations

#: law trajectory's horizon and settle time, at most (s) (``--horizon`` too): the planner's cost
#: and the C tables grow with them
MAX_HORIZON = 60.0
#: law trajectory's collocation intervals (``--knots`` too)
MIN_KNOTS, MAX_KNOTS = 4, 200
#: the longest closed-loop run a command is asked for (``--duration`` of simulate and firmware,
#: s): every sample is kept in memory and written out
MAX_DURATION = 3600.0
#: values per swept criterion (``--steps`` of robustness and tune)
MIN_STEPS, MAX_STEPS = 2, 1001
#: random plants of the Monte Carlo criterion (``--monte-carlo``; 0: none)
MAX_PLANTS = 100_000
#: trials of one search (``--trials``)
MAX_TRIALS = 100_000
#: worker processes (``--jobs``)
MAX_JOBS = 1024
#: a seed (``--seed``): numpy's and Optuna's generators take 32 bits
MAX_SEED = 2**32 - 1
#: encoder noise of the firmware loop, at most (``--noise-counts``, counts)
MAX_NOISE_COUNTS = 1e6
#: any number of the file or the command line, at most in magnitude
MAX_MAGNITUDE = 1e300
#: ``codegen.parameters`` (``--parameters`` of derive too): every number printed into the C, or
#: read from a ``<name>_params`` struct at run time
PARAMETER_MODES = ("literal", "runtime")

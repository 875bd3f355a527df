"""``modelgen tune``: the search space, candidates as edited model text, the search, its report.

Only this light constant lives here, so that the command line can show it without loading the
search.
"""

#: first noise seed of the tuning sweeps (the reported sweeps use 1, 2, ...)
TUNING_SEED = 1000

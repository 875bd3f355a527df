"""``modelgen tune``: the search space, candidates as edited model text, the search, its report.

Only these light constants live here, so that the command line can show them without loading the
search.
"""

#: first noise seed of the tuning sweeps (the reported sweeps use 1, 2, ...)
TUNING_SEED = 1000
#: finished trials a search wants in its store, by default
TUNING_TRIALS = 20

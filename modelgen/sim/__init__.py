"""Simulation: the closed loop, the robustness sweep and its protocols, and where their runs go.

Only these light constants live here, so that the command line can show them without loading
the simulation.
"""

#: seconds a ``modelgen simulate`` run lasts by default
SIMULATE_DURATION = 15.0
#: seconds the state must stay within the settle tolerances for a run to count as settled
HOLD_TIME = 3.0
#: values per swept criterion of the robustness sweep
DEFAULT_STEPS = 21
#: values per criterion of the RealAIGym v2 robustness protocol (as published)
REALAIGYM_STEPS = 21
#: first noise seed of the reported robustness sweeps
SWEEP_SEED = 1
#: random plants of the Monte Carlo criterion
MONTE_CARLO_PLANTS = 200
#: half-width of the Monte Carlo's draw, relative to nominal (+-10 %)
MONTE_CARLO_SPAN = 0.10
#: the robustness protocols a sweep or a search is scored by, and the default one
PROTOCOLS = ("own", "realaigym")
PROTOCOL = "own"

#: runs per Dask task: large enough that scheduling costs little beside the runs, small
#: enough that a lost worker costs little and that both workers stay busy
RUNS_PER_TASK = 8
#: seconds a Dask task may run (its first on a worker builds the model: derivation and C
#: compilation) before its worker is restarted (:class:`~modelgen.sim.executors.DaskCluster`)
TASK_TIMEOUT = 300.0
#: the largest task timeout the command line takes (a day)
MAX_TASK_TIMEOUT = 86400.0
#: restarts of a task's worker for running past the timeout before the task is given up
TASK_RETRIES = 2

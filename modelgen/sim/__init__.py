"""Simulation: the closed loop, the robustness sweep and its protocols, and where their runs go.

Only these light constants live here, so that the command line can show them without loading
the simulation.
"""

#: seconds a Dask task may run (its first on a worker builds the model: derivation and C
#: compilation) before its worker is restarted (:class:`~modelgen.sim.executors.DaskCluster`)
TASK_TIMEOUT = 300.0
#: the largest task timeout the command line takes (a day)
MAX_TASK_TIMEOUT = 86400.0
#: restarts of a task's worker for running past the timeout before the task is given up
TASK_RETRIES = 2

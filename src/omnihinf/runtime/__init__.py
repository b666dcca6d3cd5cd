"""Where a study's work runs: worker processes and Dask clusters.

:mod:`omnihinf.runtime.workers` (processes that stop with their command) and
:mod:`omnihinf.runtime.dist` (in process, a local Dask cluster or a scheduler). It knows
nothing of the studies that use it.
"""

"""The studies built on the library: reproduce, compare, montecarlo, sweep, certify.

Each study runs closed loops through :mod:`omnihinf.sim`, writes its results (tables,
JSON, CSV, its own static figures) into an output folder as it goes, and resumes from
what is already there. The library never imports this package.
"""

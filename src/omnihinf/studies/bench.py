"""Deprecated alias of :mod:`omnihinf.bench` (removed in the next release).

``python -m omnihinf.studies.bench`` still runs the benchmarks, with the warning.
"""

from omnihinf.studies import alias

_bench = alias("bench")

if __name__ == "__main__":
    import os

    for _k, _v in _bench.THREAD_ENV.items():
        os.environ.setdefault(_k, _v)
    raise SystemExit(_bench.main())

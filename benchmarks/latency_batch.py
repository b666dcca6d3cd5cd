"""Delayed robots: ``simulate_batch`` with latency in C against the Python-loop fallback.

``python benchmarks/latency_batch.py [--json OUT]`` runs the same robots (path3, 100 Hz,
the H-infinity KF, a measurement delay of one period) two ways, in the same process:

* ``batch``: :func:`omnihinf.sim.batch.simulate_batch` with a
  :class:`~omnihinf.sim.latency.LatencyConfig` (the compiled loop, one thread);
* ``batch_compensated``: the same with 10 ms measurement delay, 5 ms drive lag and 1 ms
  jitter, compensated;
* ``fallback``: what a study did for a delayed robot before the batch modelled delays,
  :func:`omnihinf.sim.simulate.simulate` one robot at a time with the fault
  ``FaultConfig(delay=1)`` (the Python loop).

It prints robots per second of each and their ratio (timing only; no assertion).
"""

from __future__ import annotations

import argparse
import json
import os
import time

for _k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

from omnihinf.control import HInfController  # noqa: E402
from omnihinf.estimation.filters import make_estimator  # noqa: E402
from omnihinf.model.equations import OmniModel  # noqa: E402
from omnihinf.sim.batch import simulate_batch  # noqa: E402
from omnihinf.sim.faults import FaultConfig  # noqa: E402
from omnihinf.sim.latency import LatencyConfig  # noqa: E402
from omnihinf.sim.plants import AnalyticPlant  # noqa: E402
from omnihinf.sim.references import get_reference  # noqa: E402
from omnihinf.sim.sensors import Sensor  # noqa: E402

DT, DURATION, NOISE = 0.01, 20.0, (0.002, 0.002)


def batch(n: int, latency: LatencyConfig) -> float:
    """Robots per second of the compiled batch with ``latency``."""
    ref, m = get_reference("path3"), OmniModel()
    t0 = time.perf_counter()
    simulate_batch(
        ref,
        m,
        m,
        n=n,
        dt=DT,
        duration=DURATION,
        estimator="hinf",
        noise=NOISE,
        actuator_limit=m.params.u_max,
        latency=latency,
        threads=1,
        store=False,
    )
    return n / (time.perf_counter() - t0)


def fallback(n: int) -> float:
    """Robots per second of the Python loop with the fault ``delay=1``, one by one."""
    from omnihinf.sim.simulate import simulate

    ref, m = get_reference("path3"), OmniModel()
    t0 = time.perf_counter()
    for i in range(n):
        simulate(
            ref,
            HInfController(m, DT),
            AnalyticPlant(m),
            DT,
            DURATION,
            sensor=Sensor(*NOISE, seed=1000 + i),
            estimator=make_estimator("hinf", m, DT, NOISE),
            actuator_limit=m.params.u_max,
            faults=FaultConfig(delay=1),
        )
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=32, help="robots of the batch")
    ap.add_argument("--fallback-robots", type=int, default=3, help="robots of the fallback")
    ap.add_argument("--json", default=None, help="write the figures here")
    a = ap.parse_args()
    fb = fallback(a.fallback_robots)
    b = batch(a.robots, LatencyConfig(measurement_delay=DT, compensate=False))
    bc = batch(a.robots, LatencyConfig(DT, 0.005, 0.0, 0.001))
    out = {
        "dt": DT,
        "duration": DURATION,
        "batch_robots_per_s": b,
        "fallback_robots_per_s": fb,
        "ratio": b / fb,
        "batch_compensated_robots_per_s": bc,
        "ratio_compensated": bc / fb,
        "command": "python benchmarks/latency_batch.py",
    }
    print(
        f"batch (C, latency): {b:.3g} robots/s   fallback (Python loop, delay fault): "
        f"{fb:.3g} robots/s   ratio {b / fb:.1f}x\n"
        f"batch (C, 10 ms delay + 5 ms lag + 1 ms jitter, compensated): {bc:.3g} robots/s"
        f"   ratio {bc / fb:.1f}x"
    )
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()

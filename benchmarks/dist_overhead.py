"""Dask overhead: a 2-worker LocalCluster against the in-process batch, same Monte-Carlo run.

``python benchmarks/dist_overhead.py [--robots 2000] [--duration 2] [--chunk 250]
[--workers 2] [--scaling 1000,10000,100000] [--json FILE]``

Rows (robot-steps per second = robots x steps / wall time of the chunks, the
cluster's start-up reported separately):

* ``in-process, one batch``: :func:`omnihinf.experiments.montecarlo.monte_carlo` with one chunk of
  every robot (a single :func:`omnihinf.sim.batch.simulate_batch` call);
* ``in-process, chunks``: the same robots in chunks of ``--chunk``, one after the other;
* ``LocalCluster``: the same chunks on a ``LocalCluster`` of ``--workers`` single-threaded
  processes (started, and warmed with one tiny study per worker, before the clock);
* ``scaling``: the cluster's cost per robot-step for each robot count of ``--scaling``
  (the run shortened so each row has about the same robot-steps).

Every row writes its study into a temporary folder; the results of all rows are checked
to be the same, byte for byte (``robots.csv``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

for _k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")


def _run(out: Path, robots: int, duration: float, chunk: int, scheduler=None) -> float:
    from omnihinf.experiments.montecarlo import monte_carlo

    t0 = time.perf_counter()
    monte_carlo(
        "path3",
        robots=robots,
        spread=0.2,
        seed=0,
        out=out,
        chunk=chunk,
        duration=duration,
        scheduler=scheduler,
    )
    return time.perf_counter() - t0


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=2000)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--chunk", type=int, default=250)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scaling", default="")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    from distributed import Client, LocalCluster

    from omnihinf.runtime.dist import WORKER_ENV

    steps = int(round(a.duration / 1e-3))
    rs = a.robots * steps
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _run(tmp / "warm", 4, 0.05, 4)  # compile / load in this process first
        w = _run(tmp / "one", a.robots, a.duration, a.robots)
        rows["in-process, one batch"] = {"wall_s": w, "robot_steps_per_s": rs / w}
        w = _run(tmp / "chunks", a.robots, a.duration, a.chunk)
        rows["in-process, chunks"] = {"wall_s": w, "robot_steps_per_s": rs / w}
        t0 = time.perf_counter()
        cluster = LocalCluster(
            n_workers=a.workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            env=dict(WORKER_ENV),
        )
        client = Client(cluster)
        start = time.perf_counter() - t0
        addr = cluster.scheduler_address
        _run(tmp / "warm_c", 2 * a.workers, 0.05, 1, addr)
        w = _run(tmp / "cluster", a.robots, a.duration, a.chunk, addr)
        rows[f"LocalCluster, {a.workers} workers"] = {
            "wall_s": w,
            "robot_steps_per_s": rs / w,
            "cluster_start_s": start,
        }
        same = (
            len({(tmp / k / "robots.csv").read_bytes() for k in ("one", "chunks", "cluster")}) == 1
        )
        scaling = {}
        for n in [int(v) for v in a.scaling.split(",") if v.strip()]:
            dur = max(0.01, rs / n * 1e-3)
            k = int(round(dur / 1e-3))
            w = _run(tmp / f"s{n}", n, dur, min(a.chunk, n), addr)
            scaling[n] = {"steps": k, "wall_s": w, "us_per_robot_step": w / (n * k) * 1e6}
        client.close()
        cluster.close()
    base = rows["in-process, one batch"]["robot_steps_per_s"]
    report = {
        "robots": a.robots,
        "steps": steps,
        "chunk": a.chunk,
        "workers": a.workers,
        "cpu_count": os.cpu_count(),
        "rows": rows,
        "cluster_vs_in_process": rows[f"LocalCluster, {a.workers} workers"]["robot_steps_per_s"]
        / base,
        "identical_results": same,
        "scaling": scaling,
    }
    for name, r in rows.items():
        print(f"{name:28s} {r['wall_s']:8.2f} s  {r['robot_steps_per_s']:12,.0f} robot-steps/s")
    print(
        f"cluster start-up {start:.2f} s (not in the row); cluster / in-process one batch = "
        f"{report['cluster_vs_in_process']:.3f}; identical robots.csv: {same}"
    )
    for n, r in scaling.items():
        print(f"scaling N={n:>7} steps={r['steps']:>6} {r['us_per_robot_step']:8.3f} us/robot-step")
    if a.json:
        Path(a.json).write_text(json.dumps(report, indent=2) + "\n")
    return report


if __name__ == "__main__":
    main(sys.argv[1:])

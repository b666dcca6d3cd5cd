"""Time per robot-step against the batch size: ``python benchmarks/batch_scaling.py``."""

import os
import sys

for _k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

from omnihinf.bench import bench_batch  # noqa: E402

if __name__ == "__main__":
    sizes = tuple(int(a) for a in sys.argv[1:]) or (1, 10, 100, 1000, 10000)
    for n, row in bench_batch(sizes).items():
        print(
            f"N={n:>6}  steps={row['steps']:>5}  {row['us_per_robot_step']:8.2f} us/robot-step"
            f"  {row['robot_steps_per_s']:.3g} robot-steps/s  threads={row['threads']}"
        )

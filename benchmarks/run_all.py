"""Every benchmark of the speed study in one process: ``python benchmarks/run_all.py [--json F]``.

Same as ``omnihinf bench``; the thread-pool variables are set here before numpy loads.
"""

import os
import sys

for _k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

from omnihinf.bench import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())

"""Without the compiled core (``OMNIHINF_NO_CORE=1``, as on a platform where it could
not be built) omnihinf runs on the NumPy path with one clear warning."""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow


def _run(code: str):
    env = {"OMNIHINF_NO_CORE": "1", "PATH": "/usr/bin:/bin"}
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )


def test_simulate_runs_on_numpy_with_one_warning(tmp_path):
    r = _run(
        "import warnings, json\n"
        "from omnihinf.sim.experiment import RunConfig, run\n"
        "res = run(RunConfig(path='path1', duration=0.3, estimator='hinf'))\n"
        "e = abs(res.x[:, [0, 2]] - res.x_ref[:, [0, 2]]).max()\n"
        "print(json.dumps([res.info['loop'], float(e)]))\n"
    )
    assert r.returncode == 0, r.stderr
    loop, err = json.loads(r.stdout.strip().splitlines()[-1])
    assert loop == "python" and err < 1e-2
    assert r.stderr.count("CoreMissingWarning") == 1
    assert "OMNIHINF_NO_CORE" in r.stderr


def test_batch_without_core_equals_batch_with_core():
    code = (
        "import numpy as np, json\n"
        "from omnihinf.sim.batch import simulate_batch\n"
        "from omnihinf.model.equations import OmniModel\n"
        "from omnihinf.model.params import RobotParams\n"
        "from omnihinf.sim.references import get_reference\n"
        "ps = [OmniModel(RobotParams().scaled(M=s)) for s in (0.9, 1.1)]\n"
        "r = simulate_batch(get_reference('path3'), ps, duration=0.2, estimator='hinf',"
        " disturbance_std=[0.1, 0.1, 0.01], actuator_limit=0.16)\n"
        "print(json.dumps([r.info.get('backend', 'c'), r.rmse.tolist()]))\n"
    )
    without = _run(code)
    assert without.returncode == 0, without.stderr
    with_core = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert with_core.returncode == 0, with_core.stderr
    b0, r0 = json.loads(without.stdout.strip().splitlines()[-1])
    b1, r1 = json.loads(with_core.stdout.strip().splitlines()[-1])
    assert b0 == "numpy" and b1 == "c"
    import numpy as np

    np.testing.assert_allclose(r0, r1, rtol=1e-9)

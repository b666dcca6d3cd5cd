"""python-control interop: nlsys of the robot, linearize, the controller block."""

from __future__ import annotations

import numpy as np
import pytest

control = pytest.importorskip("control")

from omnihinf import interop  # noqa: E402
from omnihinf.errors import ConfigError  # noqa: E402
from omnihinf.model.equations import STATE_NAMES, OmniModel  # noqa: E402
from omnihinf.model.linearisation import linearise  # noqa: E402
from omnihinf.model.params import PRESETS, RobotParams  # noqa: E402
from omnihinf.sim.experiment import RunConfig, run  # noqa: E402

pytestmark = pytest.mark.control


def random_point(rng, model):
    """A state whose body-frame and yaw velocities are away from 0 (the Coulomb law's
    kink, where a finite difference straddles the jump) and an input within u_max."""
    while True:
        x = rng.normal(scale=[1, 0.6, 1, 0.6, 2, 1.5])
        v, vn = model.body_velocities(x)
        if min(abs(v), abs(vn), abs(x[5])) > 0.05:
            return x, rng.uniform(-1, 1, 4) * model.params.u_max


def test_names_and_parameters():
    sys = interop.to_nlsys(PRESETS["light"])
    assert sys.state_labels == list(STATE_NAMES)
    assert sys.input_labels == ["u1", "u2", "u3", "u4"]
    assert sys.output_labels == ["x", "y", "theta"]
    assert sys.params["M"] == PRESETS["light"].M
    assert sys.isctime()
    assert interop.to_nlsys(dt=1e-3).isdtime()
    with pytest.raises(ConfigError, match="outputs"):
        interop.to_nlsys(outputs="all")
    with pytest.raises(ConfigError, match="form"):
        interop.to_nlsys(form="wrong")


@pytest.mark.parametrize("form", ["rigid", "paper"])
@pytest.mark.parametrize("friction", ["sign", "tanh"])
def test_linearize_agrees_with_linearise(form, friction):
    rng = np.random.default_rng(1)
    p = RobotParams()
    model = OmniModel(p, form, friction)
    sys = interop.to_nlsys(p, form, friction=friction)
    for _ in range(10):
        x, u = random_point(rng, model)
        lin = control.linearize(sys, x, u, eps=1e-7)
        A, B = linearise(model, x, u)
        assert np.abs(lin.A - A).max() <= 1e-6 * np.abs(A).max()
        assert np.abs(lin.B - B).max() <= 1e-6 * np.abs(B).max()
        np.testing.assert_allclose(lin.C, np.eye(6)[[0, 2, 4]], rtol=0, atol=1e-6)


def test_interconnect_reproduces_simulate():
    t, x, u = interop.simulate_closed_loop("path1", RobotParams(), 1e-3, duration=0.25)
    ref = run(RunConfig(path="path1", duration=0.25))
    np.testing.assert_allclose(t, ref.t)
    assert np.abs(x - ref.x).max() < 1e-6
    assert np.abs(u - ref.u).max() < 1e-6 * RobotParams().u_max


def test_controller_block_needs_hinf():
    with pytest.raises(ConfigError, match="controller"):
        interop.controller_nlsys(object(), 1e-3)

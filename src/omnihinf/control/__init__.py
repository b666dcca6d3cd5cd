"""Controllers behind one step API (the :class:`omnihinf.protocols.Controller` protocol)."""

from omnihinf.control.hinf import HInfController, feedforward_torque
from omnihinf.protocols import Controller, check_controller

__all__ = ["Controller", "HInfController", "check_controller", "feedforward_torque"]

# --------------------------------------------------------------------------- registry
# Baselines of ``omnihinf compare``. Every factory is called as
# ``factory(model, dt, **opts)`` and returns a controller following
# ``omnihinf.protocols.Controller``.
# The NMPC modules import CasADi only when a factory is called (optional extra 'nmpc').
from omnihinf.control.allocation import allocate, inverse_dynamics, wrench_matrix  # noqa: E402
from omnihinf.control.baselines.ctc import ComputedTorqueController  # noqa: E402
from omnihinf.control.baselines.lqr import LQRController  # noqa: E402
from omnihinf.control.baselines.pid import PIDController  # noqa: E402
from omnihinf.control.baselines.smc import SlidingModeController  # noqa: E402


def _hinf(model, dt, **opts):
    return HInfController(model, dt, **opts)


def _hinf_ff(model, dt, **opts):
    return HInfController(model, dt, feedforward=True, **opts)


def _nmpc(solver):
    def factory(model, dt, **opts):
        from omnihinf.control.baselines.nmpc import NMPCController

        return NMPCController(model, dt, solver=solver, **opts)

    factory.__name__ = f"nmpc_{solver}"
    return factory


#: name -> factory(model, dt, **opts)
CONTROLLERS = {
    "hinf": _hinf,
    "hinf-ff": _hinf_ff,
    "lqr": LQRController,
    "ctc": ComputedTorqueController,
    "smc": SlidingModeController,
    "pid": PIDController,
    "nmpc-ipopt": _nmpc("ipopt"),
    "nmpc-sqp": _nmpc("sqp"),
}

__all__ += [
    "CONTROLLERS",
    "ComputedTorqueController",
    "LQRController",
    "PIDController",
    "SlidingModeController",
    "allocate",
    "inverse_dynamics",
    "wrench_matrix",
]

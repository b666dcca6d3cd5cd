r"""python-control interoperability (extra ``control``).

* :func:`to_nlsys`: the robot as a :class:`control.NonlinearIOSystem` with the states
  ``x, xdot, y, ydot, theta, thetadot``, the inputs ``u1..u4`` (motor torques, N m) and
  the outputs ``x, y, theta`` (eq. (29); ``outputs="state"``: all six states).
  Continuous time by default (``xdot = f(x) + g(x) u``, so ``control.linearize`` gives
  the Jacobians of :func:`omnihinf.model.linearisation.linearise`); with ``dt`` the sampled
  plant of :func:`omnihinf.simulate`, the torques held over each period and integrated
  by :func:`omnihinf.sim.plants.integrate` (RK4 with ``substeps``).
* :func:`controller_nlsys`: the paper's controller as a discrete-time ``nlsys`` block.
  Inputs ``x..thetadot`` (the state it acts on), ``xr1..xr6`` (reference), outputs
  ``u1..u4``; its state is the last applied input ``ul1..ul4`` (the next linearisation
  point, eqs. (32)-(33)). The output is the law (53) clipped at ``u_max`` (the actuator
  limit of :func:`omnihinf.sim.experiment.run`); the Riccati equation (52) is solved cold
  at every evaluation (Schur method), so the block has no hidden state.
* :func:`closed_loop`: plant and controller joined by :func:`control.interconnect`;
  :func:`simulate_closed_loop` runs it with :func:`control.input_output_response` on a
  path (the same trajectory as ``omnihinf simulate`` on the true state, tested).
"""

from __future__ import annotations

import numpy as np

from omnihinf._validation import as_positive
from omnihinf.errors import ConfigError
from omnihinf.model.angles import state_error
from omnihinf.model.equations import STATE_NAMES, OmniModel, check_form, check_friction
from omnihinf.model.params import RobotParams

INPUT_NAMES = ("u1", "u2", "u3", "u4")
POSE_NAMES = ("x", "y", "theta")
REF_NAMES = tuple(f"xr{i}" for i in range(1, 7))


def _control():
    from omnihinf.errors import require

    return require("control", "control", "omnihinf.interop")


def _params(params) -> RobotParams:
    if params is None:
        return RobotParams()
    if not isinstance(params, RobotParams):
        raise ConfigError(f"params: expected RobotParams, got {type(params).__name__}")
    return params


def to_nlsys(
    params: RobotParams | None = None,
    form: str = "rigid",
    friction: str = "sign",
    dt: float | None = None,
    substeps: int = 4,
    outputs: str = "pose",
    name: str = "robot",
):
    """The robot as a :class:`control.NonlinearIOSystem`.

    Parameters
    ----------
    params : RobotParams, optional
        Physical parameters (default robot); also stored as the system's ``params``
        (a dict of the fields, informational: the equations use ``params`` as given).
    form : {"rigid", "paper"}
        Model form (:mod:`omnihinf.model.equations`).
    friction : {"sign", "tanh"}
        Coulomb law of the model.
    dt : float, optional
        ``None``: continuous time. Otherwise the sampled plant with period ``dt`` (s).
    substeps : int
        RK4 substeps per period (sampled plant only).
    outputs : {"pose", "state"}
        ``"pose"``: ``x, y, theta``; ``"state"``: the six states.
    name : str
        System name in interconnections.
    """
    ct = _control()
    p = _params(params)
    form = check_form(form)
    model = OmniModel(p, form, check_friction(friction))
    if outputs not in ("pose", "state"):
        raise ConfigError(f"outputs: unknown {outputs!r}; use 'pose' or 'state'")
    out_idx = [0, 2, 4] if outputs == "pose" else list(range(6))
    out_names = POSE_NAMES if outputs == "pose" else STATE_NAMES

    def outfcn(t, x, u, prm):
        return np.asarray(x, dtype=float)[out_idx]

    sys_dt: float
    if dt is None:

        def updfcn(t, x, u, prm):
            return model.dynamics(x, u)

        sys_dt = 0
    else:
        from omnihinf.sim.plants import integrate

        h = as_positive(dt, "dt")
        if int(substeps) < 1:
            raise ConfigError(f"substeps: must be >= 1, got {substeps}")

        def updfcn(t, x, u, prm):
            return integrate(model, x, u, h, int(substeps))

        sys_dt = h
    return ct.nlsys(
        updfcn,
        outfcn,
        states=list(STATE_NAMES),
        inputs=list(INPUT_NAMES),
        outputs=list(out_names),
        params=p.as_dict(),
        dt=sys_dt,
        name=name,
    )


def controller_nlsys(controller, dt: float, u_max: float | None = None, name: str = "hinf"):
    """A discrete-time ``nlsys`` block of an :class:`~omnihinf.control.HInfController`.

    Parameters
    ----------
    controller : HInfController
        Its model, weights and options define the block (its own state is not used).
    dt : float
        Sampling period, s.
    u_max : float, optional
        Torque clip of the output, N m (default: the controller model's ``u_max``).
    name : str
        Block name.
    """
    ct = _control()
    from omnihinf.control import HInfController
    from omnihinf.riccati import solve_hinf_care

    if not isinstance(controller, HInfController):
        raise ConfigError(f"controller: expected HInfController, got {type(controller).__name__}")
    h = as_positive(dt, "dt")
    lim = controller.model.params.u_max if u_max is None else as_positive(u_max, "u_max")
    w, lin = controller.weights, controller.lin_model
    from omnihinf.model.linearisation import linearise

    def law(xc, uc):
        x_hat, x_ref = uc[:6], uc[6:12]
        A, B = linearise(lin, x_hat, xc)
        P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method="schur")
        u = -(B.T @ P) @ state_error(x_hat, x_ref) / w.r
        return np.clip(u, -lim, lim)

    def updfcn(t, xc, uc, prm):
        return law(np.asarray(xc, float), np.asarray(uc, float))

    def outfcn(t, xc, uc, prm):
        return law(np.asarray(xc, float), np.asarray(uc, float))

    return ct.nlsys(
        updfcn,
        outfcn,
        states=[f"ul{i}" for i in range(1, 5)],
        inputs=list(STATE_NAMES) + list(REF_NAMES),
        outputs=list(INPUT_NAMES),
        dt=h,
        name=name,
    )


def closed_loop(
    params: RobotParams | None = None,
    dt: float = 1e-3,
    form: str = "rigid",
    plant_form: str | None = None,
    substeps: int = 4,
    controller=None,
):
    """Sampled plant and H-infinity block interconnected (state feedback).

    External inputs ``xr1..xr6``; outputs the six states and ``u1..u4``. ``controller``
    defaults to :class:`~omnihinf.control.HInfController` of the nominal model in
    ``form`` with the default tuning for ``dt``.
    """
    ct = _control()
    from omnihinf.control import HInfController

    p = _params(params)
    ctrl = (
        controller
        if controller is not None
        else HInfController(OmniModel(p, check_form(form)), dt=dt)
    )
    plant = to_nlsys(p, plant_form or form, dt=dt, substeps=substeps, outputs="state", name="robot")
    block = controller_nlsys(ctrl, dt, u_max=p.u_max)
    return ct.interconnect(
        [plant, block],
        inplist=list(REF_NAMES),
        outlist=list(STATE_NAMES) + list(INPUT_NAMES),
        inputs=list(REF_NAMES),
        outputs=list(STATE_NAMES) + list(INPUT_NAMES),
        name="loop",
    )


def simulate_closed_loop(
    reference,
    params: RobotParams | None = None,
    dt: float = 1e-3,
    duration: float | None = None,
    **kw,
):
    """Run :func:`closed_loop` on a reference with :func:`control.input_output_response`.

    Returns ``(t, x, u)``: times ``(K,)`` s, states ``(K, 6)`` and applied torques
    ``(K, 4)`` at ``t_k = k dt``, the layout of :class:`omnihinf.SimResult`.
    """
    ct = _control()
    from omnihinf.sim.references import get_reference

    ref = get_reference(reference) if isinstance(reference, str) else reference
    dt = as_positive(dt, "dt")
    dur = ref.duration if duration is None else as_positive(duration, "duration")
    K = int(round(dur / dt))
    if K < 1:
        raise ConfigError(f"dt: {dt:g} s is longer than the run ({dur:g} s); reduce dt")
    sys = closed_loop(params, dt, **kw)
    t = np.arange(K) * dt
    x_ref, _ = ref.sample(t)
    x0 = np.concatenate([ref.initial_state(), np.zeros(4)])
    resp = ct.input_output_response(sys, t, x_ref.T, x0)
    y = np.asarray(resp.outputs)
    return t, y[:6].T, y[6:10].T

r"""Nonlinear MPC with CasADi: multiple shooting on the robot model, IPOPT or SQP.

CasADi is the optional extra ``nmpc`` (``pip install 'omnihinf[nmpc]'``); it is
imported when a controller is built, never at package import.

Optimal control problem solved at every control step
-----------------------------------------------------
Decision variables: shooting states ``X_0..X_N`` (6 each) and scaled inputs
``U_0..U_{N-1}`` (4 each, ``u = u_scale * U`` with ``u_scale = u_max`` of the model,
whatever the bound, so the conditioning of the problem does not change with the
bound), on a uniform grid of ``N`` intervals
of ``h`` seconds (horizon ``T = N h``). With ``e_k = X_k - x_ref(t + k h)`` (the
reference heading shifted by a multiple of ``2 pi`` to the branch nearest ``x_hat``),

.. math::
    \min \sum_{k=0}^{N-1} h\left(e_k^T Q e_k + r\,\|u_k - u_{ref,k}\|^2\right)
         + e_N^T P_N e_N

    \text{s.t.}\quad X_0 = \hat x, \quad X_{k+1} = F(X_k, u_k), \quad
    |u_{k,i}| \le u_{bound}

``F`` is one classical RK4 step of length ``h`` of the controller's model in the same
form (``rigid`` by default, or ``paper``) with the *smooth* Coulomb law
``tanh(v / eps)`` (the exact ``sign`` is not differentiable). ``u_ref,k`` is the
model-inverse torque of the reference (:func:`omnihinf.control.allocation.
inverse_dynamics`), so the input weight penalises deviation from the torques the path
needs, not the torques themselves. ``Q`` and ``r`` are the H-infinity controller's
(:func:`omnihinf.control.tuning.tune`, shared weights); ``P_N`` is the continuous-time LQR
cost-to-go of the same ``Q``, ``r`` at rest (a standard terminal cost).

Defaults: ``N = 10``, ``h = 20 ms`` (``T = 0.2 s``, about six closed-loop time
constants at the default ``omega_c = 30 rad/s`` of a 2 ms loop); ``u_bound = u_max``.
The reference over the horizon comes from ``reference.sample`` when a
:class:`~omnihinf.sim.references.Reference` is given (preview: the path is known), or is
extrapolated at constant velocity from ``(x_ref, dx_ref)`` otherwise.

Solvers
-------
``solver="ipopt"``
    Interior point (MUMPS), exact Hessian, ``tol = 1e-6``, at most 30 iterations,
    warm-started primal and dual (``warm_start_init_point``).
``solver="sqp"``
    CasADi ``sqpmethod`` with the active-set QP solver ``qrqp``, exact Hessian
    regularised to convexity, at most ``sqp_iter = 2`` iterations per control step
    (a real-time-iteration flavour: the warm start makes one or two Newton steps
    enough on a smooth reference).

Warm start: the previous step's primal solution (states and inputs) and multipliers,
unshifted (the horizon advances by ``dt / h`` of an interval per control step).
Every step's wall time includes building the reference preview and the solve. Solves
stopped by the iteration cap are counted in ``stats.capped``, other unsuccessful ones
in ``stats.failures``; in both cases the last iterate is applied.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from omnihinf.control.allocation import inverse_dynamics
from omnihinf.control.tuning import HInfWeights, tune
from omnihinf.errors import ConfigError
from omnihinf.model.equations import OmniModel
from omnihinf.model.linearisation import linearise


def _casadi():
    from omnihinf.errors import require

    return require("casadi", "nmpc", "NMPC")


def casadi_dynamics(model: OmniModel):
    """CasADi function ``xdot = f(x) + g(x) u`` of ``model`` with the tanh friction law.

    Same equations as :class:`omnihinf.model.equations.OmniModel` (``friction="tanh"``), written
    with CasADi SX symbols. Returns a ``casadi.Function`` ``(x[6], u[4]) -> xdot[6]``.
    """
    ca = _casadi()
    p = model.params
    x = ca.SX.sym("x", 6)
    u = ca.SX.sym("u", 4)
    c, s = ca.cos(x[4]), ca.sin(x[4])
    v = c * x[1] + s * x[3]
    vn = -s * x[1] + c * x[3]
    k = p.I / p.r
    Fv = k * (u[3] - u[1]) - p.Bv * v - p.Cv * ca.tanh(v / model.eps)
    Fvn = k * (u[0] - u[2]) - p.Bvn * vn - p.Cvn * ca.tanh(vn / model.eps)
    Tz = p.d * k * (u[0] + u[1] + u[2] + u[3]) - p.Bw * x[5] - p.Cw * ca.tanh(x[5] / model.eps)
    ax = (c * Fv - s * Fvn) / p.M
    ay = (s * Fv + c * Fvn) / p.M
    if model.form == "paper":
        ax = ax - x[3] * x[5]
        ay = ay + x[1] * x[5]
    xdot = ca.vertcat(x[1], ax, x[3], ay, x[5], Tz / p.J)
    return ca.Function("omni_dynamics", [x, u], [xdot])


@dataclass
class NMPCStats:
    """Counters of one run."""

    steps: int = 0
    #: solves that ended neither converged nor at the iteration cap
    failures: int = 0
    #: solves stopped by the iteration cap (normal for the SQP variant)
    capped: int = 0
    iterations: int = 0


class NMPCController:
    """Multiple-shooting NMPC (see the module docstring).

    Parameters
    ----------
    model : OmniModel
        Internal model (nominal parameters); its form is kept, friction made smooth.
    dt : float
        Control period, s.
    solver : {"ipopt", "sqp"}
    horizon : int
        Number of shooting intervals ``N``.
    h : float
        Shooting interval, s.
    weights : HInfWeights, optional
        ``Q`` and ``r`` (default: the shared :func:`omnihinf.control.tuning.tune`).
    u_bound : float, optional
        Torque bound, N m (default ``model.params.u_max``).
    reference : Reference, optional
        Gives the reference over the horizon (preview).
    sqp_iter : int
        Iteration cap of the SQP variant.
    """

    def __init__(
        self,
        model: OmniModel | None = None,
        dt: float = 2e-3,
        solver: str = "ipopt",
        horizon: int = 10,
        h: float = 0.02,
        weights: HInfWeights | None = None,
        u_bound: float | None = None,
        reference=None,
        sqp_iter: int = 2,
        ipopt_iter: int = 30,
        convexify: str = "regularize",
    ) -> None:
        ca = _casadi()
        if solver not in ("ipopt", "sqp"):
            raise ConfigError(f"solver: unknown NMPC solver {solver!r}; use 'ipopt' or 'sqp'")
        if int(horizon) < 1:
            raise ConfigError(f"horizon: must be >= 1, got {horizon}")
        self.model = model if model is not None else OmniModel()
        self.smooth_model = self.model.smooth()
        self.dt, self.solver_name = float(dt), solver
        self.N, self.h = int(horizon), float(h)
        self.weights = (
            weights if weights is not None else tune(self.model.params, dt, self.model.form)
        )
        self.u_bound = float(u_bound) if u_bound is not None else self.model.params.u_max
        self.u_scale = self.model.params.u_max
        self.reference = reference
        self.name = f"nmpc-{solver}"
        N, h, ub = self.N, self.h, self.u_scale
        Q, r = self.weights.Q, self.weights.r
        # terminal cost: continuous LQR cost-to-go at rest with the same weights
        A, B = linearise(self.model, np.zeros(6), np.zeros(4))
        self.P_N = sla.solve_continuous_are(A, B, Q, r * np.eye(4))
        # cost scale: divide by the position weight so the objective is O(1) per m^2
        self._scale = 1.0 / max(Q[0, 0], 1e-12)

        f = casadi_dynamics(self.smooth_model)
        xs, us = ca.SX.sym("x", 6), ca.SX.sym("u", 4)
        k1 = f(xs, us)
        k2 = f(xs + 0.5 * h * k1, us)
        k3 = f(xs + 0.5 * h * k2, us)
        k4 = f(xs + h * k3, us)
        F = ca.Function("F", [xs, us], [xs + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)])

        X = ca.SX.sym("X", 6, N + 1)
        U = ca.SX.sym("U", 4, N)
        x0 = ca.SX.sym("x0", 6)
        Xr = ca.SX.sym("Xr", 6, N + 1)
        Ur = ca.SX.sym("Ur", 4, N)
        Qs, Ps, rs = ca.DM(Q * self._scale), ca.DM(self.P_N * self._scale), r * self._scale
        J = 0
        g = [X[:, 0] - x0]
        for k in range(N):
            e = X[:, k] - Xr[:, k]
            du = ub * U[:, k] - Ur[:, k]
            J = J + h * (ca.mtimes([e.T, Qs, e]) + rs * ca.dot(du, du))
            g.append(F(X[:, k], ub * U[:, k]) - X[:, k + 1])
        eN = X[:, N] - Xr[:, N]
        J = J + ca.mtimes([eN.T, Ps, eN])
        w = ca.vertcat(ca.vec(X), ca.vec(U))
        par = ca.vertcat(x0, ca.vec(Xr), ca.vec(Ur))
        nlp = {"x": w, "p": par, "f": J, "g": ca.vertcat(*g)}
        self.nx_w = 6 * (N + 1)
        nw = int(w.numel())
        self.lbw = np.full(nw, -np.inf)
        self.ubw = np.full(nw, np.inf)
        self.lbw[self.nx_w :] = -self.u_bound / self.u_scale
        self.ubw[self.nx_w :] = self.u_bound / self.u_scale
        self.ng = int(nlp["g"].numel())
        if solver == "ipopt":
            opts = {
                "ipopt.print_level": 0,
                "print_time": False,
                "ipopt.sb": "yes",
                "ipopt.tol": 1e-6,
                "ipopt.max_iter": int(ipopt_iter),
                "ipopt.warm_start_init_point": "yes",
                "ipopt.warm_start_bound_push": 1e-6,
                "ipopt.warm_start_mult_bound_push": 1e-6,
                "ipopt.mu_init": 1e-4,
                "error_on_fail": False,
            }
            self.solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
        else:
            opts = {
                "qpsol": "qrqp",
                "max_iter": int(sqp_iter),
                "print_time": False,
                "print_header": False,
                "print_iteration": False,
                "print_status": False,
                "error_on_fail": False,
                "convexify_strategy": convexify,
                "qpsol_options": {
                    "print_iter": False,
                    "print_header": False,
                    "error_on_fail": False,
                },
            }
            self.solver = ca.nlpsol("nmpc", "sqpmethod", nlp, opts)
        self.reset()

    # ------------------------------------------------------------------ protocol
    def reset(self) -> None:
        """Drop the warm start."""
        self.w0: np.ndarray | None = None
        self.lam_x: np.ndarray | None = None
        self.lam_g: np.ndarray | None = None
        self.u_last = np.zeros(4)
        self.stats = NMPCStats()

    def preview(self, t: float, x_hat, x_ref, dx_ref):
        """Reference states ``(N+1, 6)`` and input references ``(N, 4)`` over the horizon."""
        tau = t + self.h * np.arange(self.N + 1)
        if self.reference is not None:
            Xr, dXr = self.reference.sample(tau)
        else:
            x_ref = np.asarray(x_ref, dtype=float)
            d = np.zeros(6) if dx_ref is None else np.asarray(dx_ref, dtype=float)
            s = tau - t
            Xr = x_ref + s[:, None] * d
            dXr = np.tile(d, (self.N + 1, 1))
        Xr = np.array(Xr, dtype=float)
        # heading branch nearest the present estimate
        Xr[:, 4] -= 2.0 * np.pi * np.round((Xr[0, 4] - x_hat[4]) / (2.0 * np.pi))
        Ur = inverse_dynamics(self.smooth_model, Xr[:-1], dXr[:-1, 1::2])
        return Xr, Ur

    def step(self, t: float, x_hat, x_ref, dx_ref=None) -> np.ndarray:
        """Solve the OCP from ``x_hat``; return its first input (N m), shape ``(4,)``."""
        x_hat = np.asarray(x_hat, dtype=float)
        Xr, Ur = self.preview(t, x_hat, x_ref, dx_ref)
        par = np.concatenate([x_hat, Xr.ravel(), Ur.ravel()])
        if self.w0 is None:
            ulim = self.u_bound / self.u_scale
            self.w0 = np.concatenate([Xr.ravel(), np.clip(Ur / self.u_scale, -ulim, ulim).ravel()])
            self.w0[:6] = x_hat
            args: dict[str, np.ndarray | None] = {}
        else:
            args = {"lam_x0": self.lam_x, "lam_g0": self.lam_g}
        sol = self.solver(x0=self.w0, p=par, lbx=self.lbw, ubx=self.ubw, lbg=0.0, ubg=0.0, **args)
        st = self.solver.stats()
        self.stats.steps += 1
        self.stats.iterations += int(st.get("iter_count", 0))
        if not st.get("success", False):
            if "Maximum_Iterations" in str(st.get("return_status", "")):
                self.stats.capped += 1
            else:
                self.stats.failures += 1
        w = np.asarray(sol["x"]).ravel()
        self.w0 = w
        self.lam_x = np.asarray(sol["lam_x"]).ravel()
        self.lam_g = np.asarray(sol["lam_g"]).ravel()
        u = self.u_scale * w[self.nx_w : self.nx_w + 4]
        self.u_last = u
        return u

    def applied(self, u) -> None:
        """Record the applied torques (the next solve starts from the measured state)."""
        self.u_last = np.asarray(u, dtype=float)

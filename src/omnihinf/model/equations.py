r"""State-space model of the four-wheel omnidirectional robot, in both forms.

State ``x = [x, xdot, y, ydot, theta, thetadot]`` (m, m/s, m, m/s, rad, rad/s), input
``u = [u1, u2, u3, u4]``, the motor torques (N m). With ``c = cos x5``, ``s = sin x5``,
the body-frame velocities are

.. math::
    v = c x_2 + s x_4, \qquad v_n = -s x_2 + c x_4 .

Body-frame forces (wheel traction ``f_i = (I/r) u_i``, docs/errata.md):

.. math::
    F_v = \tfrac{I}{r}(u_4 - u_2) - B_v v - C_v\,\sigma(v), \quad
    F_{vn} = \tfrac{I}{r}(u_1 - u_3) - B_{vn} v_n - C_{vn}\,\sigma(v_n)

and the yaw torque ``T = d I/r (u1+u2+u3+u4) - Bw x6 - Cw sigma(x6)``.

``form="rigid"`` (default, physically exact):
``M [xddot, yddot] = R(theta) [F_v, F_vn]``, ``J thetaddot = T``.

``form="paper"`` (the paper's eqs. (6), (11), (16)): Newton's law on the body-frame
components without the rotating-frame terms, which adds ``-x4*x6`` to ``xddot`` and
``+x2*x6`` to ``yddot``; nothing else differs (the printed sign errors of eqs. (23),
(25), (27) are corrected, see docs/errata.md).

``sigma`` is ``sign`` (``friction="sign"``, the plant default) or the smooth
``tanh(v / eps)`` (``friction="tanh"``), used by default for the linearisation.

All functions broadcast over leading dimensions: ``x`` may be ``(6,)`` or ``(N, 6)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, cast

import numpy as np

from omnihinf._validation import as_positive
from omnihinf.errors import ConfigError
from omnihinf.model.params import RobotParams

Form = Literal["rigid", "paper"]
Friction = Literal["sign", "tanh"]

N_STATES = 6
N_INPUTS = 4
#: Indices of the measured states x1, x3, x5 (paper eq. (29)).
MEASURED = (0, 2, 4)
STATE_NAMES = ("x", "xdot", "y", "ydot", "theta", "thetadot")
FORMS = ("rigid", "paper")


def check_form(form: str, name: str = "form") -> Form:
    """Validate a model-form name; returns it."""
    if form not in FORMS:
        raise ConfigError(f"{name}: unknown model form {form!r}; use 'rigid' or 'paper'")
    return cast(Form, form)


def check_friction(friction: str) -> Friction:
    """Validate a Coulomb friction law's name; returns it."""
    if friction not in ("sign", "tanh"):
        raise ConfigError(f"friction: unknown law {friction!r}; use 'sign' or 'tanh'")
    return cast(Friction, friction)


@dataclass(frozen=True)
class OmniModel:
    """The robot's equations ``xdot = f(x) + g(x) u``.

    Parameters
    ----------
    params : RobotParams
        Physical parameters.
    form : {"rigid", "paper"}
        Model form, see the module docstring.
    friction : {"sign", "tanh"}
        Coulomb friction law: exact ``sign`` or smooth ``tanh(v/eps)``.
    eps : float
        Velocity scale of the smooth law, m/s (rad/s for yaw).
    """

    params: RobotParams = field(default_factory=RobotParams)
    form: Form = "rigid"
    friction: Friction = "sign"
    eps: float = 0.01

    def __post_init__(self) -> None:
        check_form(self.form)
        check_friction(self.friction)
        as_positive(self.eps, "eps")

    # ------------------------------------------------------------------ pieces
    def sigma(self, v):
        """Coulomb friction shape: ``sign(v)`` or ``tanh(v / eps)``."""
        if self.friction == "sign":
            return np.sign(v)
        return np.tanh(v / self.eps)

    def dsigma(self, v):
        """Derivative of :meth:`sigma` (0 for ``sign`` away from v = 0)."""
        if self.friction == "sign":
            return np.zeros_like(v)
        t = np.tanh(v / self.eps)
        return (1.0 - t * t) / self.eps

    def body_velocities(self, x):
        """Body-frame velocities ``(v, v_n)`` in m/s (eq. (15))."""
        x = np.asarray(x, dtype=float)
        c, s = np.cos(x[..., 4]), np.sin(x[..., 4])
        return c * x[..., 1] + s * x[..., 3], -s * x[..., 1] + c * x[..., 3]

    def friction_forces(self, x):
        """Body-frame friction ``(F_v, F_vn, T_w)`` (N, N, N m), signs as applied."""
        p = self.params
        v, vn = self.body_velocities(x)
        w = np.asarray(x, dtype=float)[..., 5]
        return (
            -p.Bv * v - p.Cv * self.sigma(v),
            -p.Bvn * vn - p.Cvn * self.sigma(vn),
            -p.Bw * w - p.Cw * self.sigma(w),
        )

    # ------------------------------------------------------------------ f, g
    def f(self, x):
        """Drift ``f(x)`` (units of ``xdot``)."""
        p = self.params
        x = np.asarray(x, dtype=float)
        c, s = np.cos(x[..., 4]), np.sin(x[..., 4])
        Fv, Fvn, Tw = self.friction_forces(x)
        out = np.empty_like(x)
        out[..., 0] = x[..., 1]
        out[..., 1] = (c * Fv - s * Fvn) / p.M
        out[..., 2] = x[..., 3]
        out[..., 3] = (s * Fv + c * Fvn) / p.M
        out[..., 4] = x[..., 5]
        out[..., 5] = Tw / p.J
        if self.form == "paper":
            out[..., 1] -= x[..., 3] * x[..., 5]
            out[..., 3] += x[..., 1] * x[..., 5]
        return out

    def g(self, x):
        """Input matrix ``g(x)``, shape ``(..., 6, 4)`` (units of ``xdot`` per N m).

        Columns are the wheels 1..4 (corrected eqs. (23), (25), (27)).
        """
        p = self.params
        x = np.asarray(x, dtype=float)
        c, s = np.cos(x[..., 4]), np.sin(x[..., 4])
        k = p.I / (p.M * p.r)
        kw = p.d * p.I / (p.J * p.r)
        G = np.zeros(x.shape[:-1] + (N_STATES, N_INPUTS))
        G[..., 1, 0], G[..., 1, 1], G[..., 1, 2], G[..., 1, 3] = -k * s, -k * c, k * s, k * c
        G[..., 3, 0], G[..., 3, 1], G[..., 3, 2], G[..., 3, 3] = k * c, -k * s, -k * c, k * s
        G[..., 5, :] = kw
        return G

    def dynamics(self, x, u):
        """``xdot = f(x) + g(x) u``."""
        u = np.asarray(u, dtype=float)
        return self.f(x) + np.einsum("...ij,...j->...i", self.g(x), u)

    __call__ = dynamics

    def with_params(self, params: RobotParams) -> OmniModel:
        """Same form and friction law, other parameters."""
        return OmniModel(params, self.form, self.friction, self.eps)

    def smooth(self) -> OmniModel:
        """The same model with the smooth ``tanh`` friction law."""
        return OmniModel(self.params, self.form, "tanh", self.eps)

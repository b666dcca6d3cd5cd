r"""The paper's nonlinear H-infinity controller (Sections 3-4).

Every step:

1. linearise the internal model at the present state ``x_hat`` and the last applied
   input ``u*``: ``A = df/dx + sum_i dg_i/dx u*_i``, ``B = g(x_hat)`` (eqs. (32)-(33));
2. solve ``A'P + PA + Q - P((2/r) B B' - (1/rho^2) I) P = 0`` (eq. (52)) for a
   symmetric positive definite ``P``;
3. apply ``u = -(1/r) B' P e`` with ``e = x_hat - x_ref``, heading error wrapped to
   (-pi, pi] (eq. (53)).

Designs (``design=``): ``"continuous"`` is the paper's law above, evaluated at every
sample and held for the period; ``"discrete"`` solves, at the same linearisation, the
game sampled exactly over ``dt`` (:mod:`omnihinf.control.sampled`): the discrete-time
Riccati equation ``P = Q dt + F'P (I + S_d P)^{-1} F`` and ``u = -(2/(r dt)) G'P F_c e``.

Options beyond the paper (all off by default):

``feedforward``
    Adds ``u_ff = pinv(g_d) (dx_ref - f(x_ref))`` restricted to the acceleration rows
    (2, 4, 6): the minimum-norm torques that make the model follow the reference
    exactly (the pseudo-inverse allocates the three body wrenches to four wheels).
``saturate``
    Clips each torque to ``[-u_max, u_max]``.

When a Riccati solve fails, the last good ``P`` is reused and the event counted in
``stats.fallbacks``.

Backends (``backend=``), one class each behind the same public names:
:class:`NumpyHInfController` is the readable reference path, its state (``P``, ``K``,
``u_last``, ``weights``, ``wheel_mask``) plain attributes; :class:`CoreHInfController`
runs the whole step (linearisation, warm-started Newton-Kleinman, its LAPACK-free cold
solve, gain, clip) in the compiled core (:mod:`omnihinf.core`, ``oh_ctrl_step``), its
state the core's struct (reading an attribute copies it out, assigning it takes
effect at the next step). ``HInfController(..., backend=...)`` returns the class the
choice selects: ``"numpy"``, ``"c"`` (``method="newton"`` only), or ``"auto"``
(default: ``"c"`` when the core is built and ``method="newton"``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from omnihinf import core as _c
from omnihinf._backends import arguments
from omnihinf._validation import as_positive
from omnihinf.control.sampled import DEFAULT_DESIGN, check_design, solve_sampled
from omnihinf.control.tuning import HInfWeights, check_bandwidth, design_rho_min, tune
from omnihinf.errors import ConfigError, RiccatiError
from omnihinf.model.angles import state_error
from omnihinf.model.equations import OmniModel
from omnihinf.model.linearisation import linearise
from omnihinf.riccati import NewtonStats, solve_hinf_care

ACCEL_ROWS = (1, 3, 5)
_F64 = np.dtype(np.float64)


@dataclass
class ControllerStats:
    """Counters a run reports (``metrics.json``)."""

    steps: int = 0
    fallbacks: int = 0
    newton: NewtonStats = field(default_factory=NewtonStats)


def feedforward_torque(model: OmniModel, x_ref, dx_ref, mask=None) -> np.ndarray:
    """Minimum-norm torques with ``f(x_ref) + g(x_ref) u = dx_ref`` on rows 2, 4, 6.

    The three acceleration rows ``G`` of ``g`` are mutually orthogonal (squared norms
    ``2 (I/(M r))^2``, ``2 (I/(M r))^2``, ``4 (d I/(J r))^2`` at any heading), so the
    pseudo-inverse is ``G' diag(1/|G_i|^2)`` in closed form.
    """
    rows = list(ACCEL_ROWS)
    need = np.asarray(dx_ref, dtype=float)[rows] - model.f(x_ref)[rows]
    G = model.g(x_ref)[rows, :]
    if mask is not None:  # failed wheels (omnihinf.sim.faults): pseudo-inverse of the rest
        return np.linalg.pinv(G * mask) @ need
    return G.T @ (need / np.einsum("ij,ij->i", G, G))


class HInfController:
    """Nonlinear H-infinity tracking controller.

    Calling ``HInfController(...)`` returns the class of the chosen backend
    (:class:`NumpyHInfController` or :class:`CoreHInfController`, both subclasses). The
    methods here are the NumPy path, which a user's subclass of this class runs.

    Parameters
    ----------
    model : OmniModel
        Internal model (its ``form`` is the controller's ``--model``).
    dt : float
        Control period, s; used by the default tuning and the bandwidth check.
    weights : HInfWeights, optional
        ``Q``, ``r``, ``rho``; by default :func:`omnihinf.control.tuning.tune` of the model's
        parameters and ``dt``.
    method : str
        Riccati backend (``"newton"``: warm-started Newton-Kleinman with a Schur
        fallback; ``"schur"``, ``"scipy"``, ``"slycot"``: cold solve every step).
    feedforward, saturate : bool
        Options beyond the paper (see the module docstring).
    smooth_friction : bool
        Linearise the Coulomb terms through ``tanh`` instead of ``sign``.
    backend : {"auto", "c", "numpy"}
        Implementation of the step (module docstring); ``"c"`` needs
        ``method="newton"`` and the compiled core.
    design : {"discrete", "continuous"}, optional
        ``"continuous"``: the paper's law (52)-(53), held for one period;
        ``"discrete"``: the game sampled over ``dt`` (:mod:`omnihinf.control.sampled`),
        designed for the period the controller really has. Default: the design the
        given ``weights`` were made for, else
        :data:`omnihinf.control.sampled.DEFAULT_DESIGN`.
    """

    name = "hinf"
    #: The backend this class implements (``"numpy"`` or ``"c"``).
    backend = "numpy"
    #: ``None`` (all wheels work) or a (4,) 0/1 array of working wheels
    #: (:meth:`set_wheel_mask`).
    wheel_mask = None
    weights: HInfWeights
    P: np.ndarray | None
    K: np.ndarray | None
    u_last: np.ndarray

    def __new__(cls, *args, **kwargs):
        """Return an instance of the backend's class (module docstring)."""
        if cls is HInfController:
            a = arguments(HInfController.__init__, args, kwargs)
            chosen = resolve_backend(a["backend"], a["method"])
            cls = CoreHInfController if chosen == "c" else NumpyHInfController
        return super().__new__(cls)

    def __init__(
        self,
        model: OmniModel | None = None,
        dt: float = 1e-3,
        weights: HInfWeights | None = None,
        method: str = "newton",
        feedforward: bool = False,
        saturate: bool = False,
        smooth_friction: bool = False,
        backend: str = "auto",
        design: str | None = None,
    ) -> None:
        self.model = model if model is not None else OmniModel()
        self.lin_model = self.model.smooth() if smooth_friction else self.model
        self.dt = as_positive(dt, "dt")
        self.method = method
        if design is None:
            design = weights.design if weights is not None else DEFAULT_DESIGN
        self.design = check_design(design)
        self.feedforward = feedforward
        self.saturate = saturate
        if feedforward:
            self.name = "hinf-ff"
        if resolve_backend(backend, method) == "c" and backend == "c" and self.backend != "c":
            raise ConfigError(
                f"backend: 'c' is CoreHInfController's; {type(self).__name__} runs NumPy "
                "(subclass CoreHInfController to run on the core, or use backend='auto')"
            )
        self.weights = (
            weights
            if weights is not None
            else tune(self.model.params, dt, self.model.form, design=self.design)
        )
        if weights is not None:
            check_rho(self.lin_model, self.weights, self.design, self.dt)
            check_bandwidth(self.lin_model, self.weights, dt, self.design)
        self.reset()

    def reset(self) -> None:
        """Forget the last input and the warm start."""
        self.u_last = np.zeros(4)
        self.P = None
        self.K = None
        self.stats = ControllerStats()

    def set_wheel_mask(self, mask) -> None:
        """Declare failed wheels.

        ``mask[i] = 0`` removes wheel ``i + 1`` (column ``i`` of ``B`` is zeroed in the
        linearisation, so the Riccati equation and the gain use the remaining wheels). ``None`` or
        all ones: every wheel works. The C step applies the same mask (``cfg.mask`` of ``oh_ctrl``).
        """
        if mask is None:
            m = None
        else:
            m = np.asarray(mask, dtype=float)
            if m.shape != (4,) or not np.all((m == 0.0) | (m == 1.0)) or m.sum() < 3:
                raise ConfigError(
                    f"wheel_mask: expected four 0/1 entries with at least three ones, got {mask!r}"
                )
        self.wheel_mask = None if m is None or m.min() == 1.0 else m

    def gain(self, x_hat) -> np.ndarray:
        """Linearise at ``(x_hat, u_last)``, solve (52), return ``K = (1/r) B' P``."""
        w = self.weights
        A, B = linearise(self.lin_model, x_hat, self.u_last)
        if self.wheel_mask is not None:
            B = B * self.wheel_mask
        try:
            if self.design == "discrete":
                P, K = solve_sampled(
                    A, B, w.Q, w.r, w.rho, self.dt, self.method, self.P, self.stats.newton
                )
            else:
                P = solve_hinf_care(
                    A, B, w.Q, w.r, w.rho, method=self.method, P0=self.P, stats=self.stats.newton
                )
                K = (B.T @ P) / w.r
        except (RiccatiError, np.linalg.LinAlgError) as exc:
            if self.P is None:
                raise RiccatiError(f"first Riccati solve failed: {exc}") from exc
            self.stats.fallbacks += 1
            P, K = self.P, cast(np.ndarray, self.K)  # K is set whenever P is
        self.P = P
        self.K = K
        return K

    def step(self, t: float, x_hat, x_ref, dx_ref=None) -> np.ndarray:
        """One control step; returns the motor torques (N m), shape ``(4,)``."""
        x_hat = np.asarray(x_hat, dtype=float)
        K = self.gain(x_hat)
        u = -K @ state_error(x_hat, x_ref)
        return self._finish(u, x_ref, dx_ref, clip=self.saturate)

    def _finish(self, u, x_ref, dx_ref, clip: bool) -> np.ndarray:
        """Add the feed-forward (when on), clip at ``u_max`` (when ``clip``), count."""
        if self.feedforward:
            if dx_ref is None:
                warnings.warn("feedforward needs dx_ref; skipped", stacklevel=3)
            else:
                u = u + feedforward_torque(
                    self.model, np.asarray(x_ref, float), dx_ref, self.wheel_mask
                )
        if clip:
            lim = self.model.params.u_max
            u = np.clip(u, -lim, lim)
        self.stats.steps += 1
        self.u_last = u
        return u

    def applied(self, u) -> None:
        """Tell the controller what the actuators applied (the next linearisation point)."""
        self.u_last = np.asarray(u, dtype=float)

    @property
    def core_buffer(self):
        """The core's controller struct, or ``None``.

        The core's controller struct (:class:`omnihinf.core.CtrlBuffer`) when the whole step runs in
        C (C backend, no feed-forward), else ``None``: the capability the compiled loop
        (:func:`omnihinf.sim.loop.compiled_loop`) uses.
        """
        return None


class NumpyHInfController(HInfController):
    """The H-infinity controller in NumPy (the reference path), as ``backend="numpy"`` builds it.

    Parameters as :class:`HInfController`, whose NumPy step it is (a user's subclass of
    :class:`HInfController` runs it too); ``P``, ``K``, ``u_last``, ``weights`` and
    ``wheel_mask`` are plain attributes.
    """

    backend = "numpy"


class CoreHInfController(HInfController):
    """The H-infinity controller in the compiled core (``oh_ctrl_step``).

    Parameters as :class:`HInfController` (``method="newton"`` only). ``P``, ``K``,
    ``u_last``, ``weights`` and ``wheel_mask`` are the core's: reading one copies it out
    of the struct, assigning one takes effect at the next step.
    """

    backend = "c"

    def __init__(self, *args, **kwargs) -> None:
        a = arguments(HInfController.__init__, args, kwargs)
        resolve_backend("c", a["method"])  # the core is built and runs this method
        self._cb = _c.CtrlBuffer()
        self._cold_seen = 0
        super().__init__(*args, **kwargs)

    @property
    def weights(self) -> HInfWeights:
        """``Q``, ``r``, ``rho`` in use (assigning writes them into the core's configuration)."""
        return self._weights

    @weights.setter
    def weights(self, value: HInfWeights) -> None:
        self._weights = value
        self._cb.configure(
            self.lin_model, value.Q, value.r, value.rho, self._ulim(), self.dt, self.design
        )

    def _ulim(self) -> float:
        """The clip the core applies.

        ``u_max`` when saturating without feed-forward (with feed-forward the clip comes after
        the feed-forward, in Python), else none.
        """
        return self.model.params.u_max if (self.saturate and not self.feedforward) else np.inf

    @property
    def P(self):
        """Last Riccati solution ``P`` (6, 6) (``None`` before the first step)."""
        return None if int(self._cb.factored) < 0 else self._cb.P.copy()

    @P.setter
    def P(self, value) -> None:
        if value is None:
            self._cb.factored[()] = -1
        else:
            self._cb.P[:] = np.asarray(value, dtype=float)
            self._cb.factored[()] = 0

    @property
    def K(self):
        """Last gain ``K = (1/r) B'P`` (4, 6) (``None`` before the first step)."""
        return None if int(self._cb.factored) < 0 else self._cb.K.copy()

    @K.setter
    def K(self, value) -> None:
        if value is not None:
            self._cb.K[:] = value

    @property
    def u_last(self) -> np.ndarray:
        """The last applied input (the next linearisation point), N m."""
        return self._cb.u_last.copy()

    @u_last.setter
    def u_last(self, value) -> None:
        self._cb.u_last[:] = value

    def reset(self) -> None:
        """Forget the last input and the warm start (and the core's counters)."""
        _c._core.ctrl_reset(self._cb.buf)
        self._cb.set_ulim(self._ulim())
        super().reset()
        self._cold_seen = 0

    def set_wheel_mask(self, mask) -> None:
        """Declare failed wheels (:meth:`HInfController.set_wheel_mask`), in the core's ``mask``."""
        super().set_wheel_mask(mask)
        self._cb.mask[:] = 1.0 if self.wheel_mask is None else self.wheel_mask

    def gain(self, x_hat) -> np.ndarray:
        """Linearise at ``(x_hat, u_last)``, solve (52), return ``K = (1/r) B' P``."""
        x_hat = np.ascontiguousarray(x_hat, dtype=float)
        self._check(_c._core.ctrl_gain(self._cb.buf, x_hat), x_hat)
        return self._cb.K.copy()

    def step(self, t: float, x_hat, x_ref, dx_ref=None) -> np.ndarray:
        """One control step; returns the motor torques (N m), shape ``(4,)``."""
        if not (type(x_hat) is np.ndarray and x_hat.dtype is _F64 and x_hat.flags.c_contiguous):
            x_hat = np.ascontiguousarray(x_hat, dtype=float)
        if not (type(x_ref) is np.ndarray and x_ref.dtype is _F64 and x_ref.flags.c_contiguous):
            x_ref = np.ascontiguousarray(x_ref, dtype=float)
        u = np.empty(4)
        self._check(_c._core.ctrl_step(self._cb.buf, x_hat, x_ref, u), x_hat)
        if not self.feedforward:
            self.stats.steps += 1
            return u
        return self._finish(u, x_ref, dx_ref, clip=self.saturate)

    @property
    def core_buffer(self):
        """The core's controller struct (:class:`omnihinf.core.CtrlBuffer`), or ``None``.

        ``None`` with feed-forward (the step then ends in Python); the capability the compiled
        loop (:func:`omnihinf.sim.loop.compiled_loop`) uses.
        """
        return None if self.feedforward else self._cb

    def _check(self, st: int, x_hat) -> None:
        """Book-keeping of one core solve (the counters of the NumPy path)."""
        cb = self._cb
        ns = self.stats.newton
        ns.calls += 1
        if st == _c.ERR_NONFINITE:
            raise ConfigError(f"x_hat, x_ref: not finite ({x_hat!r})")
        cold = cb.counter("cold_solves")
        if cold != self._cold_seen:
            ns.fallbacks += cold - self._cold_seen
            self._cold_seen = cold
        else:
            ns.iterations += cb.counter("last_iters")
        if st == _c.ERR_NO_GAIN:
            raise RiccatiError(
                f"first Riccati solve failed ({self.design} design): no stabilising "
                "solution (rho below its feasible minimum?)"
            )
        if st != _c.OK:
            self.stats.fallbacks += 1


def check_rho(
    model: OmniModel, weights: HInfWeights, design: str = DEFAULT_DESIGN, dt: float = 1e-3
) -> float:
    """Raise :class:`ConfigError` unless ``rho > rho_min``; return ``rho_min``.

    ``rho_min`` is :func:`omnihinf.control.tuning.design_rho_min` of ``(Q, r)`` for the
    design (the discrete one at ``dt``) at the tuning point: ``model`` (the controller's
    linearisation model) at rest. The default tuning, the controller, ``simulate`` and
    ``codegen`` all use this one definition.
    """
    try:
        A, B = linearise(model, np.zeros(6), np.zeros(4))
        rmin = float(design_rho_min(A, B, weights.Q, weights.r, design, dt))
    except RiccatiError as exc:
        raise ConfigError(f"Q, r: no feasible rho ({exc}); weight every state in Q") from None
    if weights.rho <= rmin:
        raise ConfigError(
            f"rho: {weights.rho:.6g} is below the feasible minimum rho_min = "
            f"{rmin:.6g} of the {design} design for this Q and r; use rho > {rmin:.6g} "
            f"(the default is 2 rho_min = {2 * rmin:.6g})"
        )
    return rmin


def resolve_backend(backend: str, method: str = "newton", design: str = DEFAULT_DESIGN) -> str:
    """``"c"`` or ``"numpy"`` for a requested ``backend`` and Riccati ``method``."""
    if backend == "auto":
        return "c" if (_c.HAVE_CORE and method == "newton") else "numpy"
    if backend == "c":
        if not _c.HAVE_CORE:
            raise ConfigError(
                "backend: 'c' needs the compiled core (omnihinf._core), which "
                "is not built here; use 'numpy'"
            )
        if method != "newton":
            raise ConfigError(
                f"backend: 'c' runs method='newton' only, got {method!r}; "
                "use method='newton' or backend='numpy'"
            )
        return "c"
    if backend == "numpy":
        return "numpy"
    raise ConfigError(f"backend: unknown {backend!r}; use 'auto', 'c' or 'numpy'")

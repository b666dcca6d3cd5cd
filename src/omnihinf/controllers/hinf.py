r"""The paper's nonlinear H-infinity controller (Sections 3-4).

Every step:

1. linearise the internal model at the present state ``x_hat`` and the last applied
   input ``u*``: ``A = df/dx + sum_i dg_i/dx u*_i``, ``B = g(x_hat)`` (eqs. (32)-(33));
2. solve ``A'P + PA + Q - P((2/r) B B' - (1/rho^2) I) P = 0`` (eq. (52)) for a
   symmetric positive definite ``P``;
3. apply ``u = -(1/r) B' P e`` with ``e = x_hat - x_ref``, heading error wrapped to
   (-pi, pi] (eq. (53)).

Options beyond the paper (all off by default, so the default is the faithful law):

``feedforward``
    Adds ``u_ff = pinv(g_d) (dx_ref - f(x_ref))`` restricted to the acceleration rows
    (2, 4, 6): the minimum-norm torques that make the model follow the reference
    exactly (the pseudo-inverse allocates the three body wrenches to four wheels).
``saturate``
    Clips each torque to ``[-u_max, u_max]``.

When a Riccati solve fails, the last good ``P`` is reused and the event counted in
``stats.fallbacks``.

Backends (``backend=``): ``"numba"`` runs the whole step (linearisation, warm-started
Newton-Kleinman, gain) in one compiled kernel (:func:`omnihinf._kernels.hinf_step_packed`),
with the Schur cold solve as its fallback; ``"numpy"`` is the readable reference
path; ``"auto"`` (default) picks ``"numba"`` when numba is importable and
``method="newton"``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import _kernels
from ..angles import state_error
from ..errors import ConfigError, RiccatiError
from ..linearisation import linearise
from ..model import OmniModel
from ..riccati import NewtonStats, solve_hinf_care
from ..riccati import rho_min as _rho_min
from ..tuning import HInfWeights, check_bandwidth, tune

ACCEL_ROWS = (1, 3, 5)
_F64 = np.dtype(np.float64)
_C_ULIM = _kernels.C_ULIM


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
    if mask is not None:  # failed wheels (omnihinf.faults): pseudo-inverse of the rest
        return np.linalg.pinv(G * mask) @ need
    return G.T @ (need / np.einsum("ij,ij->i", G, G))


class HInfController:
    """Nonlinear H-infinity tracking controller.

    Parameters
    ----------
    model : OmniModel
        Internal model (its ``form`` is the controller's ``--model``).
    dt : float
        Control period, s; used by the default tuning and the bandwidth check.
    weights : HInfWeights, optional
        ``Q``, ``r``, ``rho``; by default :func:`omnihinf.tuning.tune` of the model's
        parameters and ``dt``.
    method : str
        Riccati backend (``"newton"``: warm-started Newton-Kleinman with a Schur
        fallback; ``"schur"``, ``"scipy"``, ``"slycot"``: cold solve every step).
    feedforward, saturate : bool
        Options beyond the paper (see the module docstring).
    smooth_friction : bool
        Linearise the Coulomb terms through ``tanh`` instead of ``sign``.
    backend : {"auto", "numba", "numpy"}
        Implementation of the step (module docstring); ``"numba"`` needs
        ``method="newton"`` and the ``fast`` extra.
    """

    name = "hinf"
    #: ``None`` (all wheels work) or a (4,) 0/1 array of working wheels
    #: (:meth:`set_wheel_mask`).
    wheel_mask = None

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
    ) -> None:
        self.model = model if model is not None else OmniModel()
        self.lin_model = self.model.smooth() if smooth_friction else self.model
        self.dt = dt
        self.weights = (weights if weights is not None
                        else tune(self.model.params, dt, self.model.form))
        self.method = method
        self.feedforward = feedforward
        self.saturate = saturate
        if feedforward:
            self.name = "hinf-ff"
        if weights is not None:
            check_rho(self.model, self.weights)
            check_bandwidth(self.model, self.weights, dt)
        self.backend = resolve_backend(backend, method)
        self.reset()

    # P and K: plain attributes for the numpy path; the numba step leaves them in its
    # workspace and copies them out on first read (one step's pair at a time)
    _P = None
    _K = None
    _pk_pending = False

    @property
    def P(self):
        """Last Riccati solution ``P`` (6, 6) (``None`` before the first step)."""
        if self._pk_pending:
            self._load_pk()
        return self._P

    @P.setter
    def P(self, value) -> None:
        if self._pk_pending:
            self._load_pk()
        self._P = value

    @property
    def K(self):
        """Last gain ``K = (1/r) B'P`` (4, 6) (``None`` before the first step)."""
        if self._pk_pending:
            self._load_pk()
        return self._K

    @K.setter
    def K(self, value) -> None:
        if self._pk_pending:
            self._load_pk()
        self._K = value

    def _load_pk(self) -> None:
        self._pk_pending = False
        self._P = self._vP.copy()
        self._K = self._vK.copy()

    def reset(self) -> None:
        """Forget the last input and the warm start."""
        self.u_last = np.zeros(4)
        self.P = None
        self.K = None
        self.stats = ControllerStats()
        if self.backend == "numba":
            self._fast_setup()

    def set_wheel_mask(self, mask) -> None:
        """Declare failed wheels: ``mask[i] = 0`` removes wheel ``i + 1`` (column ``i`` of
        ``B`` is zeroed in the linearisation, so the Riccati equation and the gain use
        the remaining wheels). ``None`` or all ones: every wheel works. The compiled
        step applies the same mask (``cfg[C_MASK:]`` of :func:`omnihinf._kernels.hinf_core`)."""
        if mask is None:
            m = None
        else:
            m = np.asarray(mask, dtype=float)
            if m.shape != (4,) or not np.all((m == 0.0) | (m == 1.0)) or m.sum() < 3:
                raise ConfigError(f"wheel_mask: expected four 0/1 entries with at least "
                                  f"three ones, got {mask!r}")
        self.wheel_mask = None if m is None or m.min() == 1.0 else m
        if self.backend == "numba" and getattr(self, "_cfg", None) is not None:
            self._cfg[_kernels.C_MASK:_kernels.C_MASK + 4] = (
                1.0 if self.wheel_mask is None else self.wheel_mask)

    def gain(self, x_hat) -> np.ndarray:
        """Linearise at ``(x_hat, u_last)``, solve (52), return ``K = (1/r) B' P``."""
        if self.backend == "numba":
            x_hat = np.ascontiguousarray(x_hat, dtype=float)
            self._fast_solve(x_hat, x_hat, np.inf)
            return self.K
        w = self.weights
        A, B = linearise(self.lin_model, x_hat, self.u_last)
        if self.wheel_mask is not None:
            B = B * self.wheel_mask
        try:
            P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method=self.method, P0=self.P,
                                stats=self.stats.newton)
        except (RiccatiError, np.linalg.LinAlgError) as exc:
            if self.P is None:
                raise RiccatiError(f"first Riccati solve failed: {exc}") from exc
            self.stats.fallbacks += 1
            P = self.P
        self.P = P
        self.K = (B.T @ P) / w.r
        return self.K

    def step(self, t: float, x_hat, x_ref, dx_ref=None) -> np.ndarray:
        """One control step; returns the motor torques (N m), shape ``(4,)``."""
        if self.backend == "numba":
            return self._fast_step(x_hat, x_ref, dx_ref)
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
                u = u + feedforward_torque(self.model, np.asarray(x_ref, float), dx_ref,
                                           self.wheel_mask)
        if clip:
            lim = self.model.params.u_max
            u = np.clip(u, -lim, lim)
        self.stats.steps += 1
        self.u_last = u
        return u

    def applied(self, u) -> None:
        """Tell the controller what the actuators applied (the next linearisation point)."""
        self.u_last = np.asarray(u, dtype=float)

    # ------------------------------------------------------------ numba backend
    # (additive: the compiled step of omnihinf._kernels; the numpy code above is the
    # reference it is tested against)
    def _fast_setup(self) -> None:
        w = self.weights
        paper, smooth, eps = _kernels.model_flags(self.lin_model)
        # cfg, p, Q and the workspace in one packed array (fewer arguments to dispatch);
        # _cfg, _p, _Q and _work are views into it
        pk = _kernels.make_packed(_kernels.param_vector(self.lin_model.params),
                                  _kernels.make_config(paper, smooth, eps, w.r, w.rho,
                                                       mask=self.wheel_mask), w.Q)
        self._pk = pk
        self._cfg = pk[_kernels.PK_CFG:_kernels.PK_P]
        self._p = pk[_kernels.PK_P:_kernels.PK_W]
        q0 = _kernels.PK_W + _kernels.W_Q
        self._Q = pk[q0:q0 + 36].reshape(6, 6)
        self._work = pk[_kernels.PK_W:_kernels.PK_END]
        self._ulim = self.model.params.u_max if (self.saturate and not self.feedforward) \
            else np.inf
        self._cfg[_C_ULIM] = self._ulim
        self._iwork = _kernels.make_workspace()[1]
        self._iwork[_kernels.I_FACTORED] = -1  # no warm start yet
        self._v = _kernels.views(self._work)
        self._vP, self._vK, self._vu = self._v["P"], self._v["K"], self._v["u"]

    def _fast_solve(self, x_hat: np.ndarray, x_ref, ulim: float) -> np.ndarray:
        """Compiled step; on a Newton failure the Schur cold solve, as the numpy path."""
        # cfg[C_ULIM] holds self._ulim (set in _fast_setup): the kernel's clip only
        # shapes the returned u, which gain() (ulim = inf) does not use
        u_last = self.u_last
        if not u_last.flags.c_contiguous:
            u_last = np.ascontiguousarray(u_last)
        st = _kernels.hinf_step_packed(x_hat, x_ref, u_last, self._pk, self._iwork)
        ns = self.stats.newton
        ns.calls += 1
        if st >= 0:  # OK: st is the number of Newton iterations
            ns.iterations += st
            # P, K stay in the workspace until read (properties above); u is fresh
            self._pk_pending = True
            return self._vu.copy()
        v = self._v
        ns.fallbacks += 1
        w = self.weights
        A, B = v["A"].copy(), v["B"].copy()
        try:
            P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method="schur")
        except (RiccatiError, np.linalg.LinAlgError) as exc:
            if self.P is None:
                raise RiccatiError(f"first Riccati solve failed: {exc}") from exc
            self.stats.fallbacks += 1
            P = self.P
        v["P"][:] = P
        self._iwork[_kernels.I_FACTORED] = 0
        self.P = P.copy()
        self.K = (B.T @ P) / w.r
        u = -self.K @ state_error(x_hat, x_ref)
        return np.clip(u, -ulim, ulim)

    def _fast_step(self, x_hat, x_ref, dx_ref) -> np.ndarray:
        # no conversion for inputs that are already contiguous float64 arrays
        # (dtype identity: a False only costs the conversion)
        if not (type(x_hat) is np.ndarray and x_hat.dtype is _F64 and x_hat.flags.c_contiguous):
            x_hat = np.ascontiguousarray(x_hat, dtype=float)
        if not (type(x_ref) is np.ndarray and x_ref.dtype is _F64 and x_ref.flags.c_contiguous):
            x_ref = np.ascontiguousarray(x_ref, dtype=float)
        u = self._fast_solve(x_hat, x_ref, self._ulim)
        # without feed-forward the kernel already clipped at _ulim (_finish's work inline)
        if not self.feedforward:
            self.stats.steps += 1
            self.u_last = u
            return u
        return self._finish(u, x_ref, dx_ref, clip=self.saturate and self.feedforward)


def check_rho(model: OmniModel, weights: HInfWeights) -> float:
    """Raise :class:`ConfigError` when ``weights.rho`` is not above ``rho_min`` of
    ``(Q, r)`` at the tuning point (the model at rest, linearised with the Coulomb
    slope zero as in :mod:`omnihinf.tuning` and through ``tanh`` as in
    :func:`omnihinf.tuning.check_bandwidth`; the larger of the two); return ``rho_min``."""
    rmin = 0.0
    try:
        for lin in (OmniModel(model.params, model.form, "sign"), model.smooth()):
            A, B = linearise(lin, np.zeros(6), np.zeros(4))
            rmin = max(rmin, float(_rho_min(A, B, weights.Q, weights.r)))
    except RiccatiError as exc:
        raise ConfigError(f"Q, r: no feasible rho ({exc}); weight every state in Q") from None
    if weights.rho <= rmin:
        raise ConfigError(f"rho: {weights.rho:.6g} is below the feasible minimum rho_min = "
                          f"{rmin:.6g} for this Q and r; use rho > {rmin:.6g} "
                          f"(the default is 2 rho_min = {2 * rmin:.6g})")
    return rmin


def resolve_backend(backend: str, method: str = "newton") -> str:
    """``"numba"`` or ``"numpy"`` for a requested ``backend`` and Riccati ``method``."""
    if backend == "auto":
        return "numba" if (_kernels.HAVE_NUMBA and method == "newton") else "numpy"
    if backend == "numba":
        if not _kernels.HAVE_NUMBA:
            raise ConfigError("backend='numba' needs numba: pip install 'omnihinf[fast]'")
        if method != "newton":
            raise ConfigError(f"backend='numba' runs method='newton' only, got {method!r}")
        return "numba"
    if backend == "numpy":
        return "numpy"
    raise ConfigError(f"backend: unknown {backend!r}; use 'auto', 'numba' or 'numpy'")

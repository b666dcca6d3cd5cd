r"""Default weights ``Q``, ``r``, ``rho`` derived from the robot and the sample time.

The paper gives no values for ``Q``, ``r`` and ``rho``. A fixed choice would be fast on a
light robot and sluggish on a heavy one, or too fast for a slow sampling rate. The rule
here makes the same defaults work on any robot:

1. **Target bandwidth** ``omega_c = min(omega_cap, kappa / dt)`` rad/s, with
   ``omega_cap = 60 rad/s`` and ``kappa = 0.06`` (at least ``2 pi / 0.06 = 105`` samples
   per period of the fastest closed-loop mode; 60 rad/s at ``dt = 1 ms``). Without
   feed-forward the faithful law balances friction and inertia with the tracking error
   alone, so the error scales like ``(C/J + accel) / omega_c^2``; 60 rad/s keeps the
   Coulomb-induced heading error of light robots (``Cw/J`` of 2 rad/s^2) below 1e-3.
2. **Normalised weights** ``Q = diag(q_t, q_t/omega_c^2, q_t, q_t/omega_c^2, q_w,
   q_w/omega_c^2)`` with ``q_t = (M r / I)^2`` and ``q_w = (J r / (d I))^2``: each
   axis is weighted by the torque it needs per unit of acceleration, so translation and
   rotation get the same closed-loop speed, and velocity errors are weighted like the
   position errors they turn into within ``1/omega_c`` seconds.
3. **Attenuation** ``rho = margin * rho_min`` (``margin = 2``), ``rho_min`` the smallest
   value with a positive definite solution (the paper's maximum-robustness choice),
   found by :func:`omnihinf.riccati.rho_min`.
4. **Scale.** ``r = 1`` and ``Q`` is scaled until the fastest closed-loop pole of
   ``A - (1/r) B B' P`` (the model linearised at rest, Coulomb slope zero as in the
   paper's Jacobian) has modulus ``omega_c``. Scaling ``Q`` and ``r`` together changes
   nothing once ``rho`` is rescaled, so fixing ``r`` loses no generality.

:func:`check_bandwidth` warns when a user-supplied tuning puts poles faster than
``0.1 / dt`` (ten times past the rule above is not; ``|lambda| dt > 0.1`` is).

**The discrete design** (``design="discrete"``, :mod:`omnihinf.control.sampled`) is
designed for the hold, so it needs no such margin: ``kappa = 1.2``
(:data:`KAPPA_DISCRETE`, ``omega_c = 60`` rad/s down to ``dt = 20 ms``), ``rho_min`` is
the sampled game's (:func:`omnihinf.control.sampled.rho_min_sampled`) and step 4
calibrates the continuous-time equivalents ``log(z) / dt`` of the sampled loop's poles
``z`` of ``F - G K``. A target with ``omega_c dt >`` :data:`MAX_OMEGA_DT` is refused
(:class:`ConfigError`), and :func:`check_bandwidth` warns past it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from omnihinf._validation import as_positive, check_psd
from omnihinf.control.sampled import (
    DEFAULT_DESIGN,
    check_design,
    rho_min_sampled,
    sampled_gain,
    sampled_game,
)
from omnihinf.errors import ConfigError, RiccatiError
from omnihinf.model.equations import OmniModel, check_form
from omnihinf.model.linearisation import linearise
from omnihinf.model.params import RobotParams
from omnihinf.riccati import rho_min as _rho_min
from omnihinf.riccati import solve_hinf_care, solve_hinf_dare

OMEGA_CAP = 60.0
KAPPA = 0.06
MARGIN = 2.0
#: ``|lambda| * dt`` above which :func:`check_bandwidth` warns (continuous design).
FAST_POLE_LIMIT = 0.1
#: ``kappa`` of the discrete design's bandwidth rule ``omega_c = min(omega_cap, kappa / dt)``.
KAPPA_DISCRETE = 1.2
#: Largest ``omega_c dt`` of the discrete design (fastest pole at ``|z| = e^{-1.5}``).
MAX_OMEGA_DT = 1.5


class TuningWarning(UserWarning):
    """Closed-loop poles are too fast for the sample time."""


@dataclass(frozen=True, eq=False)
class HInfWeights:
    """Weights of the Riccati equation (52).

    Attributes
    ----------
    Q : ndarray (6, 6)
        State-error weight, symmetric positive semi-definite (units 1/state^2 times
        the units of ``r u^2``).
    r : float
        Input weight; the law is ``u = -(1/r) B' P e``.
    rho : float
        Attenuation level of the disturbance ``L d~`` (``L = I``).
    omega_c : float
        Target bandwidth the rule aimed at, rad/s (informational; ``nan`` when given
        by the user).
    rho_min : float
        Smallest feasible ``rho`` at the tuning point (``nan`` when not computed).
    source : str
        ``"tune"`` (the default rule) or ``"user"``.
    design : {"continuous", "discrete"}
        The design ``rho_min`` and ``omega_c`` refer to.
    """

    Q: np.ndarray
    r: float
    rho: float
    omega_c: float = float("nan")
    rho_min: float = float("nan")
    source: str = field(default="user")
    design: str = "continuous"

    def __post_init__(self) -> None:
        Q = check_psd(self.Q, "Q")
        if Q.shape != (6, 6):
            raise ConfigError(f"Q: expected a 6x6 matrix, got {Q.shape}")
        object.__setattr__(self, "Q", Q)
        object.__setattr__(self, "r", as_positive(self.r, "r"))
        object.__setattr__(self, "rho", as_positive(self.rho, "rho"))


def target_bandwidth(
    dt: float,
    omega_cap: float = OMEGA_CAP,
    kappa: float | None = None,
    design: str = DEFAULT_DESIGN,
) -> float:
    """``omega_c = min(omega_cap, kappa / dt)`` in rad/s.

    ``kappa`` defaults to :data:`KAPPA` for the continuous design (the held continuous law
    needs many samples per closed-loop period) and to :data:`KAPPA_DISCRETE` for the
    discrete one (designed for the hold, it keeps ``omega_cap`` down to ``dt = 20 ms``).
    """
    dt = as_positive(dt, "dt")
    if kappa is None:
        kappa = KAPPA_DISCRETE if check_design(design) == "discrete" else KAPPA
    return min(omega_cap, kappa / dt)


def normalised_Q(params: RobotParams, omega_c: float) -> np.ndarray:
    """Step 2 of the rule: per-axis torque-normalised weights."""
    qt = (params.M * params.r / params.I) ** 2
    qw = (params.J * params.r / (params.d * params.I)) ** 2
    w2 = omega_c * omega_c
    return np.diag([qt, qt / w2, qt, qt / w2, qw, qw / w2])


def closed_loop_poles(A, B, Q, r, rho, design: str = "continuous", dt: float = 1e-3) -> np.ndarray:
    """Closed-loop poles of the law on the linear model, rad/s.

    ``"continuous"``: eigenvalues of ``A - (1/r) B B' P``; ``"discrete"``: ``log(z) / dt``
    of the eigenvalues ``z`` of ``F - G K`` (:mod:`omnihinf.control.sampled`), the
    continuous-time equivalents of the sampled loop's poles.
    """
    if design == "discrete":
        game = sampled_game(A, B, Q, r, rho, dt)
        P = solve_hinf_dare(game.F, game.Sd, game.Qd, rho, game.Ld, "sda")
        K = sampled_gain(game, B, P, r, dt)
        z = np.linalg.eigvals(game.F - game.Gamma @ B @ K)
        if np.abs(z).max() >= 1.0:
            raise RiccatiError(f"the sampled closed loop is unstable (|z| = {np.abs(z).max():.4f})")
        return np.log(z.astype(complex)) / dt
    P = solve_hinf_care(A, B, Q, r, rho, method="schur")
    return np.linalg.eigvals(A - (B @ B.T @ P) / r)


def design_rho_min(A, B, Q, r, design: str = "continuous", dt: float = 1e-3) -> float:
    """``rho_min`` of ``(Q, r)`` for a design: the one definition every caller uses.

    ``"continuous"``: :func:`omnihinf.riccati.rho_min` of the paper's equation (52);
    ``"discrete"``: :func:`omnihinf.control.sampled.rho_min_sampled` of the game
    sampled at ``dt``.
    """
    if design == "discrete":
        return rho_min_sampled(A, B, Q, r, dt)
    return _rho_min(A, B, Q, r)


@lru_cache(maxsize=64)
def _tune_cached(
    params: RobotParams, dt: float, form: str, margin: float, omega_c: float, design: str
):
    # Coulomb terms enter the tuning linearisation through sign (zero slope), as in the
    # paper's printed Jacobian.
    model = OmniModel(params, check_form(form), "sign")
    A, B = linearise(model, np.zeros(6), np.zeros(4))
    Qn = normalised_Q(params, omega_c)
    r = 1.0
    # Scaling Q and r together by a leaves the gain unchanged when rho^2 scales by 1/a,
    # so r = 1 is kept and the scale of Q is calibrated. The fastest pole grows like
    # scale**(1/4) (double-integrator LQR; q_t b_t^2 = 1, so scale = omega_c^4 is
    # the first guess); each iteration recomputes rho_min for that scale.
    scale = omega_c**4
    rho = rmin = float("nan")
    w = 0.0
    for _ in range(40):
        Q = scale * Qn
        rmin = design_rho_min(A, B, Q, r, design, dt)
        rho = margin * rmin
        w = np.abs(closed_loop_poles(A, B, Q, r, rho, design, dt)).max()
        ratio = omega_c / w
        if abs(ratio - 1.0) < 1e-3:
            break
        scale *= ratio**4
    else:
        raise ConfigError(
            f"omega_c: the bandwidth {omega_c:g} rad/s cannot be reached at dt = {dt:g} s "
            f"with the {design} design (reached {w:.3g} rad/s); lower omega_c or dt"
        )
    return scale * Qn, r, rho, rmin


def tune(
    params: RobotParams,
    dt: float,
    form: str = "rigid",
    margin: float = MARGIN,
    omega_c: float | None = None,
    design: str = DEFAULT_DESIGN,
) -> HInfWeights:
    """Default weights for ``params`` sampled at ``dt`` (see the module docstring).

    Parameters
    ----------
    params : RobotParams
    dt : float
        Control period, s.
    form : {"rigid", "paper"}
        Model form used for the tuning linearisation (at rest both forms coincide).
    margin : float
        ``rho = margin * rho_min``; must be > 1.
    omega_c : float, optional
        Override the target bandwidth (rad/s).
    design : {"discrete", "continuous"}
        The controller design the weights are for (:mod:`omnihinf.control.sampled`):
        its closed-loop poles and its ``rho_min`` (:func:`design_rho_min`).

    Raises
    ------
    ConfigError
        ``omega_c`` above what the design can reach at ``dt`` (``omega_c dt`` above
        :data:`MAX_OMEGA_DT` for the discrete design, where the fastest pole would sit
        beyond the sample rate's reach).
    """
    dt = as_positive(dt, "dt")
    design = check_design(design)
    margin = as_positive(margin, "margin")
    if margin <= 1.0:
        raise ConfigError(f"margin: must be > 1 so that rho > rho_min, got {margin}")
    w = target_bandwidth(dt, design=design) if omega_c is None else as_positive(omega_c, "omega_c")
    if design == "discrete" and w * dt > MAX_OMEGA_DT:
        raise ConfigError(
            f"omega_c: {w:g} rad/s is infeasible at dt = {dt:g} s for the discrete design "
            f"(omega_c dt = {w * dt:.3g} > {MAX_OMEGA_DT:g}); use omega_c <= "
            f"{MAX_OMEGA_DT / dt:.3g} rad/s or a shorter dt"
        )
    Q, r, rho, rmin = _tune_cached(params, float(dt), form, float(margin), float(w), design)
    return HInfWeights(Q.copy(), r, rho, omega_c=w, rho_min=rmin, source="tune", design=design)


def check_bandwidth(
    model: OmniModel, weights: HInfWeights, dt: float, design: str = DEFAULT_DESIGN
) -> float:
    """Warn (``TuningWarning``) when the closed loop is too fast for ``dt``; return ``|lambda| dt``.

    ``model`` is the controller's linearisation model, taken at rest (the tuning point).
    ``"continuous"``: when ``max |lambda| dt >`` :data:`FAST_POLE_LIMIT` (the held
    continuous law detunes); ``"discrete"``: when it exceeds :data:`MAX_OMEGA_DT`.
    """
    A, B = linearise(model, np.zeros(6), np.zeros(4))
    limit = MAX_OMEGA_DT if design == "discrete" else FAST_POLE_LIMIT
    try:
        lam = np.abs(closed_loop_poles(A, B, weights.Q, weights.r, weights.rho, design, dt)).max()
    except RiccatiError as exc:
        warnings.warn(
            f"the {design} design at dt = {dt:g} s has no stable closed loop at rest ({exc}); "
            "increase r or rho, or reduce dt",
            TuningWarning,
            stacklevel=3,
        )
        return float("inf")
    prod = float(lam * dt)
    if prod > limit:
        warnings.warn(
            f"closed-loop poles up to {lam:.3g} rad/s are too fast for dt = {dt:g} s "
            f"(|lambda| dt = {prod:.2f} > {limit}); increase r or reduce dt",
            TuningWarning,
            stacklevel=3,
        )
    return prod


#: Keys of the ``[controller]`` table of a params TOML.
CONTROLLER_KEYS = ("Q", "r", "rho")


def controller_table(path) -> dict:
    """The ``[controller]`` table of a params TOML (``{}`` when absent).

    Keys: ``Q`` (six diagonal values or a 6x6 list of lists), ``r``, ``rho``; unknown
    keys are an error naming the nearest valid one.
    """
    from pathlib import Path

    from omnihinf._suggest import nearest
    from omnihinf.model.params import read_toml

    path = Path(path)
    data = read_toml(path)
    table = data.get("controller", {})
    if not isinstance(table, dict):
        raise ConfigError(
            f"{path}: 'controller' must be a table [controller] with keys "
            f"{', '.join(CONTROLLER_KEYS)}"
        )
    for k in table:
        if k not in CONTROLLER_KEYS:
            near = nearest(str(k), CONTROLLER_KEYS)
            hint = f"; did you mean {near!r}?" if near else ""
            raise ConfigError(
                f"{path}: [controller] unknown key {k!r}{hint} (valid keys: "
                f"{', '.join(CONTROLLER_KEYS)})"
            )
    return dict(table)


def user_weights(
    params: RobotParams,
    dt: float,
    form: str = "rigid",
    Q=None,
    r: float | None = None,
    rho: float | None = None,
    design: str = DEFAULT_DESIGN,
) -> HInfWeights | None:
    """Weights with the user's ``Q`` (6 diagonal values or 6x6), ``r`` and ``rho``.

    Entries left ``None`` keep the default tuning (:func:`tune`); when ``Q`` or ``r``
    is given without ``rho``, ``rho = MARGIN * rho_min`` of the new ``Q``, ``r``.
    Returns ``None`` when nothing is given. ``rho <= rho_min`` is refused by the
    controller (:func:`omnihinf.control.hinf.check_rho`). ``design`` is the controller
    design the weights are for: its default tuning and its ``rho_min``
    (:func:`design_rho_min`).

    Raises
    ------
    ConfigError
        ``Q`` not 6 values / 6x6, not symmetric positive semi-definite, ``r <= 0``,
        ``rho <= 0``.
    """
    if Q is None and r is None and rho is None:
        return None
    base = tune(params, dt, form, design=design)
    if Q is not None:
        from omnihinf._validation import as_array

        Qa = as_array(Q, "Q")
        if Qa.shape == (6,):
            if np.any(Qa < 0):
                raise ConfigError(
                    "Q: diagonal entries must be >= 0 (positive "
                    "semi-definite); use non-negative weights"
                )
            Qa = np.diag(Qa)
        elif Qa.shape != (6, 6):
            raise ConfigError(
                f"Q: expected 6 diagonal values or a 6x6 matrix, got shape {Qa.shape}"
            )
        Q = check_psd(Qa, "Q")
    else:
        Q = base.Q
    r = base.r if r is None else as_positive(r, "r")
    if rho is None:
        if Q is base.Q and r == base.r:
            rho = base.rho
        else:
            model = OmniModel(params, check_form(form), "sign")
            A, B = linearise(model, np.zeros(6), np.zeros(4))
            try:
                rho = MARGIN * design_rho_min(A, B, Q, r, design, dt)
            except RiccatiError as exc:  # nothing stabilises
                raise ConfigError(
                    f"Q, r: no feasible rho ({exc}); weight every state in Q"
                ) from None
    else:
        rho = as_positive(rho, "rho")
    return HInfWeights(Q, r, rho, source="user", design=design)

r"""Time-optimal references from waypoints under the robot's torque limits.

A route is a list of waypoints ``(x, y)`` or ``(x, y, theta)`` (m, m, rad). :func:`plan`
turns it into a timed reference in three steps.

**Path.** A C2 cubic spline ``q(s) = (x, y, theta)(s)`` (``scipy.interpolate.CubicSpline``,
natural end conditions) through every waypoint, over the cumulative chord length
``s`` (m). With ``heading="given"`` the headings are unwrapped and the chord counts the
turn as the wheels' travel, ``ds = sqrt(dx^2 + dy^2 + (d dtheta)^2)`` (``d`` the wheel's
distance from the centre), so a turn on the spot is a segment of its own; with
``"tangent"`` the heading at each waypoint is the direction of the xy spline there
(unwrapped, then interpolated like the other coordinates, so the path stays C2) and
``ds`` is the xy chord; ``"fixed"`` keeps the first waypoint's heading (0 without a
``theta`` column).

**Inverse dynamics.** The model ``xdot = f(x) + g(x) u``
(:class:`~omnihinf.model.equations.OmniModel`)
gives the accelerations ``qdd = f_a(q, qd) + G(q) u`` on its rows 2, 4, 6, with ``G``
``3 x 4``. Four wheels for three coordinates leave one torque pattern,
``(1, -1, 1, -1)``, that moves nothing; the torques a motion needs are taken as the
minimum-norm solution

.. math:: u = G^+ (\ddot q - f_a(q, \dot q)),

which is also what the H-infinity controller and its feed-forward apply (both lie in
the range of ``G'``). Along the path ``qd = q' sdot`` and ``qdd = q' sddot + q'' sdot^2``.
For ``sdot > 0`` the drift is, per coordinate, Coulomb friction (its sign fixed by the
direction of ``q'``), viscous friction (linear in ``sdot``) and, in the ``paper`` form,
terms quadratic in ``sdot``: ``f_a = c_0 + c_1 sdot + c_2 sdot^2``. The three
coefficients are recovered exactly from ``f`` at three positive ``sdot`` (a fourth
checks the fit), so

.. math:: u = a(s) \ddot s + b(s) \dot s^2 + c(s) + v(s) \dot s, \quad
    a = G^+ q', \ b = G^+ (q'' - c_2), \ c = -G^+ c_0, \ v = -G^+ c_1 .

**Time parameterisation.** toppra (TOPP-RA, reachability analysis on a grid over ``s``)
needs constraints linear in ``sddot`` and ``x = sdot^2``. All of them are, except the
viscous term ``v sqrt(x)``: it is bounded on both sides by lines in ``x``, the tangent
of ``sqrt`` at ``x_0`` (above) and its chord to the speed bound ``x_max(s)`` (below),
so each torque row ``|u_i| <= m u_max`` is enforced for every ``sdot`` the line bounds
admit (conservative). A first pass uses ``x_0 = x_max``, the following ones the
previous pass's profile (tight where the robot actually drives). The speed limits are
bounds on ``x`` (``|q'_xy|^2 x <= v_max^2``, ``theta'^2 x <= w_max^2``), the
acceleration limits rows on ``(sddot, x)``: ``|xy acceleration| <= a_max`` by an
inscribed 16-gon, ``|thetaddot| <= alpha_max``. The margin ``m`` (``torque_margin``)
leaves to the controller the rest of ``u_max``, for what the grid and the
parameterisation do not see: the torque between grid points, friction signs that
switch between them, and the feedback that corrects tracking errors. The
parameterisation starts and ends at rest (``sdot = 0``).

Within a grid interval ``sddot`` is constant (``x`` linear in ``s``), so the timing is
exact: ``t_{i+1} - t_i = 2 ds / (sdot_i + sdot_{i+1})``; waypoints are grid points,
reached at their own times.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from omnihinf._validation import as_array
from omnihinf.errors import ConfigError
from omnihinf.io import read_csv_columns
from omnihinf.model.equations import OmniModel, check_form
from omnihinf.model.params import RobotParams
from omnihinf.planning.result import (
    ACCEL_ROWS,
    Plan,
    PlanLimits,
    PlannedReference,
    _state,
    inverse_dynamics,
)

__all__ = [
    "HEADINGS",
    "Plan",
    "PlanLimits",
    "PlannedReference",
    "have_toppra",
    "inverse_dynamics",
    "path_coefficients",
    "plan",
    "read_route",
]

HEADINGS = ("tangent", "given", "fixed")
#: ``sdot`` values (path-speed units) at which the drift's polynomial is fitted / checked;
#: powers of two scale the velocities exactly, so every friction sign is the same in each
_SIGMA_FIT = (0.5, 1.0, 2.0)
_SIGMA_CHECK = 4.0
_POLYGON = 16
_X_CAP = 1e8
_U_FREE = 1e9
#: the path acceleration ramps in (start) and out (end) over this time, s, in steps
_RAMP_TIME = 0.04
_RAMP_STEPS = 8
#: first-pass tangent points of the viscous bound, fractions of the speed bound
_FIRST_TANGENTS = (1.0, 1 / 16, 1 / 256, 1e-4)


def have_toppra() -> bool:
    """Whether the optional dependency ``toppra`` (extra ``plan``) imports."""
    try:
        import toppra  # noqa: F401
    except ImportError:
        return False
    return True


def _toppra():
    import logging

    from omnihinf.errors import require

    toppra = require("toppra", "plan", "plan")
    require("toppra.algorithm", "plan", "plan")
    require("toppra.constraint", "plan", "plan")

    logging.getLogger("toppra").setLevel(logging.ERROR)
    return toppra


# ---------------------------------------------------------------------------- routes
def read_route(path: str | Path) -> np.ndarray:
    """Read a route CSV: header with ``x,y`` and optionally ``theta`` (m, m, rad).

    Lines starting with ``#`` and blank lines are skipped. Returns ``(N, 2)`` or
    ``(N, 3)``; the content is checked by :func:`plan`.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"waypoints: file not found: {path}")
    cols, data = read_csv_columns(
        path,
        ("x", "y"),
        ("theta",),
        header_of="x,y[,theta] and >= 2 rows",
        contains="x,y (and optionally theta)",
        not_finite="; give finite coordinates",
    )
    return np.asarray(data, dtype=float).reshape(len(data), len(cols))


def _check_waypoints(waypoints) -> np.ndarray:
    if isinstance(waypoints, (str, Path)):
        waypoints = read_route(waypoints)
    wp = as_array(waypoints, "waypoints")
    if wp.ndim != 2 or wp.shape[1] not in (2, 3):
        raise ConfigError(
            f"waypoints: expected shape (N, 2) or (N, 3) for x, y[, theta], got {wp.shape}"
        )
    if wp.shape[0] < 2:
        raise ConfigError(f"waypoints: {wp.shape[0]} point(s); a route needs at least 2")
    return wp


def _headings(wp: np.ndarray, heading: str | None, d: float):
    """Headings at the waypoints (unwrapped) and the chord-length knots ``s``."""
    if heading is None:
        heading = "given" if wp.shape[1] == 3 else "tangent"
    if heading not in HEADINGS:
        raise ConfigError(f"heading: unknown mode {heading!r}; use tangent, given or fixed")
    if heading == "given" and wp.shape[1] != 3:
        raise ConfigError(
            "heading: 'given' needs a theta column in the waypoints; add one or "
            "use tangent or fixed"
        )
    xy = wp[:, :2]
    dxy = np.hypot(*np.diff(xy, axis=0).T)
    if heading == "given":
        th = np.unwrap(wp[:, 2])
        ds = np.sqrt(dxy**2 + (d * np.diff(th)) ** 2)
    else:
        ds = dxy
    scale = max(1.0, float(np.abs(xy).max()))
    bad = np.flatnonzero(ds <= 1e-12 * scale)
    if bad.size:
        k = int(bad[0])
        what = "pose" if heading == "given" else "position"
        raise ConfigError(
            f"waypoints: points {k} and {k + 1} (0-based) have the same {what}; "
            "remove the repeated point"
        )
    s = np.concatenate([[0.0], np.cumsum(ds)])
    if heading == "given":
        return heading, s, th
    if heading == "fixed":
        th0 = float(wp[0, 2]) if wp.shape[1] == 3 else 0.0
        return heading, s, np.full(len(s), th0)
    spl = CubicSpline(s, xy, bc_type="natural")
    tan = spl(s, 1)
    return heading, s, np.unwrap(np.arctan2(tan[:, 1], tan[:, 0]))


# ------------------------------------------------------------------ inverse dynamics
def path_coefficients(model: OmniModel, q, dq, ddq):
    r"""Coefficients of ``u = a sddot + b sdot^2 + c + v sdot`` along a path (``sdot > 0``).

    ``q, dq, ddq`` (shape ``(N, 3)``) are the path and its first two derivatives in
    ``s``. Returns ``(a, b, c, v)``, each ``(N, 4)`` (N m per unit of ``sddot``,
    ``sdot^2``, 1, ``sdot``).
    """
    rows = list(ACCEL_ROWS)
    sig = np.asarray(_SIGMA_FIT)
    fs = np.stack([model.f(_state(q, k * dq))[:, rows] for k in sig])  # (3, N, 3)
    coef = np.linalg.solve(np.vander(sig, 3, increasing=True), fs.reshape(3, -1))
    c0, c1, c2 = (cc.reshape(fs.shape[1:]) for cc in coef)
    check = model.f(_state(q, _SIGMA_CHECK * dq))[:, rows]
    fit = c0 + c1 * _SIGMA_CHECK + c2 * _SIGMA_CHECK**2
    if not np.allclose(fit, check, rtol=1e-8, atol=1e-9 * (1.0 + np.abs(check).max())):
        raise ConfigError(
            "model: the drift along the path is not quadratic in the path "
            "speed; plan() supports OmniModel's friction laws 'sign'"
        )
    G = model.g(_state(q, dq))[:, rows, :]
    if not np.allclose(G, model.g(_state(q, 2.0 * dq))[:, rows, :]):
        raise ConfigError("model: g(x) depends on the velocity; plan() needs g(q)")
    P = np.linalg.pinv(G)  # (N, 4, 3)
    mv = lambda M, y: np.einsum("nij,nj->ni", M, y)  # noqa: E731
    return mv(P, dq), mv(P, ddq - c2), -mv(P, c0), -mv(P, c1)


# ------------------------------------------------------------------ toppra
def _grid(s_knots: np.ndarray, n_grid: int) -> np.ndarray:
    """Grid over ``s``: about ``n_grid`` intervals, >= 8 per segment, every knot on it."""
    L = s_knots[-1]
    pieces = []
    for a, b in zip(s_knots[:-1], s_knots[1:]):
        n = max(8, int(math.ceil(n_grid * (b - a) / L)))
        seg = np.linspace(a, b, n + 1)[:-1]
        seg[0] = a  # the knot itself, exactly
        pieces.append(seg)
    return np.concatenate(pieces + [s_knots[-1:]])


def _line_bounds(x0, xm):
    """``sqrt(x) <= at + bt x`` (tangent at ``x0``), ``sqrt(x) >= bc x`` on ``[0, xm]``."""
    r0 = np.sqrt(x0)
    return 0.5 * r0, 0.5 / r0, 1.0 / np.sqrt(xm)


def _constraint(ta, a, b, c, F, g, xbound, grid, ubound=None):
    """A toppra linear constraint from precomputed collocation coefficients."""
    base: Any = ta.constraint.LinearConstraint

    class _Pre(base):
        def __init__(self):
            super().__init__()
            self.identical = F is not None
            self.set_discretization_type(
                ta.constraint.DiscretizationType.Interpolation
                if a is not None
                else ta.constraint.DiscretizationType.Collocation
            )

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            if a is None:
                return None, None, None, None, None, ubound, xbound
            return ta.constraint.canlinear_colloc_to_interpolate(
                a, b, c, F, g, None, None, gridpoints, identical=True
            )

    return _Pre()


def _toppra_pass(ta, path, prob, ulim, x0, ubound=None):
    """One TOPP-RA solve; returns ``x = sdot^2`` on the grid or ``None`` (infeasible)."""
    a, b, c, v = prob.coefs
    grid, xmax, lim, q1, q2 = prob.grid, prob.xmax, prob.lim, prob.q1, prob.q2
    at, bt, bc = _line_bounds(np.maximum(x0, 1e-9 * xmax), xmax)
    vp = v >= 0
    up_a = np.where(vp, v * at[:, None], 0.0)
    up_b = np.where(vp, v * bt[:, None], v * bc[:, None])
    lo_a = np.where(vp, 0.0, v * at[:, None])
    lo_b = np.where(vp, v * bc[:, None], v * bt[:, None])
    F = np.diag([1.0] * 4 + [-1.0] * 4)
    cons = [
        _constraint(
            ta,
            np.hstack([a, a]),
            np.hstack([b + up_b, b + lo_b]),
            np.hstack([c + up_a, c + lo_a]),
            F,
            np.full(8, ulim),
            None,
            grid,
        ),
        _constraint(
            ta,
            None,
            None,
            None,
            None,
            None,
            np.stack([np.zeros_like(xmax), xmax], axis=1),
            grid,
            ubound,
        ),
    ]
    if lim.amax is not None:
        ang = 2 * np.pi * np.arange(_POLYGON) / _POLYGON
        Fa = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        cons.append(
            _constraint(
                ta,
                q1[:, :2],
                q2[:, :2],
                np.zeros_like(q1[:, :2]),
                Fa,
                np.full(_POLYGON, lim.amax * np.cos(np.pi / _POLYGON)),
                None,
                grid,
            )
        )
    if lim.alphamax is not None:
        cons.append(
            _constraint(
                ta,
                q1[:, 2:],
                q2[:, 2:],
                np.zeros_like(q1[:, 2:]),
                np.array([[1.0], [-1.0]]),
                np.full(2, lim.alphamax),
                None,
                grid,
            )
        )
    algo = ta.algorithm.TOPPRA(cons, path, gridpoints=grid, solver_wrapper="seidel")
    out = algo.compute_parameterization(0.0, 0.0)
    sd = out[1]
    if sd is None:
        return None
    return np.maximum(sd, 0.0) ** 2


def _durations(grid, x):
    sd = np.sqrt(x)
    return np.concatenate([[0.0], np.cumsum(2.0 * np.diff(grid) / (sd[:-1] + sd[1:]))])


def plan(
    waypoints,
    params: RobotParams | None = None,
    *,
    vmax: float = 1.0,
    wmax: float = 2.0,
    amax: float | None = None,
    alphamax: float | None = None,
    torque_margin: float = 0.8,
    heading: str | None = None,
    form: str = "rigid",
    n_grid: int = 400,
    passes: int = 3,
    name: str = "plan",
) -> Plan:
    """Plan a time-optimal reference through ``waypoints`` (module docstring: the method).

    Parameters
    ----------
    waypoints : array_like (N, 2) or (N, 3), or str / Path
        ``x, y[, theta]`` in m, m, rad (headings wrapped or not), or a route CSV
        (:func:`read_route`).
    params : RobotParams, optional
        The robot (default :class:`RobotParams()`).
    vmax, wmax : float
        Speed limits, m/s and rad/s.
    amax, alphamax : float or None
        Acceleration limits, m/s^2 and rad/s^2 (``None``: torques only).
    torque_margin : float
        Fraction of ``u_max`` each motor may use in the plan, in (0, 1].
    heading : {"tangent", "given", "fixed"} or None
        Heading mode (``None``: ``given`` with a theta column, else ``tangent``).
    form : {"rigid", "paper"}
        Model form of the inverse dynamics (Coulomb friction by ``sign``).
    n_grid : int
        Approximate number of grid intervals over the path (>= 8 per segment).
    passes : int
        toppra passes (the viscous bound re-linearised at the previous profile).
    name : str
        The reference's name.

    Returns
    -------
    Plan

    Raises
    ------
    ConfigError
        Bad waypoints or limits, or a route the motors cannot drive.
    """
    ta = _toppra()
    lim = PlanLimits(vmax, wmax, amax, alphamax, torque_margin)
    params = params if params is not None else RobotParams()
    if not isinstance(params, RobotParams):
        raise ConfigError(f"params: expected RobotParams, got {type(params).__name__}")
    if int(n_grid) < 8 or int(passes) < 2:
        raise ConfigError("n_grid: must be >= 8 and passes >= 2")
    model = OmniModel(params, form=check_form(form), friction="sign")
    wp = _check_waypoints(waypoints)
    heading, s_knots, th = _headings(wp, heading, params.d)
    q_knots = np.column_stack([wp[:, :2], th])
    spline = CubicSpline(s_knots, q_knots, bc_type="natural")
    ulim = lim.torque_margin * params.u_max
    tpath = _geometric_path(ta, spline, s_knots)
    grid = _grid(s_knots, int(n_grid))
    # pass 1 on the regular grid (its initial and final path accelerations set the end
    # ramps), then passes on the grid refined at the ends, the viscous bound
    # re-linearised at the previous profile each time
    prob = _Problem(model, spline, grid, lim)
    _check_start(prob.coefs[2], ulim, grid, s_knots, params.u_max, lim.torque_margin)
    grid, x, durations = _passes(ta, tpath, model, spline, grid, lim, prob, ulim, int(passes))
    x[0] = x[-1] = 0.0
    t_grid = _durations(grid, x)
    kidx = np.searchsorted(grid, s_knots)
    ref = PlannedReference(name, spline, grid, x, t_grid)
    return Plan(
        waypoints=q_knots,
        s_waypoints=s_knots,
        t_waypoints=t_grid[kidx],
        reference=ref,
        model=model,
        limits=lim,
        heading=heading,
        passes=durations,
    )


def _passes(ta, tpath, model, spline, grid, lim, prob, ulim: float, passes: int):
    """``(grid, x, durations)``: the first toppra pass, then ``passes - 1`` on the ramped grid.

    The first pass runs on the regular grid, from the fastest tangent point of
    :data:`_FIRST_TANGENTS` that solves; later passes re-linearise the viscous bound at the
    previous profile ``x = sdot^2`` and stop early once the duration stops falling.
    """
    x, durations = None, []
    for shrink in _FIRST_TANGENTS:  # tangent points from high to low speed
        x = _toppra_pass(ta, tpath, prob, ulim, prob.xmax * shrink)
        if x is not None:
            durations.append(float(_durations(grid, x)[-1]))
            break
    if x is None:
        raise ConfigError(
            "waypoints: toppra found no timing within the limits (the route "
            "may need more torque than torque_margin * u_max allows); "
            "raise torque_margin or u_max, or lower the friction"
        )
    sdd = np.diff(x) / (2.0 * np.diff(grid))
    fine, ub = _ramped_grid(grid, sdd[0], sdd[-1], _RAMP_TIME, _RAMP_STEPS)
    x = np.interp(fine, grid, x)
    grid, prob = fine, _Problem(model, spline, fine, lim)
    for k in range(passes - 1):
        xn = _toppra_pass(ta, tpath, prob, ulim, x, ub)
        if xn is None:
            if k == 0:
                raise ConfigError(
                    "waypoints: toppra found no timing with the start and stop "
                    "ramps; raise torque_margin or lower the limits"
                )
            break
        T = float(_durations(grid, xn)[-1])
        if k > 0 and T > durations[-1]:
            break
        x = xn
        durations.append(T)
    return grid, x, durations


class _Problem:
    """Path samples, torque coefficients and speed bounds on one grid."""

    def __init__(self, model, spline, grid, lim) -> None:
        self.grid, self.lim = grid, lim
        q, self.q1, self.q2 = spline(grid), spline(grid, 1), spline(grid, 2)
        self.coefs = path_coefficients(model, q, self.q1, self.q2)
        with np.errstate(divide="ignore"):
            xmax = np.minimum(
                lim.vmax**2 / np.sum(self.q1[:, :2] ** 2, axis=1), lim.wmax**2 / self.q1[:, 2] ** 2
            )
        self.xmax = np.minimum(xmax, _X_CAP)


def _ramped_grid(grid, a0, a1, tau, k):
    """Refine the grid's ends so that the path acceleration ramps in over about ``tau`` s.

    A linear ramp ``sddot = a0 t / tau`` from rest reaches ``s = a0 t^3 / (6 tau)``;
    extra grid points sit there at ``t = j tau / k`` and the ``j``-th interval's
    ``sddot`` is bounded by ``j a0 / k`` (the end likewise with ``a1``), so the path
    acceleration rises in ``k`` steps instead of jumping. Returns ``(grid, ubound)``.
    """
    L = grid[-1]
    tj = tau * np.arange(1, k) / k
    head = max(a0, 0.0) * tj**3 / (6.0 * tau)
    tail = L - max(-a1, 0.0) * tj**3 / (6.0 * tau)
    head = head[(head > 1e-9 * L) & (head < 0.5 * grid[1])]
    tail = tail[(L - tail > 1e-9 * L) & (tail > grid[-2] + 0.5 * (L - grid[-2]))]
    fine = np.union1d(grid, np.concatenate([head, tail]))
    n = len(fine) - 1
    ub = np.tile([-_U_FREE, _U_FREE], (n + 1, 1))
    nh, nt = len(head), len(tail)
    ub[:nh, 1] = max(a0, 0.0) * np.arange(1, nh + 1) / k
    ub[n - nt : n, 0] = min(a1, 0.0) * np.arange(nt, 0, -1) / k
    return fine, ub


def _check_start(c, ulim, grid, s_knots, u_max, margin):
    """At ``sdot -> 0`` the torque is the Coulomb term ``c``: it must fit the limit."""
    need = np.abs(c).max(axis=1)
    bad = np.flatnonzero(need > ulim)
    if bad.size:
        i = int(bad[0])
        k = int(np.searchsorted(s_knots, grid[i], side="right") - 1)
        raise ConfigError(
            f"waypoints: the motors cannot start the robot at s = {grid[i]:.3g} m (segment "
            f"{k}): Coulomb friction needs {need[i]:.3g} N m per motor, more than "
            f"torque_margin * u_max = {margin:g} * {u_max:g} = {ulim:.3g} N m; raise "
            "torque_margin or u_max, or lower the friction"
        )


def _geometric_path(ta, spline, s_knots):
    base: Any = ta.interpolator.AbstractGeometricPath

    class _Path(base):
        def __call__(self, path_positions, order=0):
            return spline(path_positions, order)

        @property
        def dof(self):
            return 3

        @property
        def path_interval(self):
            return np.array([s_knots[0], s_knots[-1]])

        @property
        def waypoints(self):
            return s_knots, spline(s_knots)

    return _Path()

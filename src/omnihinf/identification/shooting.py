r"""Open-loop prediction of logged windows, batched over windows and parameter sets.

Each log segment is cut into windows of ``window`` seconds. A window ``w`` starts from
its own state ``x0_w`` and is integrated open loop with the logged torques held (zero
order) on a uniform grid ``t_w0 + k h``; the predicted pose at a sample time is the
linear interpolation of the grid (the grid step ``h`` is the smallest median sample
period, so for uniform logs the interpolation is exact). The model is
:class:`~omnihinf.model.equations.OmniModel` with the Coulomb law
``sigma(v) = sign(v)`` (``eps = 0``, the law of the project's plants) or the smooth
``tanh(v / eps)``.

The integration is the compiled core's RK4 (``omnihinf._core.rk4_batch``, one model
block per row) when it is built, else a vectorised NumPy RK4 of the same equations.
"""

from __future__ import annotations

import numpy as np

from omnihinf.identification.logs import PoseLog
from omnihinf.model.params import RobotParams

#: Fields of :class:`RobotParams` in the order of a parameter row.
ROW_FIELDS = ("M", "J", "r", "d", "I", "Bv", "Bvn", "Bw", "Cv", "Cvn", "Cw")
#: Largest RK4 substep, s.
MAX_SUBSTEP = 1e-3


def params_row(p: RobotParams) -> np.ndarray:
    """The fields :data:`ROW_FIELDS` of ``p`` as a vector."""
    return np.array([getattr(p, k) for k in ROW_FIELDS], dtype=float)


def velocity_estimate(seg: PoseLog, span: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Savitzky-Golay (cubic, ``span`` s) velocities and accelerations of the poses.

    Returns ``(vel, acc)``, each ``(K, 3)`` in world frame (m/s, rad/s; m/s^2, rad/s^2).
    """
    from scipy.signal import savgol_filter

    dt = seg.dt
    n = max(7, int(round(span / dt)) | 1)
    if n > seg.n:
        n = seg.n if seg.n % 2 else seg.n - 1
    order = min(3, n - 1)
    vel = savgol_filter(seg.pose, n, order, deriv=1, delta=dt, axis=0)
    acc = savgol_filter(seg.pose, n, order, deriv=2, delta=dt, axis=0)
    return vel, acc


class Windows:
    """The windows of a set of segments and their batched open-loop prediction.

    Parameters
    ----------
    segments : list of PoseLog
        Gap-free segments.
    window : float
        Window length, s (a segment shorter than that is one window).
    form : {"rigid", "paper"}
        Model form.
    eps : float
        Velocity scale of the smooth friction law, m/s (rad/s for yaw); 0: ``sign``.
    rate : float
        Largest friction stiffness ``C / (M eps)`` expected, 1/s (sets the substeps).
    """

    def __init__(
        self, segments: list[PoseLog], window: float, form: str, eps: float, rate: float = 0.0
    ) -> None:
        self.form, self.eps = form, float(eps)
        self.h = min(s.dt for s in segments)
        # RK4 substeps: at most MAX_SUBSTEP, and h * rate <= 2 for the friction's stiffness
        sub = max(self.h / MAX_SUBSTEP, self.h * rate / 2.0)
        self.substeps = max(1, int(np.ceil(sub - 1e-9)))
        starts: list[tuple[PoseLog, int, int]] = []
        meas, ws, tq, x0 = [], [], [], []
        #: (segment index, first sample) of every window
        self.origin: list[tuple[int, int]] = []
        spans = []
        for si, seg in enumerate(segments):
            vel = seg.vel if seg.vel is not None else velocity_estimate(seg)[0]
            nwin = max(1, int(round(seg.duration / window)))
            edges = np.linspace(0, seg.n, nwin + 1).astype(int)
            for a, b in zip(edges[:-1], edges[1:], strict=True):
                if b - a < 3:
                    continue
                w = len(starts)
                starts.append((seg, a, b))
                self.origin.append((si, a))
                meas.append(seg.pose[a:b])
                ws.append(np.full(b - a, w))
                tq.append(seg.t[a:b] - seg.t[a])
                spans.append(seg.t[b - 1] - seg.t[a])
                x0.append([seg.pose[a, 0], vel[a, 0], seg.pose[a, 1], vel[a, 1]])
                x0[-1] += [seg.pose[a, 2], vel[a, 2]]
        self.nwin = len(starts)
        self.meas = np.concatenate(meas)
        self.ws = np.concatenate(ws)
        tau = np.concatenate(tq)
        self.nsteps = int(np.ceil(max(spans) / self.h - 1e-9)) + 1
        q = tau / self.h
        self.kk = np.minimum(np.floor(q).astype(int), self.nsteps - 1)
        self.fr = q - self.kk
        self.x0 = np.array(x0, dtype=float)
        # zero-order-hold torque of every grid interval (midpoint rule)
        self.U = np.empty((self.nsteps, self.nwin, 4))
        g = (np.arange(self.nsteps) + 0.5) * self.h
        for w, (seg, a, b) in enumerate(starts):
            j = np.searchsorted(seg.t[a:b] - seg.t[a], g, side="right") - 1
            self.U[:, w] = seg.u[a + np.clip(j, 0, b - a - 1)]
        self.bounds = [(a, b) for _, a, b in starts]
        self._tiled: dict[int, np.ndarray] = {}

    @property
    def n_samples(self) -> int:
        """Samples over every window."""
        return int(self.meas.shape[0])

    def _u(self, nb: int) -> np.ndarray:
        if nb not in self._tiled:
            self._tiled = {nb: np.ascontiguousarray(np.tile(self.U, (1, nb, 1)))}
        return self._tiled[nb]

    def predict(self, rows: np.ndarray, X0: np.ndarray) -> np.ndarray:
        """Predicted poses ``(nb, S, 3)`` for ``nb`` parameter rows.

        ``rows`` is ``(nb, 11)`` (:data:`ROW_FIELDS`), ``X0`` is ``(nb, nwin, 6)``.
        """
        nb = rows.shape[0]
        B = nb * self.nwin
        X = np.ascontiguousarray(X0.reshape(B, 6), dtype=float)
        U = self._u(nb)
        traj = np.empty((self.nsteps + 1, B, 3))
        traj[0] = X[:, [0, 2, 4]]
        step = self._stepper(rows)
        for k in range(self.nsteps):
            X = step(X, U[k])
            traj[k + 1] = X[:, [0, 2, 4]]
        idx = np.arange(nb)[:, None] * self.nwin + self.ws[None, :]
        f = self.fr[None, :, None]
        kk = self.kk[None, :]
        return (1.0 - f) * traj[kk, idx] + f * traj[kk + 1, idx]

    def _block(self, _c, row: np.ndarray) -> np.ndarray:
        # the oh_model block written directly (a trial row may leave the physical range)
        v = np.zeros(_c.LAYOUT["model_size"] // 8)
        for name, val in zip(ROW_FIELDS, row, strict=True):
            v[_c.MODEL_FIELDS.index(name)] = val
        v[_c.MODEL_FIELDS.index("eps")] = self.eps if self.eps > 0 else 1.0
        v[_c.MODEL_FIELDS.index("paper")] = 1.0 if self.form == "paper" else 0.0
        v[_c.MODEL_FIELDS.index("smooth")] = 1.0 if self.eps > 0 else 0.0
        _c._core.model_derive(v)
        return v

    def _stepper(self, rows: np.ndarray):
        from omnihinf import core as _c

        nb = rows.shape[0]
        h, sub = self.h, self.substeps
        if _c.HAVE_CORE:
            blocks = [self._block(_c, row) for row in rows]
            M = np.ascontiguousarray(np.repeat(np.array(blocks), self.nwin, axis=0))
            out = np.empty((nb * self.nwin, 6))

            def step_c(X, U):
                _c._core.rk4_batch(M, X, U, h, sub, out)
                return out.copy()

            return step_c
        P = np.repeat(rows, self.nwin, axis=0)

        def step_np(X, U):
            return rk4_numpy(X, U, P, h, sub, self.form, self.eps)

        return step_np


def deriv_numpy(X, U, P, form: str, eps: float) -> np.ndarray:
    """``xdot`` of the model for rows of states ``X``, torques ``U``, parameters ``P``."""
    M, J, r, d, I_, Bv, Bvn, Bw, Cv, Cvn, Cw = P.T
    k = I_ / r

    def sigma(v):
        return np.sign(v) if eps == 0 else np.tanh(v / eps)

    c, s = np.cos(X[:, 4]), np.sin(X[:, 4])
    v, vn, w = c * X[:, 1] + s * X[:, 3], -s * X[:, 1] + c * X[:, 3], X[:, 5]
    Fv = k * (U[:, 3] - U[:, 1]) - Bv * v - Cv * sigma(v)
    Fvn = k * (U[:, 0] - U[:, 2]) - Bvn * vn - Cvn * sigma(vn)
    T = d * k * U.sum(axis=1) - Bw * w - Cw * sigma(w)
    out = np.empty_like(X)
    out[:, 0], out[:, 2], out[:, 4] = X[:, 1], X[:, 3], w
    out[:, 1] = (c * Fv - s * Fvn) / M
    out[:, 3] = (s * Fv + c * Fvn) / M
    out[:, 5] = T / J
    if form == "paper":
        out[:, 1] -= X[:, 3] * w
        out[:, 3] += X[:, 1] * w
    return out


def rk4_numpy(X, U, P, dt: float, substeps: int, form: str, eps: float) -> np.ndarray:
    """``substeps`` classical RK4 steps of :func:`deriv_numpy` over ``dt`` (torques held)."""
    h = dt / substeps
    for _ in range(substeps):
        k1 = deriv_numpy(X, U, P, form, eps)
        k2 = deriv_numpy(X + 0.5 * h * k1, U, P, form, eps)
        k3 = deriv_numpy(X + 0.5 * h * k2, U, P, form, eps)
        k4 = deriv_numpy(X + h * k3, U, P, form, eps)
        X = X + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return X

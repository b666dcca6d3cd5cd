r"""Batch (Monte-Carlo) simulation: ``N`` independent robots advanced together.

Every robot ``n`` is the closed loop of :func:`omnihinf.simulation.simulate` with an
:class:`~omnihinf.controllers.HInfController` (internal model ``ctrl_models[n]``) and
an :class:`~omnihinf.plants.AnalyticPlant` (``plant_models[n]``, RK4), state feedback
or (``estimator="hinf"``) the H-infinity Kalman filter on noisy measurements, its own
initial state, actuator limit, disturbance level and seeds. Each period

.. math::
    u^{(n)}_k = \operatorname{clip}\big(-\tfrac{1}{r} B_n' P_n e^{(n)}_k,\ \pm u^{(n)}_{max}\big),
    \qquad x^{(n)}_{k+1} = \mathrm{RK4}\big(f_n, g_n, x^{(n)}_k, u^{(n)}_k,
    a^{(n)}_k\big)

with the disturbance acceleration ``a = [0, F_x/M, 0, F_y/M, 0, T_z/J]``,
``F = std * N(0, 1)`` drawn from robot ``n``'s own generator ``default_rng(seed_n)``.

The whole time loop runs in one compiled kernel (:func:`omnihinf._kernels.loop_serial`,
or :func:`~omnihinf._kernels.loop_parallel` with ``prange`` over robots when ``N`` is
large enough): the reference is sampled once up front, every robot's workspace is
preallocated and nothing is allocated inside the loop. Python only draws the random
numbers (in chunks of steps, from the same generators and in the same order as
``simulate``) and runs the Schur cold solves: the first step of every robot (no warm
start) and any Newton failure stop that robot, Python solves, and the kernel resumes
it. Each robot runs the same code as one robot alone, so the results are identical,
bit for bit, to running the robots one by one through ``simulate`` (which takes the
same compiled loop, :func:`compiled_loop`; ``tests/test_batch.py``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from . import _kernels as _k
from .angles import state_error
from .errors import ConfigError, RiccatiError
from .model import OmniModel
from .riccati import solve_hinf_care
from .trajectories import Reference
from .tuning import HInfWeights, tune

#: Robots from which the batch uses the ``prange`` kernel (below: the serial one).
PARALLEL_MIN = 4
#: Random draws per robot and chunk are limited to about this many steps x robots.
CHUNK_ROBOT_STEPS = 500_000


@dataclass
class BatchResult:
    """Outcome of :func:`simulate_batch`.

    Attributes
    ----------
    t : (K,) s.
    x, u : (N, K, 6), (N, K, 4) or None
        States and applied torques per robot and step (``store=True`` only).
    x_hat : (N, K, 6) or None
        Filter estimates (``store=True`` with an estimator only).
    x_final : (N, 6)
        States at ``t_K``.
    rmse : (N, 6)
        Root-mean-square tracking error per robot and state (heading wrapped), the
        same number as :func:`omnihinf.metrics.rmse` of the stored arrays.
    newton_iterations, newton_fallbacks, fallbacks : (N,) int
        Controller counters per robot (as ``HInfController.stats``).
    wall_s : float
        Wall time of the stepping loop, s (setup excluded, see ``info``).
    robot_steps_per_s : float
        ``N K / wall_s``.
    diverged_at : (N,) int
        Step at which each robot's state stopped being finite, -1 if it did not
        (``on_diverge="record"``; such a robot's ``rmse`` row is NaN).
    """

    t: np.ndarray
    x: np.ndarray | None
    u: np.ndarray | None
    x_final: np.ndarray
    rmse: np.ndarray
    newton_iterations: np.ndarray
    newton_fallbacks: np.ndarray
    fallbacks: np.ndarray
    wall_s: float
    robot_steps_per_s: float
    info: dict = field(default_factory=dict)
    x_hat: np.ndarray | None = None
    diverged_at: np.ndarray | None = None


def _per_robot(value, n: int, name: str) -> list:
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ConfigError(f"{name}: need {n} entries, got {len(value)}")
        return list(value)
    return [value] * n


class _Loop:
    """Arrays of the loop kernels for ``n`` robots and ``K`` steps (see
    :func:`omnihinf._kernels.loop_serial` for the layout)."""

    def __init__(self, n: int, K: int, x_ref: np.ndarray, store_x: bool, store_all: bool,
                 timing: bool, substeps: int, dt: float) -> None:
        self.n, self.K, self.dt = n, K, float(dt)
        self.Xref = np.ascontiguousarray(x_ref, dtype=float)
        self.X = np.zeros((n, 6))
        self.XH = np.zeros((n, 6))
        self.Ulast = np.zeros((n, 4))
        self.Pp = np.zeros((n, _k.NP))
        self.Flags = np.zeros((n, 3))
        self.Lim = np.full(n, np.inf)
        self.Ext0 = np.zeros((n, 6))
        self.Dist = np.zeros((n, 3))
        self.SStd = np.zeros((n, 3))
        self.FW = np.zeros((n, _k.F_END))
        self.FC = np.zeros((n, _k.G_END))
        self.FI = np.zeros((n, _k.FI_END), dtype=np.int64)
        self.Scr = np.zeros((n, _k.SC_END))
        self.Kpos = np.zeros(n, dtype=np.int64)
        self.Flag = np.zeros(n, dtype=np.int64)
        self.Iters = np.zeros(n, dtype=np.int64)
        self.Sq = np.zeros((n, 6))
        ks, ka = (K if store_x else 0), (K if store_all else 0)
        self.Xs, self.Us = np.empty((n, ks, 6)), np.empty((n, ks, 4))
        self.Xhs, self.Ucs = np.empty((n, ka, 6)), np.empty((n, ka, 4))
        self.Ys = np.full((n, ka, 3), np.nan)
        self.Cyc = np.zeros((n, ka if timing else 0), dtype=np.int64)
        self.opts = np.zeros(_k.O_END, dtype=np.int64)
        self.opts[_k.O_STORE_X] = int(store_x)
        self.opts[_k.O_STORE_ALL] = int(store_all)
        self.opts[_k.O_TIMING] = int(timing)
        self.opts[_k.O_SUBSTEPS] = int(substeps)
        self.DNoise = np.zeros((n, 0, 3))
        self.SNoise = np.zeros((n, 0, 3))

    def set_controller(self, Pc, Cfg, Qs, Work, IWork) -> None:
        """Controller arrays (may be views of a controller's own workspace)."""
        self.Pc, self.Cfg, self.Qs, self.Work, self.IWork = Pc, Cfg, Qs, Work, IWork

    def set_plants(self, models: Sequence[OmniModel]) -> None:
        """Parameter vectors and ``[paper, smooth, eps]`` of the plant models."""
        self.Pp[:] = np.stack([_k.param_vector(m.params) for m in models])
        self.Flags[:] = [[float(a), float(b), c] for a, b, c in map(_k.model_flags, models)]

    def run(self, k_end: int, k_noise: int, parallel: bool) -> None:
        """One kernel call: every robot from ``Kpos`` towards ``k_end``."""
        fn = _k.loop_parallel if parallel else _k.loop_serial
        fn(k_end, k_noise, self.opts, self.dt, self.X, self.XH, self.Ulast, self.Xref,
           self.Pc, self.Cfg, self.Qs, self.Work, self.IWork, self.Pp, self.Flags, self.Lim,
           self.Ext0, self.Dist, self.DNoise, self.SStd, self.SNoise, self.FW, self.FC,
           self.FI, self.Scr, self.Kpos, self.Flag, self.Iters, self.Sq, self.Xs, self.Us,
           self.Xhs, self.Ucs, self.Ys, self.Cyc)


def _chunk_ends(K: int, chunk: int) -> list[int]:
    """Step ranges of the kernel calls: first the single cold step, then ``chunk`` steps."""
    ends = [1] + list(range(1 + chunk, K, chunk)) + [K]
    return sorted(set(e for e in ends if 1 <= e <= K))


def _drive(lp: _Loop, ends: Sequence[int], draw: Callable[[int, int], None],
           cold: Callable[[int, int], None], parallel: bool,
           after: Callable[[int, float], None] | None = None,
           diverged: np.ndarray | None = None) -> None:
    """Run the kernel over the chunks ``[previous end, end)``; ``draw(k0, m)`` fills the
    noise of the chunk, ``cold(i, k)`` solves robot ``i`` at step ``k`` (and sets its
    input), ``after(end, wall)`` runs after each chunk. A robot whose state stops being
    finite raises :class:`_Diverged`, or, with ``diverged`` (an (N,) int array, -1 for
    running), gets its step recorded there and is not advanced any further."""
    k0 = 0
    perf = time.perf_counter
    for k1 in ends:
        draw(k0, k1 - k0)
        t0 = perf()
        while True:
            lp.run(k1, k0, parallel)
            flag = lp.Flag
            if (flag == _k.RUN).all():
                break
            div = np.flatnonzero(flag == _k.DIVERGED)
            if div.size:
                if diverged is None:
                    raise _Diverged(div, int(lp.Kpos[div[0]]))
                diverged[div] = lp.Kpos[div]
                lp.Kpos[div] = ends[-1]  # the kernel skips a robot at the last step
                lp.Flag[div] = _k.RUN
                continue
            for i in np.flatnonzero(flag == _k.COLD):
                cold(int(i), int(lp.Kpos[i]))
                lp.Flag[i] = _k.RESUME
        if after is not None:
            after(k1, perf() - t0)
        k0 = k1


class _Diverged(Exception):
    def __init__(self, robots, k: int) -> None:
        super().__init__(k)
        self.robots, self.k = robots, k


def _cold_solve(x_hat, xref, work, iwork, w, ulim: float, cache: dict | None):
    """The cold-solve branch of ``HInfController`` (same arithmetic): Schur solve at the
    ``A, B`` the kernel wrote, or the last good ``P`` when it fails.

    Returns ``(u, K, failed)``; writes ``P`` and ``K`` into ``work`` and marks the LU
    factors invalid. Raises :class:`RiccatiError` when there is no good ``P`` yet.
    """
    v = _k.views(work)
    A, B = v["A"].copy(), v["B"].copy()
    key = None
    P = None
    if cache is not None:
        key = (A.tobytes(), B.tobytes(), w.Q.tobytes(), w.r, w.rho)
        P = cache.get(key)
    failed = False
    if P is None:
        try:
            P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method="schur")
            if cache is not None and len(cache) < 64:
                cache[key] = P
        except (RiccatiError, np.linalg.LinAlgError) as exc:
            # the kernel restored the last good P unless there was none yet
            if iwork[_k.I_FACTORED] < 0:
                raise RiccatiError(f"first Riccati solve failed: {exc}") from exc
            failed = True
            P = v["P"].copy()
    v["P"][:] = P
    iwork[_k.I_FACTORED] = 0
    Kg = (B.T @ P) / w.r
    v["K"][:] = Kg
    u = np.clip(-Kg @ state_error(x_hat, xref), -ulim, ulim)
    v["u"][:] = u
    return u, Kg, failed


def simulate_batch(
    reference: Reference,
    plant_models: Sequence[OmniModel] | OmniModel,
    ctrl_models: Sequence[OmniModel] | OmniModel | None = None,
    n: int | None = None,
    dt: float = 1e-3,
    duration: float | None = None,
    x0=None,
    actuator_limit=None,
    disturbance_std=None,
    seeds=None,
    weights: Sequence[HInfWeights] | HInfWeights | None = None,
    substeps: int = 4,
    store: bool = True,
    threads: int | None = None,
    estimator: str | None = None,
    noise=None,
    sensor_seeds=None,
    theta: float | None = None,
    on_diverge: str = "raise",
) -> BatchResult:
    """Run ``N`` closed loops together; robot ``n`` equals ``simulate`` of its set-up.

    Parameters
    ----------
    reference : Reference
        The path every robot follows.
    plant_models : OmniModel or sequence of N
        Plant of each robot (parameter samples go here).
    ctrl_models : OmniModel or sequence of N, optional
        Controller model of each robot (default: the nominal ``OmniModel()`` in the
        plant's form, i.e. a robust-control Monte-Carlo study). The filter, if any,
        uses the same model.
    n : int, optional
        Number of robots when every per-robot argument is a single value.
    dt, duration, substeps
        As :func:`omnihinf.simulation.simulate` and :class:`AnalyticPlant`.
    x0 : (6,) or (N, 6), optional
        Initial states (default: at rest on the reference's initial pose).
    actuator_limit : float, (N,) or None
        Torque clip of each plant, N m (``None``: none).
    disturbance_std : (3,) or (N, 3), optional
        Random body-force standard deviations ``(Fx, Fy, Tz)``.
    seeds : int or (N,) ints, optional
        Disturbance generator seeds (default ``0, 1, ..., N-1``).
    weights : HInfWeights or sequence, optional
        Controller weights (default: :func:`omnihinf.tuning.tune` of each controller
        model, computed once per distinct model).
    store : bool
        Keep the ``(N, K, .)`` state and torque histories (memory ``N K 80`` bytes,
        ``N K 128`` with an estimator).
    threads : int, optional
        numba threads for the robot loop (default: numba's setting).
    estimator : {None, "none", "hinf"}
        ``"hinf"``: each controller acts on the estimate of its own H-infinity Kalman
        filter (:func:`omnihinf.estimators.make_estimator` of the controller model,
        numba backend) fed by a :class:`~omnihinf.sensors.Sensor`.
    noise : (2,) or (N, 2), optional
        Sensor ``(position std m, heading std rad)`` (default
        :data:`omnihinf.estimators.DEFAULT_NOISE`).
    sensor_seeds : int or (N,) ints, optional
        Sensor generator seeds (default ``1000 + n``).
    theta : float, optional
        Filter ``theta`` (default :data:`omnihinf.estimators.DEFAULT_THETA`).
    on_diverge : {"raise", "record"}
        A robot whose state stops being finite: raise :class:`ConfigError`, or record
        it (``BatchResult.diverged_at``, its ``rmse`` row NaN) and go on with the others
        (Monte-Carlo studies, :mod:`omnihinf.montecarlo`).

    Returns
    -------
    BatchResult
    """
    if not _k.HAVE_NUMBA:
        raise ConfigError("simulate_batch needs numba: pip install 'omnihinf[fast]'")
    if on_diverge not in ("raise", "record"):
        raise ConfigError(f"on_diverge: unknown {on_diverge!r}; use 'raise' or 'record'")
    if isinstance(plant_models, OmniModel):
        if n is None:
            raise ConfigError("simulate_batch: give n, or one plant model per robot")
        plants = [plant_models] * n
    else:
        plants = list(plant_models)
        n = len(plants)
    if n < 1:
        raise ConfigError("simulate_batch: need at least one robot")
    if ctrl_models is None:
        ctrl_models = [OmniModel(form=p.form) for p in plants]
    ctrls = _per_robot(ctrl_models, n, "ctrl_models")
    if dt <= 0:
        raise ConfigError(f"dt: must be > 0, got {dt}")
    if estimator not in (None, "none", "hinf"):
        raise ConfigError(f"estimator: {estimator!r} is not batched; use None or 'hinf'")
    use_filter = estimator == "hinf"
    duration = reference.duration if duration is None else float(duration)
    K = int(round(duration / dt))
    if K < 1:
        raise ConfigError(f"--dt: {dt:g} s is longer than the run ({duration:g} s); reduce dt")
    if threads is not None:
        import numba

        numba.set_num_threads(int(threads))

    t_setup = time.perf_counter()
    t = np.arange(K) * dt
    x_ref, _dx_ref = reference.sample(t)
    lp = _Loop(n, K, x_ref, store_x=store, store_all=store and use_filter, timing=False,
               substeps=substeps, dt=dt)
    # ---------------------------------------------------------------- controller set-up
    if weights is None:
        cache: dict = {}
        ws = []
        for m in ctrls:
            key = (m.params, m.form)
            if key not in cache:
                cache[key] = tune(m.params, dt, m.form)
            ws.append(cache[key])
    else:
        ws = _per_robot(weights, n, "weights")
    Cfg = np.stack([_k.make_config(*_k.model_flags(m), w.r, w.rho)
                    for m, w in zip(ctrls, ws, strict=True)])
    Pc = np.stack([_k.param_vector(m.params) for m in ctrls])
    Qs = np.ascontiguousarray(np.stack([w.Q for w in ws]), dtype=float)
    Work, IWork = _k.make_workspace(n)
    IWork[:, _k.I_FACTORED] = -1
    lp.set_controller(Pc, Cfg, Qs, Work, IWork)
    # ---------------------------------------------------------------- plant set-up
    lp.set_plants(plants)
    if actuator_limit is not None:
        lp.Lim[:] = np.broadcast_to(np.asarray(actuator_limit, dtype=float), (n,))
    lp.X[:] = reference.initial_state() if x0 is None else np.asarray(x0, dtype=float)
    if seeds is None:
        seeds = np.arange(n)
    seeds = np.broadcast_to(np.asarray(seeds), (n,))
    chunk = int(max(1, min(1000, CHUNK_ROBOT_STEPS // n)))
    rngs = srngs = None
    if disturbance_std is not None:
        lp.Dist[:] = np.broadcast_to(np.asarray(disturbance_std, dtype=float), (n, 3))
        lp.opts[_k.O_DIST] = 1
        rngs = [np.random.default_rng(int(s)) for s in seeds]
    # ---------------------------------------------------------------- filter set-up
    if use_filter:
        from .estimators import DEFAULT_NOISE, DEFAULT_THETA, make_estimator
        from .sensors import Sensor

        noise_n = np.broadcast_to(np.asarray(DEFAULT_NOISE if noise is None else noise,
                                             dtype=float), (n, 2))
        sseeds = np.broadcast_to(np.asarray(1000 + np.arange(n) if sensor_seeds is None
                                            else sensor_seeds), (n,))
        th = DEFAULT_THETA if theta is None else float(theta)
        fcache: dict = {}
        srngs = []
        for i in range(n):
            sensor = Sensor(noise_n[i, 0], noise_n[i, 1], seed=int(sseeds[i]))
            lp.SStd[i] = sensor.std
            srngs.append(sensor.rng)
            key = (ctrls[i].params, ctrls[i].form, tuple(noise_n[i]))
            if key not in fcache:
                f = make_estimator("hinf", ctrls[i], dt, tuple(noise_n[i]), theta=th)
                if not _filter_eligible(f):
                    raise ConfigError("estimator: the batched filter needs numba and the "
                                      "default H-infinity KF set-up")
                fcache[key] = f
            f = fcache[key]
            f.reset(lp.X[i].copy())
            lp.FC[i] = _filter_config(f)
            _filter_load(lp, i, f)
        lp.opts[_k.O_SENSOR] = lp.opts[_k.O_FILTER] = 1

    def draw(k0: int, m: int) -> None:
        if rngs is not None:
            lp.DNoise = np.ascontiguousarray(
                np.stack([g.standard_normal((m, 3)) for g in rngs], axis=0))
        if srngs is not None:
            lp.SNoise = np.ascontiguousarray(
                np.stack([g.standard_normal((m, 3)) for g in srngs], axis=0))

    n_nfb = np.zeros(n, dtype=np.int64)
    n_fb = np.zeros(n, dtype=np.int64)
    cold_cache: dict = {}

    def cold(i: int, k: int) -> None:
        n_nfb[i] += 1
        try:
            _u, _K, failed = _cold_solve(lp.XH[i], x_ref[k], Work[i], IWork[i], ws[i],
                                         Cfg[i, _k.C_ULIM], cold_cache)
        except RiccatiError as exc:
            raise RiccatiError(f"robot {i}: {exc}") from exc
        n_fb[i] += int(failed)

    setup_s = time.perf_counter() - t_setup
    parallel = n >= PARALLEL_MIN and _threads() > 1
    t0 = time.perf_counter()
    div_at = np.full(n, -1, dtype=np.int64) if on_diverge == "record" else None
    try:
        _drive(lp, _chunk_ends(K, chunk), draw, cold, parallel, diverged=div_at)
    except _Diverged as d:
        raise ConfigError(f"simulation diverged at t = {t[d.k]:.3f} s for robot(s) "
                          f"{d.robots[:5].tolist()} (state not finite)") from None
    wall = time.perf_counter() - t0
    rmse = np.sqrt(lp.Sq / K)
    if div_at is None:
        div_at = np.full(n, -1, dtype=np.int64)
    rmse[div_at >= 0] = np.nan
    return BatchResult(
        t=t, x=lp.Xs if store else None, u=lp.Us if store else None,
        x_final=lp.X.copy(), rmse=rmse, newton_iterations=lp.Iters.copy(),
        newton_fallbacks=n_nfb, fallbacks=n_fb, wall_s=wall,
        robot_steps_per_s=n * K / wall if wall > 0 else float("inf"),
        info={"n": n, "steps": K, "dt": dt, "setup_s": setup_s, "reference": reference.name,
              "threads": _threads(), "parallel": parallel, "chunk": chunk,
              "estimator": "hinf" if use_filter else "none"},
        x_hat=lp.Xhs if (store and use_filter) else None,
        diverged_at=div_at,
    )


def _threads() -> int:
    import numba

    return int(numba.get_num_threads())


# ------------------------------------------------------------------ filter <-> kernel
def _filter_eligible(f) -> bool:
    """Whether the compiled loop can run filter ``f`` (the H-infinity KF, numba
    backend, default measurement ``C`` with the heading wrapped, theta reduction)."""
    from .estimators import HInfKalmanFilter
    from .sensors import C

    return (type(f) is HInfKalmanFilter and f.backend == "numba"
            and f.on_infeasible == "reduce" and f.wrap_index == 2
            and isinstance(f.model, OmniModel) and f.C.shape == (3, 6)
            and bool(np.array_equal(f.C, C)))


def _filter_config(f) -> np.ndarray:
    return _k.filter_config(f.Q, f.W, f.CtRiC, f.R_inv, f.model, float(f.theta), f.dt,
                            f.discretisation == "zoh", f.prediction == "extended",
                            f.substeps)


def _filter_load(lp: _Loop, i: int, f) -> None:
    """Copy filter ``f``'s present estimate and covariance into robot ``i``'s state."""
    v = _k.filter_views_py(lp.FW[i])
    v["x"][:] = f.x
    v["P"][:] = np.asarray(f.P, float)


def _filter_store(lp: _Loop, i: int, f) -> None:
    """Write robot ``i``'s filter state back into ``f`` (as after the Python loop)."""
    fw, fi = lp.FW[i], lp.FI[i]
    v = _k.filter_views_py(fw)
    f.x = v["x"].copy()
    f.P = v["P"].copy()
    f.x_prior, f.P_prior = f.x, f.P
    f.x_post = v["x_post"].copy()
    f.P_post = v["P_post"].copy()
    f.K = v["K"].copy()
    f.y = v["nu"].copy()
    f.F = v["F"].copy()
    f.stats.updates += int(fi[_k.FI_UPD])
    f.stats.predicts += int(fi[_k.FI_PRED])
    f.stats.theta_reductions += int(fi[_k.FI_RED])
    if fi[_k.FI_UPD] > 0:
        f.theta_used = float(fw[_k.F_THU])
        if f.theta > 0:
            f.theta_max = f.theta_bound(v["P_prior"].copy())


# ------------------------------------------------------------------ one robot
def compiled_loop(reference: Reference, controller, plant, dt: float, K: int,
                  x_ref: np.ndarray, x0: np.ndarray, sensor=None, estimator=None,
                  actuator_limit: float | None = None, dist=None, rng=None,
                  progress: Callable[[int, int], None] | None = None, timing: bool = True):
    """The loop of :func:`omnihinf.simulation.simulate` in the compiled kernel, or
    ``None`` when the set-up is not one it runs.

    It runs an :class:`~omnihinf.plants.AnalyticPlant` on the numba RK4 backend, an
    :class:`~omnihinf.controllers.HInfController` on the numba backend without
    feedforward, no sensor or a :class:`~omnihinf.sensors.Sensor`, and no estimator or
    the H-infinity KF on its numba backend (:func:`_filter_eligible`). The caller has
    reset the controller, plant, sensor and estimator; they are left as the Python
    loop leaves them (state, counters, last ``P``, ``K``, input, generators).

    Returns
    -------
    tuple or None
        ``(X, X_hat, U, U_cmd, Y, step_time, x_final)`` as the Python loop fills them.

    Notes
    -----
    ``step_time[k]`` is the controller part of step ``k`` (the :func:`hinf_step` call,
    plus the Python cold solve on steps that take one), read from the CPU cycle
    counter around the call inside the kernel and converted to seconds with the wall
    time of the kernel call it belongs to (``perf_counter``); where the platform has
    no cycle counter it is the mean wall time of a whole step (sensor, filter,
    controller and plant) over that call.
    """
    from .controllers.hinf import HInfController
    from .plants import AnalyticPlant
    from .sensors import Sensor

    if not _k.HAVE_NUMBA:
        return None
    if not (type(controller) is HInfController and controller.backend == "numba"
            and not controller.feedforward
            and getattr(controller, "wheel_mask", None) is None):
        return None
    if not (type(plant) is AnalyticPlant and plant.backend == "numba"
            and isinstance(plant.model, OmniModel)):
        return None
    if sensor is not None and type(sensor) is not Sensor:
        return None
    if estimator is not None and not _filter_eligible(estimator):
        return None
    if dist is not None and rng is None:
        return None
    c = controller
    lp = _Loop(1, K, x_ref, store_x=True, store_all=True, timing=timing,
               substeps=plant.substeps, dt=dt)
    c._cfg[_k.C_ULIM] = c._ulim
    lp.set_controller(c._p[None, :], c._cfg[None, :], c._Q[None, :, :], c._work[None, :],
                      c._iwork[None, :])
    lp.set_plants([plant.model])
    if actuator_limit is not None:
        lp.Lim[0] = actuator_limit
    lp.X[0] = x0
    lp.Ulast[0] = c.u_last
    if plant.disturbance is not None and dist is None:
        lp.Ext0[0] = np.asarray(plant.disturbance, dtype=float)
    if dist is not None:
        lp.Dist[0] = dist
        lp.opts[_k.O_DIST] = 1
    if sensor is not None:
        lp.SStd[0] = sensor.std
        lp.opts[_k.O_SENSOR] = 1
    if estimator is not None:
        lp.FC[0] = _filter_config(estimator)
        _filter_load(lp, 0, estimator)
        lp.opts[_k.O_FILTER] = 1

    def draw(k0: int, m: int) -> None:
        if dist is not None:
            lp.DNoise = rng.standard_normal((m, 3))[None, :, :]
        if sensor is not None:
            lp.SNoise = sensor.rng.standard_normal((m, 3))[None, :, :]

    w = c.weights
    ns = c.stats.newton
    extra = np.zeros(K)
    perf = time.perf_counter

    def cold(i: int, k: int) -> None:
        t0 = perf()
        ns.fallbacks += 1
        try:
            _u, Kg, failed = _cold_solve(lp.XH[0], x_ref[k], c._work, c._iwork, w,
                                         c._ulim, None)
        finally:
            extra[k] += perf() - t0
        c.stats.fallbacks += int(failed)

    T = np.zeros(K)
    state = {"k0": 0, "c0": _k.cycles()}

    def after(k1: int, wall: float) -> None:
        k0 = state["k0"]
        c1 = _k.cycles()
        cyc = lp.Cyc[0, k0:k1]
        span = c1 - state["c0"]
        if timing and span > 0 and cyc.sum() > 0:
            T[k0:k1] = cyc * (wall / span) + extra[k0:k1]
        else:
            T[k0:k1] = wall / max(k1 - k0, 1)
        state["k0"], state["c0"] = k1, c1
        if progress is not None:
            progress(k1, K)

    try:
        _drive(lp, _chunk_ends(K, 1000), draw, cold, False, after)
    except _Diverged as d:
        raise ConfigError(f"simulation diverged at t = {d.k * dt:.3f} s "
                          "(state not finite)") from None
    finally:
        # leave the objects as the Python loop does, also after an error
        done = int(lp.Kpos[0])
        c.stats.steps += done
        ns.calls += done
        ns.iterations += int(lp.Iters[0])
        c.u_last = lp.Ulast[0].copy()
        if c._iwork[_k.I_FACTORED] >= 0:
            c.P = c._v["P"].copy()
            c.K = c._v["K"].copy()
        plant.x = lp.X[0].copy()
        if dist is not None:
            plant.disturbance = lp.Scr[0, _k.SC_EXT:_k.SC_END].copy()
        if estimator is not None:
            _filter_store(lp, 0, estimator)
    return (lp.Xs[0], lp.Xhs[0], lp.Us[0], lp.Ucs[0], lp.Ys[0], T, lp.X[0].copy())

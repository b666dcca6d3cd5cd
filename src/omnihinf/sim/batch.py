r"""Batch (Monte-Carlo) simulation: ``N`` independent robots advanced together.

Every robot ``n`` is the closed loop of :func:`omnihinf.sim.simulate.simulate` with an
:class:`~omnihinf.control.HInfController` (internal model ``ctrl_models[n]``) and
an :class:`~omnihinf.sim.plants.AnalyticPlant` (``plant_models[n]``, RK4), state feedback
or (``estimator="hinf"``) the H-infinity Kalman filter on noisy measurements, its own
initial state, actuator limit, disturbance level and seeds. Each period

.. math::
    u^{(n)}_k = \operatorname{clip}\big(-\tfrac{1}{r} B_n' P_n e^{(n)}_k,\ \pm u^{(n)}_{max}\big),
    \qquad x^{(n)}_{k+1} = \mathrm{RK4}\big(f_n, g_n, x^{(n)}_k, u^{(n)}_k,
    a^{(n)}_k\big)

with the disturbance acceleration ``a = [0, F_x/M, 0, F_y/M, 0, T_z/J]``,
``F = std * N(0, 1)`` drawn from robot ``n``'s own generator ``default_rng(seed_n)``.

The whole time loop runs in the compiled core (``oh_loop``, :mod:`omnihinf.core`), over
slices of robots in Python threads with the GIL released when ``N`` is large enough:
the reference is sampled once up front, every robot's state (controller, filter,
plant) is one preallocated C struct and nothing is allocated inside the loop. Python
only draws the random numbers (in chunks of steps, from the same generators and in the
same order as ``simulate``); the Riccati cold solves (the first step, a failed warm
solve) run in C. Each robot runs the same code as one robot alone, so the results are
identical, bit for bit, to running the robots one by one through ``simulate`` (which
takes the same compiled loop, :func:`compiled_loop`; ``tests/test_batch.py``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from omnihinf import core as _c
from omnihinf.control.tuning import HInfWeights, tune
from omnihinf.errors import ConfigError, RiccatiError
from omnihinf.model.equations import OmniModel
from omnihinf.sim.references import Reference

#: Robots from which the batch spreads over threads (below: one thread).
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
        same number as :func:`omnihinf.sim.metrics.rmse` of the stored arrays.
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
    """The ``oh_robot`` structs of ``n`` robots (one row each) and the logs of ``K``
    steps, with column views of their fields (see ``csrc/oh_loop.h``)."""

    def __init__(
        self,
        n: int,
        K: int,
        x_ref: np.ndarray,
        store_x: bool,
        store_all: bool,
        timing: bool,
        substeps: int,
        dt: float,
    ) -> None:
        self.n, self.K, self.dt = n, K, float(dt)
        self.Xref = np.ascontiguousarray(x_ref, dtype=float)
        self.R = _c.new("robot", n)
        self.X = self._col("robot.x", 6)
        self.XH = self._col("robot.xh", 6)
        self.Lim = self._col("robot.lim", 1)[:, 0]
        self.Lim[:] = 1e300
        self.Ext0 = self._col("robot.ext0", 6)
        self.Ext = self._col("robot.ext", 6)
        self.Dist = self._col("robot.dist", 3)
        self.SStd = self._col("robot.sstd", 3)
        self.Sq = self._col("robot.sq", 6)
        kpos = self._col("robot.kpos", 3)
        self.Kpos, self.Status, self.Iters = kpos[:, 0], kpos[:, 1], kpos[:, 2]
        co = _c.LAYOUT["robot.ctrl"] + _c.LAYOUT["ctrl.counters"]
        self.Counters = self.R[:, co // 8 : co // 8 + len(_c.CTRL_COUNTERS)]
        self.Ulast = self._col("robot.ctrl", 4, _c.LAYOUT["ctrl.u_last"])
        ks, ka = (K if store_x else 0), (K if store_all else 0)
        self.Xs, self.Us = np.empty((n, ks, 6)), np.empty((n, ks, 4))
        self.Xhs, self.Ucs = np.empty((n, ka, 6)), np.empty((n, ka, 4))
        self.Ys = np.full((n, ka, 3), np.nan)
        self.Ts = np.zeros((n, ka if timing else 0))
        self.opts = np.zeros(_c.OPT_END, dtype=np.int64)
        self.opts[_c.OPT_STORE_X] = int(store_x)
        self.opts[_c.OPT_STORE_ALL] = int(store_all)
        self.opts[_c.OPT_TIMING] = int(timing)
        self.opts[_c.OPT_SUBSTEPS] = int(substeps)
        self.DNoise = np.zeros((n, 0, 3))
        self.SNoise = np.zeros((n, 0, 3))

    def _col(self, key: str, width: int, extra: int = 0) -> np.ndarray:
        o = (_c.LAYOUT[key] + extra) // 8
        return self.R[:, o : o + width]

    def _block(self, key: str, kind: str) -> slice:
        o = _c.LAYOUT[key] // 8
        return slice(o, o + _c.LAYOUT[f"{kind}_size"] // 8)

    def set_ctrl(self, i: int, buf: np.ndarray) -> None:
        """Copy a controller struct (:class:`omnihinf.core.CtrlBuffer` ``.buf``) in."""
        self.R[i, self._block("robot.ctrl", "ctrl")] = buf

    def get_ctrl(self, i: int, buf: np.ndarray) -> None:
        buf[:] = self.R[i, self._block("robot.ctrl", "ctrl")]

    def set_filter(self, i: int, buf: np.ndarray) -> None:
        self.R[i, self._block("robot.filter", "filter")] = buf

    def get_filter(self, i: int, buf: np.ndarray) -> None:
        buf[:] = self.R[i, self._block("robot.filter", "filter")]

    def set_plant(self, i: int, model_block: np.ndarray) -> None:
        o = _c.LAYOUT["robot.plant"] // 8
        self.R[i, o : o + model_block.size] = model_block

    def run(self, k_end: int, k_noise: int, pool: ThreadPoolExecutor | None, threads: int) -> None:
        """Every running robot from ``Kpos`` towards ``k_end`` (threads over slices of
        robots, the GIL released in the core)."""
        m = self.DNoise.shape[1] if self.opts[_c.OPT_DIST] else self.SNoise.shape[1]

        def span(i0: int, i1: int) -> None:
            _c._core.loop(
                self.R,
                self.n,
                i0,
                i1,
                k_end,
                k_noise,
                m,
                self.opts,
                self.dt,
                self.Xref,
                self.K,
                self.DNoise,
                self.SNoise,
                self.Xs,
                self.Us,
                self.Xhs,
                self.Ucs,
                self.Ys,
                self.Ts,
            )

        if pool is None or threads <= 1:
            span(0, self.n)
            return
        edges = np.linspace(0, self.n, threads + 1).round().astype(int)
        list(pool.map(lambda ab: span(*ab), zip(edges[:-1], edges[1:])))


def _chunk_ends(K: int, chunk: int) -> list[int]:
    """Step ranges of the core calls: ``chunk`` steps each."""
    return sorted(set(list(range(chunk, K, chunk)) + [K]))


class _Diverged(Exception):
    def __init__(self, robots, k: int) -> None:
        super().__init__(k)
        self.robots, self.k = robots, k


def _drive(
    lp: _Loop,
    ends: Sequence[int],
    draw: Callable[[int, int], None],
    pool,
    threads: int,
    after: Callable[[int, float], None] | None = None,
    diverged: np.ndarray | None = None,
) -> None:
    """Run the core over the chunks ``[previous end, end)``; ``draw(k0, m)`` fills the
    noise of the chunk, ``after(end, wall)`` runs after each chunk. A robot whose state
    stops being finite raises :class:`_Diverged`, or, with ``diverged`` (an (N,) int
    array, -1 for running), gets its step recorded there and is not advanced any
    further. A robot whose first Riccati solve fails raises :class:`RiccatiError`."""
    k0 = 0
    perf = time.perf_counter
    for k1 in ends:
        draw(k0, k1 - k0)
        t0 = perf()
        lp.run(k1, k0, pool, threads)
        wall = perf() - t0
        st = lp.Status
        if (st != _c.LOOP_RUN).any():
            bad = np.flatnonzero(st == _c.LOOP_NO_GAIN)
            if bad.size:
                raise RiccatiError(
                    f"robot {int(bad[0])}: first Riccati solve failed (no "
                    "stabilising solution; rho below its feasible minimum?)"
                )
            div = np.flatnonzero(st == _c.LOOP_DIVERGED)
            if diverged is None:
                raise _Diverged(div, int(lp.Kpos[div[0]]))
            new = div[diverged[div] < 0]
            diverged[new] = lp.Kpos[new].astype(np.int64)
        if after is not None:
            after(k1, wall)
        k0 = k1


def _threads(threads: int | None) -> int:
    if threads is not None:
        return max(1, int(threads))
    return max(
        1,
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1),
    )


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
        As :func:`omnihinf.sim.simulate.simulate` and :class:`AnalyticPlant`.
    x0 : (6,) or (N, 6), optional
        Initial states (default: at rest on the reference's initial pose).
    actuator_limit : float, (N,) or None
        Torque clip of each plant, N m (``None``: none).
    disturbance_std : (3,) or (N, 3), optional
        Random body-force standard deviations ``(Fx, Fy, Tz)``.
    seeds : int or (N,) ints, optional
        Disturbance generator seeds (default ``0, 1, ..., N-1``).
    weights : HInfWeights or sequence, optional
        Controller weights (default: :func:`omnihinf.control.tuning.tune` of each controller
        model, computed once per distinct model).
    store : bool
        Keep the ``(N, K, .)`` state and torque histories (memory ``N K 80`` bytes,
        ``N K 128`` with an estimator).
    threads : int, optional
        Threads over robots (default: the CPUs available to the process); every thread
        runs the core with the GIL released.
    estimator : {None, "none", "hinf"}
        ``"hinf"``: each controller acts on the estimate of its own H-infinity Kalman
        filter (:func:`omnihinf.estimation.filters.make_estimator` of the controller model, on
        the core) fed by a :class:`~omnihinf.sim.sensors.Sensor`.
    noise : (2,) or (N, 2), optional
        Sensor ``(position std m, heading std rad)`` (default
        :data:`omnihinf.estimation.tuning.DEFAULT_NOISE`).
    sensor_seeds : int or (N,) ints, optional
        Sensor generator seeds (default ``1000 + n``).
    theta : float, optional
        Filter ``theta`` (default :data:`omnihinf.estimation.filters.DEFAULT_THETA`).
    on_diverge : {"raise", "record"}
        A robot whose state stops being finite: raise :class:`ConfigError`, or record
        it (``BatchResult.diverged_at``, its ``rmse`` row NaN) and go on with the others
        (Monte-Carlo studies, :mod:`omnihinf.studies.montecarlo`).

    Returns
    -------
    BatchResult
    """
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
        raise ConfigError(f"dt: {dt:g} s is longer than the run ({duration:g} s); reduce dt")
    nthreads = _threads(threads)
    if not _c.HAVE_CORE:
        return _batch_numpy(
            reference,
            plants,
            ctrls,
            n,
            dt,
            duration,
            K,
            x0,
            actuator_limit,
            disturbance_std,
            seeds,
            weights,
            substeps,
            store,
            estimator,
            noise,
            sensor_seeds,
            theta,
            on_diverge,
        )

    t_setup = time.perf_counter()
    t = np.arange(K) * dt
    x_ref, _dx_ref = reference.sample(t)
    lp = _Loop(
        n,
        K,
        x_ref,
        store_x=store,
        store_all=store and use_filter,
        timing=False,
        substeps=substeps,
        dt=dt,
    )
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
    cbufs: dict = {}
    for i, (m, w) in enumerate(zip(ctrls, ws, strict=True)):
        key = (id(m), id(w))
        if key not in cbufs:
            cb = _c.CtrlBuffer()
            cb.configure(m, w.Q, w.r, w.rho)
            cbufs[key] = cb.buf
        lp.set_ctrl(i, cbufs[key])
    # ---------------------------------------------------------------- plant set-up
    pblocks: dict = {}
    for i, m in enumerate(plants):
        if id(m) not in pblocks:
            pblocks[id(m)] = _c.model_block(m)
        lp.set_plant(i, pblocks[id(m)])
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
        lp.opts[_c.OPT_DIST] = 1
        rngs = [np.random.default_rng(int(s)) for s in seeds]
    # ---------------------------------------------------------------- filter set-up
    if use_filter:
        from omnihinf.estimation.filters import DEFAULT_NOISE, DEFAULT_THETA, make_estimator
        from omnihinf.sim.sensors import Sensor

        noise_n = np.broadcast_to(
            np.asarray(DEFAULT_NOISE if noise is None else noise, dtype=float), (n, 2)
        )
        sseeds = np.broadcast_to(
            np.asarray(1000 + np.arange(n) if sensor_seeds is None else sensor_seeds), (n,)
        )
        th = DEFAULT_THETA if theta is None else float(theta)
        fcache: dict = {}
        srngs = []
        for i in range(n):
            sensor = Sensor(noise_n[i, 0], noise_n[i, 1], seed=int(sseeds[i]))
            lp.SStd[i] = sensor.std
            srngs.append(sensor.rng)
            key = (ctrls[i].params, ctrls[i].form, tuple(noise_n[i]))
            if key not in fcache:
                fcache[key] = make_estimator("hinf", ctrls[i], dt, tuple(noise_n[i]), theta=th)
            f = fcache[key]
            f.reset(lp.X[i].copy())
            fb = f.core_filter()
            if fb is None:
                raise ConfigError(
                    "estimator: the batched filter needs the default "
                    "H-infinity KF set-up on the core"
                )
            lp.set_filter(i, fb.buf)
        lp.opts[_c.OPT_SENSOR] = lp.opts[_c.OPT_FILTER] = 1

    def draw(k0: int, m: int) -> None:
        if rngs is not None:
            lp.DNoise = np.ascontiguousarray(
                np.stack([g.standard_normal((m, 3)) for g in rngs], axis=0)
            )
        if srngs is not None:
            lp.SNoise = np.ascontiguousarray(
                np.stack([g.standard_normal((m, 3)) for g in srngs], axis=0)
            )

    setup_s = time.perf_counter() - t_setup
    parallel = n >= PARALLEL_MIN and nthreads > 1
    t0 = time.perf_counter()
    div_at = np.full(n, -1, dtype=np.int64) if on_diverge == "record" else None
    try:
        with ThreadPoolExecutor(nthreads) if parallel else _nullpool() as pool:
            _drive(
                lp, _chunk_ends(K, chunk), draw, pool, nthreads if parallel else 1, diverged=div_at
            )
    except _Diverged as d:
        raise ConfigError(
            f"simulation diverged at t = {t[d.k]:.3f} s for robot(s) "
            f"{d.robots[:5].tolist()} (state not finite)"
        ) from None
    wall = time.perf_counter() - t0
    rmse = np.sqrt(lp.Sq / K)
    if div_at is None:
        div_at = np.full(n, -1, dtype=np.int64)
    rmse[div_at >= 0] = np.nan
    cnt = lp.Counters
    return BatchResult(
        t=t,
        x=lp.Xs if store else None,
        u=lp.Us if store else None,
        x_final=lp.X.copy(),
        rmse=rmse,
        newton_iterations=lp.Iters.astype(np.int64),
        newton_fallbacks=cnt[:, _c.CTRL_COUNTERS.index("cold_solves")].astype(np.int64),
        fallbacks=cnt[:, _c.CTRL_COUNTERS.index("fallbacks")].astype(np.int64),
        wall_s=wall,
        robot_steps_per_s=n * K / wall if wall > 0 else float("inf"),
        info={
            "n": n,
            "steps": K,
            "dt": dt,
            "setup_s": setup_s,
            "reference": reference.name,
            "threads": nthreads if parallel else 1,
            "parallel": parallel,
            "chunk": chunk,
            "estimator": "hinf" if use_filter else "none",
        },
        x_hat=lp.Xhs if (store and use_filter) else None,
        diverged_at=div_at,
    )


def _batch_numpy(
    reference,
    plants,
    ctrls,
    n,
    dt,
    duration,
    K,
    x0,
    actuator_limit,
    disturbance_std,
    seeds,
    weights,
    substeps,
    store,
    estimator,
    noise,
    sensor_seeds,
    theta,
    on_diverge,
) -> BatchResult:
    """:func:`simulate_batch` without the core: every robot through
    :func:`~omnihinf.sim.simulate.simulate` on the NumPy objects, one after the other (the
    same set-up, generators and order of draws, so the same numbers to rounding)."""
    from omnihinf.control.hinf import HInfController
    from omnihinf.estimation.filters import DEFAULT_NOISE, DEFAULT_THETA, make_estimator
    from omnihinf.sim.plants import AnalyticPlant
    from omnihinf.sim.sensors import Sensor
    from omnihinf.sim.simulate import simulate

    t0 = time.perf_counter()
    ws = None if weights is None else _per_robot(weights, n, "weights")
    lims = (
        None
        if actuator_limit is None
        else np.broadcast_to(np.asarray(actuator_limit, dtype=float), (n,))
    )
    X0 = None if x0 is None else np.broadcast_to(np.asarray(x0, dtype=float), (n, 6))
    seeds = np.broadcast_to(np.asarray(np.arange(n) if seeds is None else seeds), (n,))
    dist = (
        None
        if disturbance_std is None
        else np.broadcast_to(np.asarray(disturbance_std, dtype=float), (n, 3))
    )
    use_filter = estimator == "hinf"
    noise_n = np.broadcast_to(
        np.asarray(DEFAULT_NOISE if noise is None else noise, dtype=float), (n, 2)
    )
    sseeds = np.broadcast_to(
        np.asarray(1000 + np.arange(n) if sensor_seeds is None else sensor_seeds), (n,)
    )
    th = DEFAULT_THETA if theta is None else float(theta)
    xs, us, xhs, xf, rm = [], [], [], np.zeros((n, 6)), np.zeros((n, 6))
    iters, nfb, fb = (np.zeros(n, dtype=np.int64) for _ in range(3))
    div = np.full(n, -1, dtype=np.int64)
    for i in range(n):
        c = HInfController(ctrls[i], dt, weights=None if ws is None else ws[i])
        sensor = est = None
        if use_filter:
            sensor = Sensor(noise_n[i, 0], noise_n[i, 1], seed=int(sseeds[i]))
            est = make_estimator("hinf", ctrls[i], dt, tuple(noise_n[i]), theta=th)
        try:
            r = simulate(
                reference,
                c,
                AnalyticPlant(plants[i], substeps),
                dt,
                duration,
                sensor=sensor,
                estimator=est,
                x0=None if X0 is None else X0[i],
                actuator_limit=None if lims is None else float(lims[i]),
                disturbance_std=None if dist is None else dist[i],
                seed=int(seeds[i]),
            )
        except ConfigError as exc:
            if on_diverge == "raise" or "diverged" not in str(exc):
                raise
            div[i] = int(round(float(str(exc).split("t = ")[1].split(" s")[0]) / dt))
            rm[i] = np.nan
            continue
        from omnihinf.sim.metrics import rmse as _rmse

        rm[i] = _rmse(r.x, r.x_ref)
        xf[i] = r.x_final
        xs.append(r.x)
        us.append(r.u)
        xhs.append(r.x_hat)
        iters[i] = c.stats.newton.iterations
        nfb[i] = c.stats.newton.fallbacks
        fb[i] = c.stats.fallbacks
    wall = time.perf_counter() - t0
    ok = store and len(xs) == n
    return BatchResult(
        t=np.arange(K) * dt,
        x=np.stack(xs) if ok else None,
        u=np.stack(us) if ok else None,
        x_final=xf,
        rmse=rm,
        newton_iterations=iters,
        newton_fallbacks=nfb,
        fallbacks=fb,
        wall_s=wall,
        robot_steps_per_s=n * K / wall if wall > 0 else float("inf"),
        info={
            "n": n,
            "steps": K,
            "dt": dt,
            "setup_s": 0.0,
            "reference": reference.name,
            "threads": 1,
            "parallel": False,
            "chunk": K,
            "backend": "numpy",
            "estimator": "hinf" if use_filter else "none",
        },
        x_hat=np.stack(xhs) if (ok and use_filter) else None,
        diverged_at=div,
    )


class _nullpool:
    """Stand-in for a thread pool when the batch runs on one thread."""

    def __enter__(self):
        return None

    def __exit__(self, *exc) -> None:
        return None


# ------------------------------------------------------------------ one robot
def compiled_loop(
    reference: Reference,
    controller,
    plant,
    dt: float,
    K: int,
    x_ref: np.ndarray,
    x0: np.ndarray,
    sensor=None,
    estimator=None,
    actuator_limit: float | None = None,
    dist=None,
    rng=None,
    progress: Callable[[int, int], None] | None = None,
    timing: bool = True,
):
    """The loop of :func:`omnihinf.sim.simulate.simulate` in the compiled core, or ``None``
    when the set-up is not one it runs.

    It runs when every object in the loop declares a core capability: the controller a
    ``core_buffer`` (:class:`~omnihinf.control.HInfController` on the C backend
    without feed-forward), the plant a ``core_model`` (an
    :class:`~omnihinf.sim.plants.AnalyticPlant` integrating in C), the estimator (if any) a
    ``core_filter()`` (the H-infinity KF on the C path), and the sensor (if any) is a
    :class:`~omnihinf.sim.sensors.Sensor`. The caller has reset them; they are left as the
    Python loop leaves them (state, counters, last ``P``, ``K``, input, generators).

    Returns
    -------
    tuple or None
        ``(X, X_hat, U, U_cmd, Y, step_time, x_final)`` as the Python loop fills them;
        ``step_time[k]`` is the wall time of the core's controller step (monotonic
        clock read around the call inside the loop).
    """
    from omnihinf.sim.sensors import Sensor

    if not _c.HAVE_CORE:
        return None
    cb = getattr(controller, "core_buffer", None)
    pm = getattr(plant, "core_model", None)
    if cb is None or pm is None:
        return None
    if sensor is not None and type(sensor) is not Sensor:
        return None
    fb = None
    if estimator is not None:
        get = getattr(estimator, "core_filter", None)
        fb = get() if get is not None else None
        if fb is None:
            return None
    if dist is not None and rng is None:
        return None
    c = controller
    lp = _Loop(
        1, K, x_ref, store_x=True, store_all=True, timing=timing, substeps=plant.substeps, dt=dt
    )
    lp.set_ctrl(0, cb.buf)
    lp.set_plant(0, pm)
    if actuator_limit is not None:
        lp.Lim[0] = actuator_limit
    lp.X[0] = x0
    if plant.disturbance is not None and dist is None:
        lp.Ext0[0] = np.asarray(plant.disturbance, dtype=float)
    if dist is not None:
        lp.Dist[0] = dist
        lp.opts[_c.OPT_DIST] = 1
    if sensor is not None:
        lp.SStd[0] = sensor.std
        lp.opts[_c.OPT_SENSOR] = 1
    if fb is not None:
        lp.set_filter(0, fb.buf)
        lp.opts[_c.OPT_FILTER] = 1
    before = cb.counters.copy()
    fbefore = fb.counters.copy() if fb is not None else None

    def draw(k0: int, m: int) -> None:
        if dist is not None:
            lp.DNoise = rng.standard_normal((m, 3))[None, :, :]
        if sensor is not None:
            lp.SNoise = sensor.rng.standard_normal((m, 3))[None, :, :]

    def after(k1: int, wall: float) -> None:
        if progress is not None:
            progress(k1, K)

    try:
        _drive(lp, _chunk_ends(K, 1000), draw, None, 1, after)
    except _Diverged as d:
        raise ConfigError(
            f"simulation diverged at t = {d.k * dt:.3f} s (state not finite)"
        ) from None
    finally:
        # leave the objects as the Python loop does, also after an error
        lp.get_ctrl(0, cb.buf)
        delta = {k: int(v) for k, v in zip(_c.CTRL_COUNTERS, cb.counters - before, strict=True)}
        ns = c.stats.newton
        c.stats.steps += delta["steps"]
        ns.calls += delta["calls"]
        ns.fallbacks += delta["cold_solves"]
        ns.iterations += int(lp.Iters[0])
        c.stats.fallbacks += delta["fallbacks"]
        c._cold_seen = cb.counter("cold_solves")
        plant.x = lp.X[0].copy()
        if dist is not None:
            plant.disturbance = lp.Ext[0].copy()
        if fb is not None:
            lp.get_filter(0, fb.buf)
            d_upd, d_pred, d_red = (int(v) for v in fb.counters - fbefore)
            estimator.stats.updates += d_upd
            estimator.stats.predicts += d_pred
            estimator.stats.theta_reductions += d_red
            estimator._theta_stale = d_upd > 0 and estimator.theta > 0
    T = lp.Ts[0] if timing else np.zeros(K)
    return (lp.Xs[0], lp.Xhs[0], lp.Us[0], lp.Ucs[0], lp.Ys[0], T, lp.X[0].copy())

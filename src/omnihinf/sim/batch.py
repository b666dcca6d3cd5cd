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
takes the same compiled loop, :func:`compiled_loop`; ``tests/sim/test_batch.py``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np

from omnihinf import core as _c
from omnihinf.control.sampled import DEFAULT_DESIGN, check_design
from omnihinf.control.tuning import HInfWeights, tune
from omnihinf.errors import ConfigError, SimulationError
from omnihinf.model.equations import OmniModel
from omnihinf.sim.loop import _chunk_ends, _Diverged, _drive, _Loop, _nullpool, _threads
from omnihinf.sim.references import Reference

if TYPE_CHECKING:
    from omnihinf.sim.experiment import RunConfig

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


@dataclass(frozen=True)
class _Setup:
    """The per-robot arguments of :func:`simulate_batch`, broadcast to ``n`` robots."""

    n: int
    weights: list | None  # n HInfWeights, or None: the default tuning
    limits: np.ndarray | None  # (n,) N m, or None: no clip
    x0: np.ndarray | None  # (n, 6), or None: the reference's initial state
    seeds: np.ndarray  # (n,) disturbance seeds
    dist: np.ndarray | None  # (n, 3) disturbance standard deviations, or None
    noise: object
    sensor_seeds: object
    theta: float | None

    @classmethod
    def of(
        cls, n, x0, actuator_limit, disturbance_std, seeds, weights, noise, sensor_seeds, theta
    ) -> _Setup:
        """Broadcast the arguments (the sensors' on demand, :meth:`sensors`)."""
        return cls(
            n=n,
            weights=None if weights is None else _per_robot(weights, n, "weights"),
            limits=None
            if actuator_limit is None
            else np.broadcast_to(np.asarray(actuator_limit, dtype=float), (n,)),
            x0=None if x0 is None else np.broadcast_to(np.asarray(x0, dtype=float), (n, 6)),
            seeds=np.broadcast_to(np.asarray(np.arange(n) if seeds is None else seeds), (n,)),
            dist=None
            if disturbance_std is None
            else np.broadcast_to(np.asarray(disturbance_std, dtype=float), (n, 3)),
            noise=noise,
            sensor_seeds=sensor_seeds,
            theta=theta,
        )

    def sensors(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Sensor noise ``(n, 2)``, sensor seeds ``(n,)`` and the filter's ``theta``."""
        from omnihinf.estimation.filters import DEFAULT_NOISE, DEFAULT_THETA

        n = self.n
        noise_n = np.broadcast_to(
            np.asarray(DEFAULT_NOISE if self.noise is None else self.noise, dtype=float), (n, 2)
        )
        sseeds = np.broadcast_to(
            np.asarray(1000 + np.arange(n) if self.sensor_seeds is None else self.sensor_seeds),
            (n,),
        )
        return noise_n, sseeds, DEFAULT_THETA if self.theta is None else float(self.theta)


def simulate_batch(
    reference: Reference | Sequence[RunConfig],
    plant_models: Sequence[OmniModel] | OmniModel | None = None,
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
    latency=None,
    design: str | None = None,
) -> BatchResult:
    """Run ``N`` closed loops together; robot ``n`` equals ``simulate`` of its set-up.

    Robot ``n`` is set up either by the keyword arguments below or by its own
    :class:`~omnihinf.sim.experiment.RunConfig`: ``simulate_batch([cfg_0, cfg_1, ...])``
    runs robot ``n`` as :func:`omnihinf.sim.experiment.run` runs ``cfg_n`` (its models,
    weights, actuator limit, seed and sensor seed, noise;
    :func:`~omnihinf.sim.experiment.batch_arguments`), with only ``store``, ``threads``
    and ``on_diverge`` given besides.

    Parameters
    ----------
    reference : Reference or sequence of RunConfig
        The path every robot follows, or one configuration per robot.
    plant_models : OmniModel or sequence of N
        Plant of each robot (parameter samples go here); needed without configurations.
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
        model for ``design``, computed once per distinct model). Each robot's controller
        runs the design of its weights (``HInfWeights.design``).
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
        A robot whose state stops being finite: raise :class:`SimulationError`, or record
        it (``BatchResult.diverged_at``, its ``rmse`` row NaN) and go on with the others
        (Monte-Carlo studies, :mod:`omnihinf.experiments.montecarlo`).
    latency : omnihinf.sim.latency.LatencyConfig, optional
        The same latency for every robot (:mod:`omnihinf.sim.latency`), in the compiled
        loop; robot ``n``'s jitter is drawn from its seed ``seeds[n]`` as in ``simulate``.
    design : {"discrete", "continuous"}, optional
        The design the default tuning is for when ``weights`` is not given (default:
        :data:`omnihinf.control.sampled.DEFAULT_DESIGN`); given weights carry their own.

    Returns
    -------
    BatchResult
    """
    if isinstance(reference, (list, tuple)):  # one RunConfig per robot
        from omnihinf.sim.experiment import batch_arguments

        kw = batch_arguments(reference, given=locals())
        return simulate_batch(**kw, store=store, threads=threads, on_diverge=on_diverge)
    reference = cast(Reference, reference)
    plants, ctrls, n, use_filter, duration, K = _robots(
        reference, plant_models, ctrl_models, n, dt, duration, estimator, on_diverge
    )
    lat = _batch_latency(latency, dt, duration, use_filter)
    nthreads = _threads(threads)
    su = _Setup.of(
        n, x0, actuator_limit, disturbance_std, seeds, weights, noise, sensor_seeds, theta
    )
    su = _default_weights(su, ctrls, dt, design)
    if not _c.HAVE_CORE:
        return _batch_numpy(
            reference,
            plants,
            ctrls,
            su,
            dt,
            duration,
            K,
            substeps,
            store,
            use_filter,
            on_diverge,
            lat,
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
    chunk = int(max(1, min(1000, CHUNK_ROBOT_STEPS // n)))
    draw = _setup_core(lp, su, reference, plants, ctrls, t, dt, use_filter, lat)
    setup_s = time.perf_counter() - t_setup
    parallel = n >= PARALLEL_MIN and nthreads > 1
    t0 = time.perf_counter()
    div_at = _run_core(lp, t, chunk, draw, nthreads if parallel else 1, on_diverge)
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
            "latency": None if lat is None else lat.as_dict(),
        },
        x_hat=lp.Xhs if (store and use_filter) else None,
        diverged_at=div_at,
    )


def _run_core(lp: _Loop, t, chunk: int, draw, threads: int, on_diverge: str):
    """Step every robot to the end (``threads`` > 1: over threads); where robots diverged.

    Returns the divergence steps (``on_diverge="record"``) or ``None``; with ``"raise"`` a
    diverged robot raises :class:`SimulationError`.
    """
    div_at = np.full(lp.n, -1, dtype=np.int64) if on_diverge == "record" else None
    try:
        with ThreadPoolExecutor(threads) if threads > 1 else _nullpool() as pool:
            _drive(lp, _chunk_ends(len(t), chunk), draw, pool, threads, diverged=div_at)
    except _Diverged as d:
        raise SimulationError(
            f"simulation diverged at t = {t[d.k]:.3f} s for robot(s) "
            f"{d.robots[:5].tolist()} (state not finite)",
            t=float(t[d.k]),
        ) from None
    return div_at


def _robots(reference, plant_models, ctrl_models, n, dt, duration, estimator, on_diverge):
    """Checked robots of a batch: ``(plants, ctrls, n, use_filter, duration, K)``."""
    if on_diverge not in ("raise", "record"):
        raise ConfigError(f"on_diverge: unknown {on_diverge!r}; use 'raise' or 'record'")
    if plant_models is None:
        raise ConfigError(
            "plant_models: give the plant model(s), or one RunConfig per robot as reference"
        )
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
    return plants, ctrls, n, use_filter, duration, K


def _default_weights(su: _Setup, ctrls, dt: float, design) -> _Setup:
    """``su`` with the default tuning of ``design`` where no weights were given."""
    if su.weights is not None:
        return su
    design = check_design(DEFAULT_DESIGN if design is None else design)
    cache: dict = {}
    for m in ctrls:
        key = (m.params, m.form)
        if key not in cache:
            cache[key] = tune(m.params, dt, m.form, design=design)
    return dataclasses.replace(su, weights=[cache[(m.params, m.form)] for m in ctrls])


def _setup_core(lp: _Loop, su: _Setup, reference, plants, ctrls, t, dt, use_filter, lat):
    """Fill the compiled loop's robots (controller, plant, filter, latency); the noise drawer.

    ``draw(k0, m)`` fills the loop's noise arrays for the next ``m`` steps from every
    robot's generators, in the order ``simulate`` draws them.
    """
    n = su.n
    # ---------------------------------------------------------------- controller set-up
    ws = su.weights
    assert ws is not None  # the default tuning filled in above
    cbufs: dict = {}
    for i, (m, w) in enumerate(zip(ctrls, ws, strict=True)):
        key = (id(m), id(w))
        if key not in cbufs:
            cb = _c.CtrlBuffer()
            cb.configure(m, w.Q, w.r, w.rho, dt=dt, design=w.design)
            cbufs[key] = cb.buf
        lp.set_ctrl(i, cbufs[key])
    # ---------------------------------------------------------------- plant set-up
    pblocks: dict = {}
    for i, m in enumerate(plants):
        if id(m) not in pblocks:
            pblocks[id(m)] = _c.model_block(m)
        lp.set_plant(i, pblocks[id(m)])
    if su.limits is not None:
        lp.Lim[:] = su.limits
    lp.X[:] = reference.initial_state() if su.x0 is None else su.x0
    rngs = srngs = None
    if su.dist is not None:
        lp.Dist[:] = su.dist
        lp.opts[_c.OPT_DIST] = 1
        rngs = [np.random.default_rng(int(s)) for s in su.seeds]
    # ---------------------------------------------------------------- filter set-up
    if use_filter:
        from omnihinf.estimation.filters import make_estimator
        from omnihinf.sim.sensors import Sensor

        noise_n, sseeds, th = su.sensors()
        fcache: dict = {}
        srngs = []
        for i in range(n):
            sensor = Sensor(noise_n[i, 0], noise_n[i, 1], seed=int(sseeds[i]))
            lp.SStd[i] = sensor.std
            srngs.append(sensor.rng)
            fkey = (ctrls[i].params, ctrls[i].form, tuple(noise_n[i]))
            if fkey not in fcache:
                fcache[fkey] = make_estimator("hinf", ctrls[i], dt, tuple(noise_n[i]), theta=th)
            f = fcache[fkey]
            f.reset(lp.X[i].copy())
            fb = f.core_filter()
            if fb is None:
                raise ConfigError(
                    "estimator: the batched filter needs the default "
                    "H-infinity KF set-up on the core"
                )
            lp.set_filter(i, fb.buf)
        lp.opts[_c.OPT_SENSOR] = lp.opts[_c.OPT_FILTER] = 1
    jrngs = None
    if lat is not None:
        from omnihinf.sim.latency import jitter_rng

        for i in range(n):
            lp.set_latency(i, lat, dt)
        if lat.horizon > 0:
            lp.Xrc = np.ascontiguousarray(reference.sample(t + lat.horizon)[0])
        if lat.jitter > 0:
            jrngs = [jitter_rng(int(s)) for s in su.seeds]

    def draw(k0: int, m: int) -> None:
        if jrngs is not None:
            lp.JNoise = np.ascontiguousarray(np.stack([g.random(m) for g in jrngs], axis=0))
        if rngs is not None:
            lp.DNoise = np.ascontiguousarray(
                np.stack([g.standard_normal((m, 3)) for g in rngs], axis=0)
            )
        if srngs is not None:
            lp.SNoise = np.ascontiguousarray(
                np.stack([g.standard_normal((m, 3)) for g in srngs], axis=0)
            )

    return draw


def _batch_latency(latency, dt: float, duration: float, use_filter: bool):
    """The active, checked latency of a batch, or ``None``."""
    if latency is None:
        return None
    from omnihinf.sim.latency import LatencyConfig

    if not isinstance(latency, LatencyConfig):
        raise ConfigError(f"latency: expected a LatencyConfig, got {type(latency).__name__}")
    latency.check(dt, duration)
    if latency.measurement_delay > 0 and not use_filter:
        raise ConfigError(
            "latency.measurement_delay: acts on measurements and needs the estimator 'hinf'"
        )
    return latency if latency.active else None


def _batch_numpy(
    reference,
    plants,
    ctrls,
    su: _Setup,
    dt,
    duration,
    K,
    substeps,
    store,
    use_filter,
    on_diverge,
    lat=None,
) -> BatchResult:
    """:func:`simulate_batch` without the core.

    Every robot through :func:`~omnihinf.sim.simulate.simulate` on the NumPy objects, one after the
    other (the same set-up, generators and order of draws, so the same numbers to rounding).
    """
    from omnihinf.control.hinf import HInfController
    from omnihinf.estimation.filters import make_estimator
    from omnihinf.sim.plants import AnalyticPlant
    from omnihinf.sim.sensors import Sensor
    from omnihinf.sim.simulate import simulate

    t0 = time.perf_counter()
    n, ws, lims, X0, seeds, dist = su.n, su.weights, su.limits, su.x0, su.seeds, su.dist
    noise_n, sseeds, th = su.sensors()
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
                actuator_limit=False if lims is None else float(lims[i]),  # batch: no default
                disturbance_std=None if dist is None else dist[i],
                seed=int(seeds[i]),
                latency=lat,
            )
        except SimulationError as exc:
            if on_diverge == "raise" or exc.t is None:
                raise
            div[i] = int(round(exc.t / dt))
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

"""The compiled closed loop: ``oh_robot`` structs of N robots stepped by the core.

:class:`_Loop` holds the robots' structs and logs; :func:`_drive` runs the core over
chunks of steps (Python draws the noise of each chunk); :func:`compiled_loop` is
:func:`omnihinf.sim.simulate.simulate`'s loop for one robot, used when every object in
the loop declares a core capability.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from omnihinf import core as _c
from omnihinf.errors import RiccatiError, SimulationError
from omnihinf.sim.references import Reference


class _Loop:
    """The ``oh_robot`` structs of ``n`` robots and the logs of ``K`` steps.

    The ``oh_robot`` structs of ``n`` robots (one row each) and the logs of ``K`` steps, with column
    views of their fields (see ``csrc/oh_loop.h``).
    """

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
        self.Counters = _c.counters(self.R, "ctrl", _c.LAYOUT["robot.ctrl"])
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
        self.JNoise = np.zeros((n, 0))
        self.Xrc = self.Xref  # the reference the controller gets (latency: at t + horizon)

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

    def set_latency(self, i: int, cfg, dt: float) -> None:
        """Write robot ``i``'s latency (a :class:`~omnihinf.sim.latency.LatencyConfig`).

        Call after :meth:`set_filter` (the filter's history starts at its present state).
        """
        self.opts[_c.OPT_LATENCY] = max(int(self.opts[_c.OPT_LATENCY]), 2 if cfg.jitter > 0 else 1)
        o = _c.LAYOUT["robot.lat"] // 8
        self.R[i, o : o + 6] = [
            cfg.measurement_delay,
            cfg.age,
            cfg.horizon,
            cfg.jitter,
            1.0 if cfg.compensate else 0.0,
            0.0,
        ]
        _c._core.robot_latency_reset(
            self.R[i], cfg.actuator_delay, cfg.actuator_lag, cfg.assumed_delay, cfg.assumed_lag
        )

    def late_counters(self, i: int) -> dict:
        """Robot ``i``'s late-measurement counters (:data:`omnihinf.core.LATE_COUNTERS`)."""
        vals = _c.counters(self.R[i], "late", _c.LAYOUT["robot.late"])
        return {k: int(v) for k, v in zip(_c.LATE_COUNTERS, vals, strict=True)}

    def set_plant(self, i: int, model_block: np.ndarray) -> None:
        o = _c.LAYOUT["robot.plant"] // 8
        self.R[i, o : o + model_block.size] = model_block

    def run(self, k_end: int, k_noise: int, pool: ThreadPoolExecutor | None, threads: int) -> None:
        """Every running robot from ``Kpos`` towards ``k_end``.

        Threads over slices of robots, the GIL released in the core.
        """
        m = max(self.DNoise.shape[1], self.SNoise.shape[1], self.JNoise.shape[1])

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
                self.JNoise,
                self.Xrc,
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
    """Run the core over the chunks ``[previous end, end)``.

    ``draw(k0, m)`` fills the noise of the chunk, ``after(end, wall)`` runs after each chunk. A
    robot whose state stops being finite raises :class:`_Diverged`, or, with ``diverged`` (an (N,)
    int array, -1 for running), gets its step recorded there and is not advanced any further. A
    robot whose first Riccati solve fails raises :class:`RiccatiError`.
    """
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


class _nullpool:
    """Stand-in for a thread pool when the batch runs on one thread."""

    def __enter__(self):
        return None

    def __exit__(self, *exc) -> None:
        return None


# ------------------------------------------------------------------ one robot
def _core_parts(controller, plant, sensor, estimator, dist, rng):
    """``(ctrl buffer, plant model block, filter or None)`` where all have a C form, else None."""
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
    return cb, pm, fb


def _single_loop(plant, dt, K, x_ref, x0, sensor, limit, dist, timing, cb, pm, fb) -> _Loop:
    """The compiled loop of one robot, set up from its parts (:func:`compiled_loop`)."""
    lp = _Loop(
        1, K, x_ref, store_x=True, store_all=True, timing=timing, substeps=plant.substeps, dt=dt
    )
    lp.set_ctrl(0, cb.buf)
    lp.set_plant(0, pm)
    if limit is not None:
        lp.Lim[0] = limit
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
    return lp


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
    latency=None,
    x_ref_ctrl: np.ndarray | None = None,
    jitter_rng=None,
):
    """The compiled loop of :func:`omnihinf.sim.simulate.simulate`, or ``None``.

    The loop of :func:`omnihinf.sim.simulate.simulate` in the compiled core, or ``None`` when the
    set-up is not one it runs.

    It runs when every object in the loop declares a core capability: the controller a
    ``core_buffer`` (:class:`~omnihinf.control.HInfController` on the C backend
    without feed-forward), the plant a ``core_model`` (an
    :class:`~omnihinf.sim.plants.AnalyticPlant` integrating in C), the estimator (if any) a
    ``core_filter()`` (the H-infinity KF on the C path), and the sensor (if any) is a
    :class:`~omnihinf.sim.sensors.Sensor`. The caller has reset them; they are left as the
    Python loop leaves them (state, counters, last ``P``, ``K``, input, generators).

    ``latency`` (an active :class:`~omnihinf.sim.latency.LatencyConfig`) runs the loop
    with latency (``oh_loop.h``): ``x_ref_ctrl`` is the reference sampled at ``t +
    latency.horizon``, ``jitter_rng`` the generator of the sampling jitter.

    Returns
    -------
    tuple or None
        ``(X, X_hat, U, U_cmd, Y, step_time, x_final)`` as the Python loop fills them;
        ``step_time[k]`` is the wall time of the core's controller step (monotonic
        clock read around the call inside the loop).
    """
    parts = _core_parts(controller, plant, sensor, estimator, dist, rng)
    if parts is None:
        return None
    cb, pm, fb = parts
    c = controller
    lp = _single_loop(plant, dt, K, x_ref, x0, sensor, actuator_limit, dist, timing, cb, pm, fb)
    if latency is not None:
        lp.set_latency(0, latency, dt)
        if x_ref_ctrl is not None:
            lp.Xrc = np.ascontiguousarray(x_ref_ctrl, dtype=float)
    jit = latency is not None and latency.jitter > 0
    before = cb.counters.copy()
    fbefore = fb.counters.copy() if fb is not None else None

    def draw(k0: int, m: int) -> None:
        if dist is not None:
            lp.DNoise = rng.standard_normal((m, 3))[None, :, :]
        if sensor is not None:
            lp.SNoise = sensor.rng.standard_normal((m, 3))[None, :, :]
        if jit:
            lp.JNoise = jitter_rng.random(m)[None, :]

    def after(k1: int, wall: float) -> None:
        if progress is not None:
            progress(k1, K)

    try:
        _drive(lp, _chunk_ends(K, 1000), draw, None, 1, after)
    except _Diverged as d:
        raise SimulationError(
            f"simulation diverged at t = {d.k * dt:.3f} s (state not finite)", t=d.k * dt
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
            if latency is not None:
                lc = lp.late_counters(0)
                estimator.stats.late_updates += lc["late"]
                estimator.stats.dropped_old += lc["dropped_old"]
                estimator.stats.dropped_order += lc["dropped_order"]
                estimator.stats.skipped_updates += lc["missing"]
                estimator.stats.repredicts += lc["repredicts"]
    T = lp.Ts[0] if timing else np.zeros(K)
    return (lp.Xs[0], lp.Xhs[0], lp.Us[0], lp.Ucs[0], lp.Ys[0], T, lp.X[0].copy())

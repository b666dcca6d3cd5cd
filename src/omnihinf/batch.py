r"""Batch (Monte-Carlo) simulation: ``N`` independent robots advanced together.

Every robot ``n`` is the closed loop of :func:`omnihinf.simulation.simulate` with an
:class:`~omnihinf.controllers.HInfController` (internal model ``ctrl_models[n]``) and
an :class:`~omnihinf.plants.AnalyticPlant` (``plant_models[n]``, RK4), state feedback,
its own initial state, actuator limit, disturbance level and seed. Each period

.. math::
    u^{(n)}_k = \operatorname{clip}\big(-\tfrac{1}{r} B_n' P_n e^{(n)}_k,\ \pm u^{(n)}_{max}\big),
    \qquad x^{(n)}_{k+1} = \mathrm{RK4}\big(f_n, g_n, x^{(n)}_k, u^{(n)}_k,
    a^{(n)}_k\big)

with the disturbance acceleration ``a = [0, F_x/M, 0, F_y/M, 0, T_z/J]``,
``F = std * N(0, 1)`` drawn from robot ``n``'s own generator ``default_rng(seed_n)``.

The per-robot work runs in the compiled kernels :func:`omnihinf._kernels.batch_control`
and :func:`omnihinf._kernels.batch_plant` (``prange`` over robots, the same code as the
one-robot kernels), so the results are identical, bit for bit, to running the robots
one by one through ``simulate`` with the numba backends (``tests/test_batch.py``).
Newton failures (and the first step, which has no warm start) take the Schur cold
solve in Python, exactly as :class:`HInfController` does.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import _kernels as _k
from .angles import state_error
from .errors import ConfigError, RiccatiError
from .model import OmniModel
from .riccati import solve_hinf_care
from .trajectories import Reference
from .tuning import HInfWeights, tune


@dataclass
class BatchResult:
    """Outcome of :func:`simulate_batch`.

    Attributes
    ----------
    t : (K,) s.
    x, u : (N, K, 6), (N, K, 4) or None
        States and applied torques per robot and step (``store=True`` only).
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


def _per_robot(value, n: int, name: str) -> list:
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ConfigError(f"{name}: need {n} entries, got {len(value)}")
        return list(value)
    return [value] * n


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
        plant's form, i.e. a robust-control Monte-Carlo study).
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
        Keep the ``(N, K, .)`` state and torque histories (memory ``N K 80`` bytes).
    threads : int, optional
        numba threads for the robot loop (default: numba's setting).

    Returns
    -------
    BatchResult
    """
    if not _k.HAVE_NUMBA:
        raise ConfigError("simulate_batch needs numba: pip install 'omnihinf[fast]'")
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
    duration = reference.duration if duration is None else float(duration)
    K = int(round(duration / dt))
    if K < 1:
        raise ConfigError(f"--dt: {dt:g} s is longer than the run ({duration:g} s); reduce dt")
    if threads is not None:
        import numba

        numba.set_num_threads(int(threads))

    t_setup = time.perf_counter()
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
    # ---------------------------------------------------------------- plant set-up
    Pp = np.stack([_k.param_vector(m.params) for m in plants])
    Flags = np.array([[float(a), float(b), c] for a, b, c in map(_k.model_flags, plants)])
    Mass, Inertia = Pp[:, 0].copy(), Pp[:, 1].copy()
    lim = np.full(n, np.inf) if actuator_limit is None else \
        np.broadcast_to(np.asarray(actuator_limit, dtype=float), (n,)).copy()
    t = np.arange(K) * dt
    x_ref, _dx_ref = reference.sample(t)
    x_ref = np.ascontiguousarray(x_ref, dtype=float)
    X = np.empty((n, 6))
    X[:] = reference.initial_state() if x0 is None else np.asarray(x0, dtype=float)
    if seeds is None:
        seeds = np.arange(n)
    seeds = np.broadcast_to(np.asarray(seeds), (n,))
    dist = None
    if disturbance_std is not None:
        dist = np.broadcast_to(np.asarray(disturbance_std, dtype=float), (n, 3)).copy()
        rngs = [np.random.default_rng(int(s)) for s in seeds]
    Ext = np.zeros((n, 6))
    Ulast = np.zeros((n, 4))
    Xref = np.empty((n, 6))
    Xnew = np.empty((n, 6))
    Xs = np.empty((n, K, 6)) if store else None
    Us = np.empty((n, K, 4)) if store else None
    sq = np.zeros((n, 6))
    n_iter = np.zeros(n, dtype=np.int64)
    n_nfb = np.zeros(n, dtype=np.int64)
    n_fb = np.zeros(n, dtype=np.int64)
    cold_cache: dict = {}
    Uview = Work[:, _k.W_U:_k.W_L]
    chunk = 1000  # disturbance draws per generator call
    noise = None
    setup_s = time.perf_counter() - t_setup

    t0 = time.perf_counter()
    for k in range(K):
        if store:
            Xs[:, k] = X
        e = state_error(X, x_ref[k])
        sq += e * e
        Xref[:] = x_ref[k]
        _k.batch_control(X, Xref, Ulast, Pc, Cfg, Qs, Work, IWork)
        status = IWork[:, _k.I_STATUS]
        ok = status == _k.OK
        n_iter[ok] += IWork[ok, _k.I_ITERS]
        U = Uview.copy()
        if not ok.all():
            for i in np.flatnonzero(~ok):
                n_nfb[i] += 1
                U[i] = _cold(i, X[i], x_ref[k], Work[i], IWork[i], ws[i], n_fb, cold_cache,
                             Cfg[i, _k.C_ULIM])
        U = np.clip(U, -lim[:, None], lim[:, None])
        Ulast[:] = U
        if store:
            Us[:, k] = U
        if dist is not None:
            j = k % chunk
            if j == 0:
                m = min(chunk, K - k)
                noise = np.stack([g.standard_normal((m, 3)) for g in rngs], axis=1)
            F = dist * noise[j]
            Ext[:, 1] = F[:, 0] / Mass
            Ext[:, 3] = F[:, 1] / Mass
            Ext[:, 5] = F[:, 2] / Inertia
        _k.batch_plant(X, U, Pp, Flags, Ext, dt, substeps, Xnew)
        X, Xnew = Xnew, X
        if not np.all(np.isfinite(X)):
            bad = np.flatnonzero(~np.all(np.isfinite(X), axis=1))
            raise ConfigError(f"simulation diverged at t = {t[k]:.3f} s for robot(s) "
                              f"{bad[:5].tolist()} (state not finite)")
    wall = time.perf_counter() - t0
    return BatchResult(
        t=t, x=Xs, u=Us, x_final=X.copy(), rmse=np.sqrt(sq / K),
        newton_iterations=n_iter, newton_fallbacks=n_nfb, fallbacks=n_fb, wall_s=wall,
        robot_steps_per_s=n * K / wall if wall > 0 else float("inf"),
        info={"n": n, "steps": K, "dt": dt, "setup_s": setup_s, "reference": reference.name,
              "threads": _threads()},
    )


def _threads() -> int:
    import numba

    return int(numba.get_num_threads())


def _cold(i, x, xref, work, iwork, w, n_fb, cache, ulim) -> np.ndarray:
    """The cold-solve branch of ``HInfController`` for robot ``i`` (same arithmetic)."""
    v = _k.views(work)
    A, B = v["A"].copy(), v["B"].copy()
    key = (A.tobytes(), B.tobytes(), w.Q.tobytes(), w.r, w.rho)
    P = cache.get(key)
    if P is None:
        try:
            P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method="schur")
            if len(cache) < 64:
                cache[key] = P
        except (RiccatiError, np.linalg.LinAlgError) as exc:
            # the kernel restored the last good P unless there was none yet
            if iwork[_k.I_FACTORED] < 0:
                raise RiccatiError(f"robot {i}: first Riccati solve failed: {exc}") from exc
            n_fb[i] += 1
            P = v["P"].copy()
    v["P"][:] = P
    iwork[_k.I_FACTORED] = 0
    Kg = (B.T @ P) / w.r
    u = -Kg @ state_error(x, xref)
    return np.clip(u, -ulim, ulim)

r"""``OmniRobotVectorEnv``: ``N`` copies of :class:`~omnihinf.gym.OmniRobotEnv` stepped at once.

Made by ``gymnasium.make_vec("omnihinf/OmniRobot-v0", num_envs=N,
vectorization_mode="vector_entry_point", **env_kwargs)``. Copy ``i`` is the single
environment with the same keyword arguments: the same spaces, reward, termination and
truncation, ``reset(seed=s)`` seeding copy ``i`` with ``s + i`` (as
:class:`gymnasium.vector.SyncVectorEnv` does) and next-step autoreset
(``metadata["autoreset_mode"]``).

The plants advance together: the compiled core's RK4 over the ``(N, 6)`` state array in
one call (each copy with its own model block, so ``randomize > 0`` costs nothing extra;
the same arithmetic as the single environment's plant), or without the core one NumPy
RK4 (:func:`omnihinf.sim.plants.integrate`) through
:class:`~omnihinf.model.equations.OmniModel`'s broadcasting; the rewards and
observations are array expressions. With an estimator each copy's filter is updated in
turn. With ``faults`` or an active ``latency`` each copy steps the single environment's
:class:`~omnihinf.sim.stepper.Stepper` instead (its sensor, estimator, actuator stages and
plant, one copy after the other), so copy ``i`` is still the single environment. The
analytic plants (``plant="rigid"`` or ``"paper"``) only; rendering is not offered here
(use the single environment).
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from omnihinf import core as _c
from omnihinf.errors import ConfigError
from omnihinf.gym.env import OBS_BOUND, OBS_DIM, OmniRobotEnv
from omnihinf.model.angles import state_error
from omnihinf.model.equations import OmniModel
from omnihinf.sim.experiment import build_estimator
from omnihinf.sim.plants import integrate


class OmniRobotVectorEnv(VectorEnv):
    """``num_envs`` robots on one path (module docstring).

    Keyword arguments as :class:`~omnihinf.gym.OmniRobotEnv`.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        **kwargs,
    ) -> None:
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ConfigError(f"num_envs: need a whole number >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ConfigError(
                "render_mode: the vector environment does not render; render a single OmniRobotEnv"
            )
        if kwargs.get("plant", "rigid") not in ("rigid", "paper"):
            raise ConfigError(
                "plant: the vector environment runs the analytic plants; use 'rigid' or 'paper'"
            )
        self.max_episode_steps = max_episode_steps
        # one template environment: validation, configuration and the per-copy recipe
        self.template = OmniRobotEnv(**kwargs)
        lat = kwargs.get("latency")
        # faults or latency: each copy runs the single environment's stepper
        self.staged = kwargs.get("faults") is not None or bool(lat is not None and lat.active)
        self.num_envs = int(num_envs)
        self.render_mode = None
        self.single_observation_space = self.template.observation_space
        self.single_action_space = self.template.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        N = self.num_envs
        self.X = np.zeros((N, 6))
        self.X_hat = np.zeros((N, 6))
        self.A_prev = np.zeros((N, 4))
        self.k = np.zeros(N, dtype=np.int64)
        self.seeds = np.zeros(N, dtype=np.int64)
        self._gens: list = [None] * N
        self._autoreset = np.zeros(N, dtype=bool)
        self._ready = False

    # ------------------------------------------------------------ per copy
    def _reset_copy(self, i: int, seed: int | None) -> None:
        tpl = self.template
        if seed is not None or self._gens[i] is None:
            self._gens[i], _ = seeding.np_random(seed)
        ep = int(seed) if seed is not None else int(self._gens[i].integers(0, 2**31 - 1))
        self.seeds[i] = ep
        if tpl.spread > 0.0:
            from omnihinf.sim.randomize import draw_params

            pp = draw_params(tpl.params, tpl.spread, ep, 0)
        else:
            pp = tpl.params
        self._models[i] = OmniModel(pp, tpl._opts["plant"])
        if self._mblocks is not None:
            self._mblocks[i] = _c.model_block(self._models[i])
        if self.staged:
            st = self._steppers[i] = tpl.make_stepper(ep, pp)
            self._sensors[i], self._ests[i] = st.sensor, st.estimator
            self.X[i] = st.reset(tpl.reference.initial_state())
        else:
            sensor, est = build_estimator(tpl.run_config(ep, pp))
            if sensor is not None:
                sensor.reset()
                est.reset(tpl.reference.initial_state())
            self._sensors[i], self._ests[i] = sensor, est
            self.X[i] = tpl.reference.initial_state()
        self.k[i] = 0
        self.A_prev[i] = 0.0

    def _observe(self, idx) -> np.ndarray:
        for i in idx:
            if self.staged:
                self.X_hat[i] = self._steppers[i].observe(int(self.k[i]), self.X[i])[0]
            elif self._ests[i] is not None:
                self.X_hat[i] = self._ests[i].update(self._sensors[i].measure(self.X[i]))
        if self._ests[0] is None:
            self.X_hat[idx] = self.X[idx]
        k = self.k[idx]
        obs = np.concatenate([self.X_hat[idx], self._xr[k], self._dxr[k], self.A_prev[idx]], axis=1)
        return np.clip(np.nan_to_num(obs, nan=0.0), -OBS_BOUND, OBS_BOUND)

    # ------------------------------------------------------------ API
    def reset(self, *, seed=None, options: dict | None = None):
        """Reset every copy; ``seed`` an int (copy ``i`` gets ``seed + i``) or a list."""
        super().reset(seed=seed)
        tpl = self.template
        if options:
            tpl.reset(options=options)  # validates and reconfigures the path / robot
        N = self.num_envs
        seeds: list[int | None]
        if seed is None:
            seeds = [None] * N
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(N)]
        else:
            seeds = list(seed)
            if len(seeds) != N:
                raise ConfigError(f"seed: expected {N} seeds, got {len(seeds)}")
        self._xr, self._dxr = tpl._xr, tpl._dxr
        self.Q, self.r, self.u_max, self.dt = tpl.Q, tpl.r, tpl.u_max, tpl.dt
        self.n_steps = tpl.n_steps
        self._models: list = [None] * N
        # the plants' model blocks for the core's batched RK4 (the single env's plant)
        self._mblocks = _c.new("model", N) if _c.HAVE_CORE else None
        self._sensors: list = [None] * N
        self._ests: list = [None] * N
        self._steppers: list = [None] * N
        for i in range(N):
            self._reset_copy(i, seeds[i])
        self._shared = tpl.spread == 0.0
        self._autoreset[:] = False
        self._ready = True
        all_idx = np.arange(N)
        return self._observe(all_idx), self._infos(all_idx)

    def step(self, actions):
        """Step every copy (copies that ended last step are reset instead)."""
        if not self._ready:
            raise ConfigError("step: call reset() before step()")
        N, tpl = self.num_envs, self.template
        a = np.clip(np.asarray(actions, dtype=float).reshape(N, 4), -1.0, 1.0)
        if not np.all(np.isfinite(a)):
            raise ConfigError("actions: contain NaN or infinity; pass finite numbers")
        rew = np.zeros(N)
        term = np.zeros(N, dtype=bool)
        trunc = np.zeros(N, dtype=bool)
        diverged = np.zeros(N, dtype=bool)
        done = self._autoreset
        run = np.flatnonzero(~done)
        obs = np.zeros((N, OBS_DIM))
        if run.size:
            sel = slice(None) if run.size == N else run  # basic indexing when all run
            U = self.u_max * a[sel]
            E = state_error(self.X[sel], self._xr[self.k[sel]])
            rew[sel] = (
                -0.5
                * (np.einsum("ni,ij,nj->n", E, self.Q, E) + self.r * np.einsum("ni,ni->n", U, U))
                * self.dt
            )
            if self.staged:  # the single environment's stages, copy by copy
                for j, i in enumerate(run):
                    self.X[i] = self._steppers[i].actuate(int(self.k[i]), U[j])[1]
            else:
                self._advance(sel, run, U)
            self.k[sel] += 1
            self.A_prev[sel] = a[sel]
            Xr = self.X[sel]
            bad = ~(np.all(np.isfinite(Xr), axis=1) & np.all(np.abs(Xr) < OBS_BOUND, axis=1))
            diverged[sel] = bad
            ok = run[~bad]
            if ok.size:
                osel = slice(None) if ok.size == N else ok
                obs[osel] = self._observe(ok if ok.size < N else np.arange(N))
                E = state_error(self.X[osel], self._xr[self.k[osel]])
                term[osel] = (np.hypot(E[:, 0], E[:, 2]) > tpl.max_position_error) | (
                    np.abs(E[:, 4]) > tpl.max_heading_error
                )
            term[run[bad]] = True
            trunc[sel] = ~term[sel] & (self.k[sel] >= self.n_steps)
        reset_idx = np.flatnonzero(done)
        for i in reset_idx:
            self._reset_copy(int(i), None)
        if reset_idx.size:
            obs[reset_idx] = self._observe(reset_idx)
        self._autoreset = term | trunc
        infos = self._infos(np.arange(N))
        infos["diverged"], infos["_diverged"] = diverged, np.ones(N, dtype=bool)
        return obs, rew, term, trunc, infos

    def _advance(self, sel, run, U) -> None:
        """Filter predictions and the plants' RK4 of the running copies (no faults/latency)."""
        if self._ests[0] is not None:
            for j, i in enumerate(run):
                self._ests[i].predict(U[j])
        sub = self.template._opts["substeps"]
        if self._mblocks is not None:  # the core's RK4, row by row (as AnalyticPlant)
            Xn = np.empty((len(U), 6))
            _c._core.rk4_batch(
                np.ascontiguousarray(self._mblocks[sel]),
                np.ascontiguousarray(self.X[sel]),
                np.ascontiguousarray(U),
                self.dt,
                sub,
                Xn,
            )
            self.X[sel] = Xn
        elif self._shared:
            self.X[sel] = integrate(self._models[0], self.X[sel], U, self.dt, sub)
        else:
            for j, i in enumerate(run):
                self.X[i] = integrate(self._models[i], self.X[i], U[j], self.dt, sub)

    def _infos(self, idx) -> dict:
        k = self.k[idx]
        out = {
            "t": k * self.dt,
            "step": k.copy(),
            "x": self.X[idx].copy(),
            "x_ref": self._xr[k].copy(),
            "error": state_error(self.X[idx], self._xr[k]),
            "episode_seed": self.seeds[idx].copy(),
        }
        mask = np.ones(len(idx), dtype=bool)
        out.update({f"_{key}": mask for key in list(out)})
        return out

    def close_extras(self, **kwargs) -> None:
        """Close the template environment (its renderer)."""
        self.template.close()


__all__ = ["OmniRobotVectorEnv"]

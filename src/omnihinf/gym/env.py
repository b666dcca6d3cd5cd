r"""``OmniRobotEnv``: the closed loop of :func:`omnihinf.simulate` with the controller cut out.

One environment step is one control period ``dt`` of the loop stepper that
:func:`omnihinf.sim.simulate.simulate` runs (:class:`~omnihinf.sim.stepper.Stepper`, see
:meth:`OmniRobotEnv.make_stepper`), with the agent as the controller: at ``t_k = k dt``
the sensor measures ``x_k``, the estimator updates (the observation is taken here), the
agent returns the action, the torques are applied, the estimator predicts with them and
the plant advances over ``[t_k, t_k + dt)`` with the torques held (zero-order hold).

Observation (``float64``, shape ``(22,)``)
    ``[x_hat (6), x_ref (6), dx_ref (6), a_prev (4)]``: the state the controller may use
    (the estimate of the filter, or the true state with ``estimator="none"``), the
    reference state at ``t_k`` and its time derivative, and the last applied action
    (normalised, zeros after a reset). States are ``[x, xdot, y, ydot, theta,
    thetadot]`` in m, m/s, rad, rad/s; the heading is not wrapped. Every entry lies
    within ``±OBS_BOUND``; a state beyond it ends the episode (divergence).
Action (``float32``, shape ``(4,)``, in ``[-1, 1]``)
    The four motor torques as fractions of ``u_max``: ``u = u_max * clip(a, -1, 1)`` (N m).
Reward
    The paper's quadratic cost over the step, negated:
    ``r_k = -(1/2) (e_k' Q e_k + r u_k' u_k) dt`` with ``e_k = x_k - x_ref(t_k)`` (true
    state, heading wrapped) and ``Q``, ``r`` the controller's default weights
    (:func:`omnihinf.control.tuning.tune` of the nominal robot and ``dt``).
``terminated``
    The position error ``hypot(e_x, e_y)`` exceeds ``max_position_error`` (m), the
    wrapped heading error exceeds ``max_heading_error`` (rad), or the state is not
    finite or leaves ``±OBS_BOUND``.
``truncated``
    The end of the path (``duration / dt`` steps).

``reset(seed=s)`` makes the episode's seed ``s`` (otherwise the next integer drawn from
the environment's generator): the sensor noise is that of ``omnihinf simulate --seed
s`` and, with ``randomize > 0``, the plant's parameters are
:func:`omnihinf.sim.randomize.draw_params` ``(nominal, randomize, s, 0)``.
``options={"path": ..., "params": ...}`` switches the path or the nominal robot from
this episode on.

``latency`` (a :class:`~omnihinf.sim.latency.LatencyConfig`) gives the plant the latency
of :func:`~omnihinf.sim.simulate.simulate`: the sensor reads the state ``measurement_delay``
ago (the estimator is told the age), the torques pass the drive's dead time and lag,
the sampling instants jitter. The agent is the controller, so no state is predicted
ahead for it; the observation is the estimate at ``t_k``.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from omnihinf._validation import as_positive
from omnihinf.control.tuning import tune
from omnihinf.errors import ConfigError
from omnihinf.model.angles import state_error
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import RobotParams
from omnihinf.sim.experiment import RunConfig, build_estimator
from omnihinf.sim.references import Reference, get_reference
from omnihinf.sim.stepper import Stepper

#: Bound of every observation entry; a state beyond it is a divergence.
OBS_BOUND = 1.0e4
OBS_DIM = 22
#: Default termination bounds: position error (m) and heading error (rad).
MAX_POSITION_ERROR = 0.5
MAX_HEADING_ERROR = math.pi / 2


def as_params(value, name: str = "params") -> RobotParams:
    """``RobotParams`` from ``None`` (defaults), a ``RobotParams``, a preset name or a TOML file."""
    from omnihinf.model.params import PRESETS

    if value is None:
        return RobotParams()
    if isinstance(value, RobotParams):
        return value
    if isinstance(value, str) and value in PRESETS:
        return PRESETS[value]
    if isinstance(value, str) or hasattr(value, "__fspath__"):
        return RobotParams.from_toml(value)
    raise ConfigError(
        f"{name}: expected RobotParams, a preset name or a TOML file, got {type(value).__name__}"
    )


def as_reference(value, name: str = "path") -> Reference:
    """A :class:`~omnihinf.sim.references.Reference` from itself, a built-in name or a CSV."""
    if isinstance(value, Reference):
        return value
    if not isinstance(value, str) and not hasattr(value, "__fspath__"):
        raise ConfigError(f"{name}: expected a path name or a CSV file, got {value!r}")
    return get_reference(str(value))


def check_randomize(value) -> float:
    """The parameter spread of ``randomize`` (``False``/``0``: off; ``True``: 0.2)."""
    if value is True:
        return 0.2
    if value is False or value is None:
        return 0.0
    v = as_positive(value, "randomize", allow_zero=True)
    if v >= 1.0:
        raise ConfigError(f"randomize: need 0 <= spread < 1 (a fraction of nominal), got {v}")
    return v


class OmniRobotEnv(gym.Env):
    """Four-wheel omni robot following a path (module docstring for the spaces).

    Parameters
    ----------
    path : str or Reference
        Built-in path (``path1..6``, ``setpoint1..6``) or a CSV file ``t,x,y,theta``.
    params : RobotParams, str or None
        Nominal robot: ``RobotParams``, a preset name or a TOML file (default robot).
    dt : float
        Control period, s.
    noise : (float, float) or None
        Sensor noise ``(position std m, heading std rad)``; needs an estimator.
    estimator : {"none", "hinf", "ekf"}
        The filter whose estimate is observed (``"none"``: the true state).
    faults : omnihinf.sim.faults.FaultConfig or None
        Measurement, actuator and timing faults (the controller-side ``riccati_fail``
        and ``fault_aware`` belong to the policy and are refused here).
    randomize : float or bool
        Half-width of the per-episode uniform draws of the plant's M, J and friction, a
        fraction of nominal (``True``: 0.2, as ``omnihinf montecarlo``); the nominal
        robot stays what a policy should assume.
    model, plant : {"rigid", "paper"}
        Model form of the reward's tuning and of the plant (``plant`` also
        ``"mujoco"``).
    duration : float or None
        Episode length, s (default: the path's own).
    substeps : int
        RK4 substeps of the plant per period.
    max_position_error, max_heading_error : float
        Termination bounds, m and rad.
    render_mode : {None, "rgb_array", "human"}
    latency : omnihinf.sim.latency.LatencyConfig, optional
        Late measurements, a slow drive, jitter (module docstring).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 30}

    def __init__(
        self,
        path="path1",
        params=None,
        dt: float = 1e-3,
        noise=None,
        estimator: str = "none",
        faults=None,
        randomize=0.0,
        latency=None,
        model: str = "rigid",
        plant: str = "rigid",
        duration: float | None = None,
        substeps: int = 4,
        max_position_error: float = MAX_POSITION_ERROR,
        max_heading_error: float = MAX_HEADING_ERROR,
        render_mode: str | None = None,
    ) -> None:
        self.dt = as_positive(dt, "dt")
        self.spread = check_randomize(randomize)
        self.max_position_error = as_positive(max_position_error, "max_position_error")
        self.max_heading_error = as_positive(max_heading_error, "max_heading_error")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(
                f"render_mode: unknown {render_mode!r}; use 'rgb_array', 'human' or None"
            )
        if faults is not None and (
            bool(getattr(faults, "riccati_fail", 0.0)) or getattr(faults, "fault_aware", False)
        ):
            raise ConfigError(
                "faults: riccati_fail and fault_aware act on the controller, "
                "which is the agent here; leave them off in the environment"
            )
        self.render_mode = render_mode
        self._opts = dict(
            noise=None if noise is None else tuple(noise),
            estimator=estimator,
            faults=faults,
            model=model,
            plant=plant,
            duration=duration,
            substeps=int(substeps),
            latency=latency,
        )
        self._configure(as_reference(path), as_params(params))
        self._check_config()
        hi = np.full(OBS_DIM, OBS_BOUND)
        self.observation_space = gym.spaces.Box(-hi, hi, dtype=np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self._renderer: Any = None  # a gym.render.TopView once render() is first called
        self._k: int | None = None

    # ------------------------------------------------------------ configuration
    def _configure(self, reference: Reference, params: RobotParams) -> None:
        self.reference, self.params = reference, params
        duration = self._opts["duration"]
        self.duration = (
            reference.duration if duration is None else as_positive(duration, "duration")
        )
        self.n_steps = int(round(self.duration / self.dt))
        if self.n_steps < 1:
            raise ConfigError(
                f"dt: {self.dt:g} s is longer than the run ({self.duration:g} s); reduce dt"
            )
        w = tune(params, self.dt, self._opts["model"])
        self.Q, self.r = w.Q, w.r
        self.u_max = params.u_max
        t = np.arange(self.n_steps + 1) * self.dt
        self._xr, self._dxr = reference.sample(t)

    def run_config(self, seed: int, plant_params: RobotParams | None = None) -> RunConfig:
        """The run configuration of an episode with this seed.

        The :class:`~omnihinf.sim.experiment.RunConfig` of an episode with this seed (the one
        ``omnihinf simulate`` runs for the same settings).
        """
        o = self._opts
        return RunConfig(
            path=self.reference.name,
            params=self.params,
            plant_params=plant_params,
            model=o["model"],
            plant=o["plant"],
            dt=self.dt,
            duration=o["duration"],
            seed=int(seed),
            substeps=o["substeps"],
            estimator=o["estimator"],
            noise=o["noise"],
            faults=o["faults"],
            latency=o["latency"],
        )

    def _check_config(self) -> None:
        cfg = self.run_config(0)
        if cfg.latency is not None:
            from omnihinf.sim.stepper import check_latency

            has_est = True if cfg.estimator != "none" else None
            check_latency(cfg.latency, self.dt, self.duration, has_est, cfg.faults)
        if cfg.faults is not None:
            from omnihinf.sim.faults import check_faults

            check_faults(cfg.faults, self.dt, cfg.estimator != "none")

    def make_stepper(self, seed: int, plant_params: RobotParams) -> Stepper:
        """The loop of an episode: :func:`~omnihinf.simulate`'s stages without a controller.

        A :class:`~omnihinf.sim.stepper.Stepper` with the episode's plant, sensor,
        estimator, faults and latency (the agent is the controller, so no state is
        predicted ahead); not yet reset.
        """
        cfg = self.run_config(seed, plant_params)
        sensor, estimator = build_estimator(cfg)
        lat = cfg.latency
        return Stepper(
            self._make_plant(plant_params),
            self.dt,
            sensor=sensor,
            estimator=estimator,
            limit=None if cfg.faults is None else plant_params.u_max,
            seed=seed,
            faults=cfg.faults,
            latency=lat if lat is not None and lat.active else None,
            model=self.model,
        )

    def _make_plant(self, pp: RobotParams):
        o = self._opts
        if o["plant"] == "mujoco":
            from omnihinf.mujoco.plant import MujocoPlant

            return MujocoPlant(pp)
        from omnihinf.sim.plants import AnalyticPlant

        return AnalyticPlant(OmniModel(pp, o["plant"]), substeps=o["substeps"])

    # ------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode (module docstring: seeds and ``options``)."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"path", "params"}
        if unknown:
            raise ConfigError(f"options: unknown key(s) {sorted(unknown)}; use 'path', 'params'")
        if options:
            self._configure(
                as_reference(options.get("path", self.reference)),
                as_params(options.get("params", self.params), "options['params']"),
            )
        ep_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        self.episode_seed = ep_seed
        if self.spread > 0.0:
            from omnihinf.sim.randomize import draw_params

            self.plant_params = draw_params(self.params, self.spread, ep_seed, 0)
        else:
            self.plant_params = self.params
        self.stepper = self.make_stepper(ep_seed, self.plant_params)
        self.plant = self.stepper.plant
        self.sensor, self.estimator = self.stepper.sensor, self.stepper.estimator
        self.x = self.stepper.reset(self.reference.initial_state())
        self._k, self._t = 0, 0.0
        self._a_prev = np.zeros(4)
        self._trail = [self.x[[0, 2]].copy()]
        obs = self._observe()
        if self.render_mode == "human":
            self.render()
        return obs, self._info()

    def step(self, action):
        """Apply ``action`` for one period; ``(obs, reward, terminated, truncated, info)``."""
        if self._k is None:
            raise ConfigError("step: call reset() before step()")
        a = np.clip(np.asarray(action, dtype=float).reshape(4), -1.0, 1.0)
        if not np.all(np.isfinite(a)):
            raise ConfigError("action: contains NaN or infinity; pass four finite numbers")
        u = self.u_max * a
        e = state_error(self.x, self._xr[self._k])
        reward = -0.5 * (e @ self.Q @ e + self.r * (u @ u)) * self.dt
        u_plant, self.x = self.stepper.actuate(self._k, u)
        self._k += 1
        self._t = self._k * self.dt
        self._a_prev = a
        self._u = u_plant
        if self.render_mode is not None:
            self._trail.append(self.x[[0, 2]].copy())
        diverged = not (np.all(np.isfinite(self.x)) and np.all(np.abs(self.x) < OBS_BOUND))
        if diverged:
            obs = np.zeros(OBS_DIM)
            terminated = True
        else:
            obs = self._observe()
            terminated = self._beyond_bounds()
        truncated = (not terminated) and self._k >= self.n_steps
        if self.render_mode == "human":
            self.render()
        info = self._info()
        info["diverged"] = diverged
        return obs, float(reward), bool(terminated), bool(truncated), info

    # ------------------------------------------------------------ pieces
    def _observe(self) -> np.ndarray:
        self.x_hat, _ = self.stepper.observe(int(self._k or 0), self.x)
        k = self._k
        obs = np.concatenate([self.x_hat, self._xr[k], self._dxr[k], self._a_prev])
        return np.clip(np.nan_to_num(obs, nan=0.0), -OBS_BOUND, OBS_BOUND)

    def _beyond_bounds(self) -> bool:
        e = state_error(self.x, self._xr[self._k])
        return bool(
            math.hypot(e[0], e[2]) > self.max_position_error or abs(e[4]) > self.max_heading_error
        )

    def _info(self) -> dict:
        k = self._k
        return {
            "t": self._t,
            "step": k,
            "x": self.x.copy(),
            "x_ref": self._xr[k].copy(),
            "error": state_error(self.x, self._xr[k]),
            "episode_seed": self.episode_seed,
        }

    @property
    def model(self) -> OmniModel:
        """The nominal model (what a model-based policy should assume)."""
        return OmniModel(self.params, self._opts["model"])

    def render(self):
        """``"rgb_array"``: an ``(H, W, 3)`` uint8 top view; ``"human"``: a window."""
        if self.render_mode is None:
            gym.logger.warn("render: no render_mode was given at construction")
            return None
        if self._renderer is None:
            from omnihinf.gym.render import TopView

            self._renderer = TopView(
                human=self.render_mode == "human", fps=self.metadata["render_fps"]
            )
        if self._k is None:
            raise ConfigError("render: call reset() before render()")
        ref_xy = self._xr[:, [0, 2]]
        return self._renderer.draw(
            self.x, self._xr[self._k], ref_xy, np.array(self._trail), self.params.d, self._t
        )

    def close(self) -> None:
        """Close the renderer's window, if one is open."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

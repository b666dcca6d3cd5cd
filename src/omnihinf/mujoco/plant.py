"""The MuJoCo robot as a plant: :class:`MujocoPlant` and the ripple measurement.

:class:`MujocoPlant` loads the MJCF that :func:`omnihinf.mujoco.mjcf.build_mjcf`
generates (geometry, inertia compensation and friction map: :mod:`omnihinf.mujoco.mjcf`)
and follows the :class:`~omnihinf.sim.plants.Plant` protocol, so that
:func:`omnihinf.sim.simulate.simulate` drives it unchanged (``--plant mujoco``).
:func:`measure_ripple` measures the rolling-radius ripple of the generated wheel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from omnihinf._validation import as_array, as_positive
from omnihinf.errors import ConfigError, SimulationError
from omnihinf.model.params import RobotParams
from omnihinf.mujoco.mjcf import (
    GRAVITY,
    WHEEL_ANGLES,
    FrictionMap,
    MujocoOptions,
    _ids,
    build_mjcf,
    friction_map,
    import_mujoco,
    predicted_ripple,
    rolling_velocities,
)
from omnihinf.sim.plants import _u_limit

__all__ = [
    "GRAVITY",
    "WHEEL_ANGLES",
    "FrictionMap",
    "MujocoOptions",
    "MujocoPlant",
    "RippleReport",
    "build_mjcf",
    "friction_map",
    "import_mujoco",
    "measure_ripple",
    "predicted_ripple",
    "rolling_velocities",
]


# ---------------------------------------------------------------------- plant
class MujocoPlant:
    """The MuJoCo robot as a :class:`~omnihinf.sim.plants.Plant` (``--plant mujoco``).

    Parameters
    ----------
    params : RobotParams or OmniModel, optional
        Physical parameters the MJCF is generated from (a model's ``params``: the model
        object of the controller can serve the plant too).
    opts : MujocoOptions, optional
        Modelling choices.
    u_limit : float, None or "params"
        Actuator limit in N m that :func:`~omnihinf.sim.simulate.simulate` applies when
        it is not given one (``"params"``: ``params.u_max``; ``None``: none beyond the
        MJCF's ``ctrlrange``).

    Notes
    -----
    ``advance(u, dt)`` holds the motor torques ``u`` (N m, clipped by MuJoCo to
    ``+-u_max``) for ``dt`` seconds in ``round(dt / timestep)`` equal MuJoCo steps and
    returns the chassis state ``[x, xdot, y, ydot, theta, thetadot]`` (world frame, the
    heading unwrapped). ``reset(x0)`` puts the chassis at ``x0`` with the suspension
    settled, the wheels at angle 0 (a roller straight down) and the wheels and bottom
    rollers spinning as rolling without slip requires.
    """

    name = "mujoco"

    def __init__(
        self,
        params: RobotParams | None = None,
        opts: MujocoOptions | None = None,
        u_limit: float | str | None = "params",
    ) -> None:
        self.mujoco = import_mujoco()
        if params is not None and not isinstance(params, RobotParams):
            params = getattr(params, "params", params)  # an OmniModel
        if params is not None and not isinstance(params, RobotParams):
            raise ConfigError(
                f"params: expected RobotParams or OmniModel, got {type(params).__name__}"
            )
        self.params = params if params is not None else RobotParams()
        self.opts = opts if opts is not None else MujocoOptions()
        self.xml = build_mjcf(self.params, self.opts)
        self.model = self.mujoco.MjModel.from_xml_string(self.xml)
        self.data = self.mujoco.MjData(self.model)
        self.ids = _ids(self.model)
        self.u_limit = _u_limit(u_limit, self.params.u_max)  # MJCF ctrlrange: +-u_max too
        self._nominal_dt = self.model.opt.timestep
        self._settled = self._settle()
        self.x = np.zeros(6)

    def _settle(self) -> np.ndarray:
        """Suspension positions at rest (chassis held still), one per wheel."""
        mj, m, d = self.mujoco, self.model, self.data
        mj.mj_resetData(m, d)
        for _ in range(int(round(0.3 / m.opt.timestep))):
            mj.mj_step(m, d)
            d.qvel[:] = 0.0
            d.qpos[self.ids.base_qpos] = 0.0
        return d.qpos[self.ids.susp_qpos].copy()

    def write_xml(self, path: str | Path) -> Path:
        """Write the generated MJCF to ``path``; returns the path."""
        from omnihinf.io import atomic_write_text

        atomic_write_text(path, self.xml)
        return Path(path)

    def state(self) -> np.ndarray:
        """Chassis state ``[x, xdot, y, ydot, theta, thetadot]``."""
        q = self.data.qpos[self.ids.base_qpos]
        v = self.data.qvel[self.ids.base_dof]
        return np.array([q[0], v[0], q[1], v[1], q[2], v[2]])

    def reset(self, x0) -> np.ndarray:
        """Start at ``x0`` (6,), see the class notes; returns the state."""
        x0 = as_array(x0, "x0", (6,))
        mj, m, d = self.mujoco, self.model, self.data
        mj.mj_resetData(m, d)
        d.qpos[self.ids.base_qpos] = x0[[0, 2, 4]]
        d.qpos[self.ids.susp_qpos] = self._settled
        d.qvel[self.ids.base_dof] = x0[[1, 3, 5]]
        rv = rolling_velocities(self.params, self.opts, x0[[1, 3, 5]], float(x0[4]))
        d.qvel[self.ids.wheel_dof] = rv["wheel"]
        d.qvel[self.ids.bottom_roller_dof] = rv["roller"]
        mj.mj_forward(m, d)
        self.x = self.state()
        return self.x.copy()

    def advance(self, u, dt: float) -> np.ndarray:
        """Hold ``u`` (4,) N m for ``dt`` s; returns the new chassis state (6,)."""
        dt = as_positive(dt, "dt")
        n = max(1, int(round(dt / self._nominal_dt)))
        self.model.opt.timestep = dt / n
        self.data.ctrl[:] = np.asarray(u, dtype=float)
        step = self.mujoco.mj_step
        for _ in range(n):
            step(self.model, self.data)
        self.x = self.state()
        if not np.all(np.isfinite(self.x)):
            raise SimulationError(
                "MuJoCo plant: simulation diverged (state not finite); "
                "reduce MujocoOptions.timestep"
            )
        return self.x.copy()

    # -------------------------------------------------------------- diagnostics
    def wheel_speeds(self) -> np.ndarray:
        """Wheel spin rates 1..4, rad/s."""
        return self.data.qvel[self.ids.wheel_dof].copy()

    def normal_loads(self) -> np.ndarray:
        """Total normal contact force on each wheel's rollers, N."""
        mj, m, d = self.mujoco, self.model, self.data
        loads = np.zeros(4)
        f6 = np.zeros(6)
        for c in range(d.ncon):
            con = d.contact[c]
            g = con.geom2 if m.geom_bodyid[con.geom1] == 0 else con.geom1
            body = m.body(m.geom_bodyid[g]).name
            if body.startswith("roller"):
                mj.mj_contactForce(m, d, c, f6)
                loads[int(body[6]) - 1] += f6[0]
        return loads


@dataclass
class RippleReport:
    """Measured rolling-radius ripple (see :func:`measure_ripple`).

    Attributes
    ----------
    predicted : float
        ``R_c (1 - cos(pi/N))``, m.
    geometric : float
        Peak-to-peak of the lowest roller-sphere bottom below the wheel centre over a
        kinematic sweep of the wheel angle, m.
    rolling : float
        Peak-to-peak of the measured rolling radius ``v / w_wheel`` of a driving wheel
        while the robot rolls along body x, m.
    rolling_mean : float
        Mean measured rolling radius, m.
    load_ripple : float
        Peak-to-peak of one wheel's normal load relative to ``M g / 4`` while rolling.
    """

    predicted: float
    geometric: float
    rolling: float
    rolling_mean: float
    load_ripple: float
    extra: dict = field(default_factory=dict)


def measure_ripple(
    params: RobotParams | None = None,
    opts: MujocoOptions | None = None,
    speed: float = 0.3,
    duration: float = 1.0,
) -> RippleReport:
    """Measure the rolling-radius ripple of the generated wheel, geometrically and rolling.

    The rolling measurement starts the robot at ``speed`` m/s along body x, holds the
    motor torques that balance the analytic friction at that speed, and records, after
    0.2 s, ``xdot / w_4`` (wheel 4 drives along +x) and wheel 4's normal load.
    """
    params = params if params is not None else RobotParams()
    plant = MujocoPlant(params, opts)
    mj, m, d, ids = plant.mujoco, plant.model, plant.data, plant.ids
    # geometric sweep of wheel 1 over two roller pitches (chassis at rest)
    mj.mj_resetData(m, d)
    N = plant.opts.n_rollers
    rho = plant.opts.roller_ratio * params.r
    wheel_body = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "wheel1")
    roller_geoms = [
        g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name.startswith("roller1_")
    ]
    height_list = []
    for ang in np.linspace(0.0, 4.0 * math.pi / N, 201):
        d.qpos[ids.wheel_qpos[0]] = ang
        mj.mj_kinematics(m, d)
        zc = d.xpos[wheel_body][2]
        height_list.append(zc - (min(d.geom_xpos[g][2] for g in roller_geoms) - rho))
    heights = np.array(height_list)
    # rolling along body x
    x0 = np.array([0.0, speed, 0.0, 0.0, 0.0, 0.0])
    plant.reset(x0)
    p = params
    f_need = p.Bv * speed + p.Cv  # N along x
    u = f_need * p.r / (2.0 * p.I)
    dt = 1e-3
    rr_list, load_list = [], []
    for k in range(int(round(duration / dt))):
        x = plant.advance(np.array([0.0, -u, 0.0, u]), dt)
        if k * dt >= 0.2:
            rr_list.append(x[1] / plant.wheel_speeds()[3])
            load_list.append(plant.normal_loads()[3])
    rr, load = np.array(rr_list), np.array(load_list)
    n0 = p.M * GRAVITY / 4.0
    return RippleReport(
        predicted=predicted_ripple(params, plant.opts),
        geometric=float(heights.max() - heights.min()),
        rolling=float(rr.max() - rr.min()),
        rolling_mean=float(rr.mean()),
        load_ripple=float((load.max() - load.min()) / n0),
        extra={"load_mean": float(load.mean()), "speed_end": float(x[1])},
    )

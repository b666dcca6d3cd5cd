r"""The four-wheel omni robot in MuJoCo: a plant on physics we did not write.

:func:`build_mjcf` generates an MJCF model from a :class:`~omnihinf.model.params.RobotParams`;
:class:`MujocoPlant` follows the :class:`~omnihinf.sim.plants.Plant` protocol so that
:func:`omnihinf.sim.simulate.simulate` drives it unchanged (``--plant mujoco``).

Geometry (``docs/mujoco.md`` has the reasoning and the measured figures)
------------------------------------------------------------------------
* Chassis: planar joints ``x``, ``y`` (slides along the world axes) and ``yaw`` (hinge
  about world z) at the height ``r`` of the wheel centres. Roll, pitch and heave of the
  chassis are not modelled (flat floor); each wheel instead sits on a vertical
  suspension slide with a preloaded spring, so that the four normal loads stay close to
  ``M g / 4`` whatever the roller phase.
* Wheel ``i`` (1..4) sits at the angle ``a_i = (i - 1) 90 deg`` at distance ``d``; its
  spin axis points to the centre (``-[cos a_i, sin a_i, 0]``), so a positive torque
  pushes the robot along the tangent ``t_i = [-sin a_i, cos a_i, 0]``: wheel 1 along
  +y, wheel 2 along -x, wheel 3 along -y, wheel 4 along +x, all four counter-clockwise,
  exactly ``F_v = f4 - f2``, ``F_vn = f1 - f3``, ``T = d (f1 + f2 + f3 + f4)`` of
  :mod:`omnihinf.model.equations`.
* Each wheel carries ``N`` passive rollers: contact spheres of radius
  ``rho = roller_ratio r`` whose centres lie on a circle of radius ``R_c = r - rho``,
  each on its own hinge along the local tangent of that circle. With the lowest roller
  at an angle ``phi`` from the vertical, the wheel centre stands at
  ``h(phi) = R_c cos(phi) + rho`` and that is also the rolling radius, so the ripple is

  .. math:: \Delta r = R_c \left(1 - \cos\frac{\pi}{N}\right),

  0.086 mm (0.17 % of r) for the defaults ``N = 24``, ``rho = 0.8 r``.
* Motors: ``<motor gear="I" ctrlrange="-u_max u_max">`` on each wheel hinge: the
  control is the motor torque ``u_i`` (N m), the wheel torque ``I u_i``.

Inertia
-------
Wheels, rollers and suspension carriers have mass; the chassis mass and yaw inertia are
chosen so that the *effective* inertias of the rolling robot (including the spin of the
wheels and rollers the motion drives, computed from MuJoCo's own mass matrix) equal
``M`` and ``J``.

Friction
--------
:func:`friction_map` turns ``Bv, Bvn, Bw, Cv, Cvn, Cw`` into joint ``damping`` and
``frictionloss`` (MuJoCo's dry friction) on the wheel hinges (gearbox losses), the
roller hinges (lateral losses), and, for what the wheels cannot produce, on the
chassis yaw hinge. Pure translation and pure spin reproduce the analytic viscous
coefficients exactly; see the function for what does not map.

``mujoco`` is imported lazily; without it a
:class:`~omnihinf.errors.DependencyNotInstalled` says to ``pip install 'omnihinf[mujoco]'``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from omnihinf._validation import as_positive
from omnihinf.errors import ConfigError
from omnihinf.model.params import RobotParams

#: Standard gravity, m/s^2.
GRAVITY = 9.81
#: Wheel angles a_i of wheels 1..4, rad.
WHEEL_ANGLES = tuple(k * math.pi / 2.0 for k in range(4))


def import_mujoco():
    """Import and return :mod:`mujoco`, or raise :class:`DependencyNotInstalled` saying how."""
    from omnihinf.errors import require

    return require("mujoco", "mujoco", "the MuJoCo plant")


@dataclass(frozen=True)
class MujocoOptions:
    """Modelling choices of the generated MJCF that :class:`RobotParams` does not fix.

    Attributes
    ----------
    n_rollers : int
        Passive rollers per wheel, ``N`` (>= 6). Ripple ``R_c (1 - cos(pi/N))``.
    roller_ratio : float
        Contact-sphere radius over wheel radius, ``rho / r`` in (0, 1).
    timestep : float
        MuJoCo time step, s. A control period is split into ``round(dt / timestep)``
        equal steps.
    mu : float
        Sliding friction coefficient of the roller-floor contacts (rubber on floor).
    contact_timeconst : float or None
        ``solref`` time constant of the contacts, s (``None``: ``4 timestep``).
    suspension_travel : float
        Static spring deflection of each wheel suspension under ``M g / 4``, m.
    carrier_frac, hub_frac, rollers_frac : float
        Masses of each wheel's suspension carrier, hub and all its rollers as fractions
        of ``M`` (the chassis gets the rest).
    roller_armature : float
        Armature (added spin inertia) of each roller hinge, kg m^2, for conditioning.
    friction_timeconst : float or None
        ``solreffriction`` time constant of the joints' dry friction, s (``None``:
        ``2 timestep``). MuJoCo's dry friction is a soft constraint whose slope below
        the limit scales with the joint's inertia over this time constant; the light
        rollers need it short or their ``frictionloss`` never saturates.
    noslip_iterations : int
        MuJoCo's no-slip post-solver iterations (0: plain soft contacts).
    cone : {"elliptic", "pyramidal"}
        Friction cone.
    """

    n_rollers: int = 24
    roller_ratio: float = 0.8
    timestep: float = 5e-4
    mu: float = 1.0
    contact_timeconst: float | None = None
    suspension_travel: float = 5e-3
    carrier_frac: float = 0.01
    hub_frac: float = 0.01
    rollers_frac: float = 0.005
    roller_armature: float = 1e-7
    friction_timeconst: float | None = None
    noslip_iterations: int = 0
    cone: str = "elliptic"

    def __post_init__(self) -> None:
        if int(self.n_rollers) != self.n_rollers or self.n_rollers < 6:
            raise ConfigError(f"n_rollers: must be an integer >= 6, got {self.n_rollers}")
        if not 0.0 < float(self.roller_ratio) < 1.0:
            raise ConfigError(f"roller_ratio: must lie in (0, 1), got {self.roller_ratio}")
        for name in (
            "timestep",
            "mu",
            "suspension_travel",
            "carrier_frac",
            "hub_frac",
            "rollers_frac",
        ):
            as_positive(getattr(self, name), name)
        as_positive(self.roller_armature, "roller_armature", allow_zero=True)
        for name in ("contact_timeconst", "friction_timeconst"):
            if getattr(self, name) is not None:
                as_positive(getattr(self, name), name)
        if self.cone not in ("elliptic", "pyramidal"):
            raise ConfigError(f"cone: use 'elliptic' or 'pyramidal', got {self.cone!r}")

    @property
    def timeconst(self) -> float:
        """Contact ``solref`` time constant, s."""
        return self.contact_timeconst if self.contact_timeconst is not None else 4 * self.timestep

    @property
    def friction_tc(self) -> float:
        """Joint dry-friction ``solreffriction`` time constant, s."""
        return self.friction_timeconst if self.friction_timeconst is not None else 2 * self.timestep


def predicted_ripple(params: RobotParams, opts: MujocoOptions) -> float:
    r"""Geometric rolling-radius ripple ``R_c (1 - cos(pi / N))``, m (peak to peak)."""
    rho = opts.roller_ratio * params.r
    return (params.r - rho) * (1.0 - math.cos(math.pi / opts.n_rollers))


# ---------------------------------------------------------------------- friction map
@dataclass(frozen=True)
class FrictionMap:
    """Joint damping / frictionloss representing the analytic friction.

    Attributes
    ----------
    wheel_damping, wheel_frictionloss : (4,) N m s/rad, N m
        On the wheel hinges 1..4 (wheel side, i.e. after the gearbox).
    roller_damping, roller_frictionloss : (4,) N m s/rad, N m
        On every roller hinge of wheel 1..4.
    yaw_damping, yaw_frictionloss : float, N m s/rad and N m
        On the chassis yaw hinge: the part of ``Bw``, ``Cw`` the wheels cannot produce.
    lam_viscous, lam_coulomb : float
        Share of the translational coefficients put on the wheel hinges (the rest on
        the rollers), chosen so that the wheels' contribution to yaw matches.
    """

    wheel_damping: tuple[float, ...]
    wheel_frictionloss: tuple[float, ...]
    roller_damping: tuple[float, ...]
    roller_frictionloss: tuple[float, ...]
    yaw_damping: float
    yaw_frictionloss: float
    lam_viscous: float
    lam_coulomb: float


def _split(
    b_lon: float, b_lat: float, b_yaw: float, lever_w: float, lever_r: float, d: float, power: int
) -> tuple[tuple, tuple, float, float]:
    """Split one friction family (viscous: power 2, Coulomb: power 1) over the joints."""
    wheel_yaw = d**power * (b_lon + b_lat)
    if b_yaw >= wheel_yaw:
        lam, extra = 1.0, b_yaw - wheel_yaw
    else:
        lam, extra = (b_yaw / wheel_yaw if wheel_yaw > 0 else 0.0), 0.0
    w_lon = lam * b_lon * lever_w**power / 2.0  # wheels 2, 4 (drive along body x)
    w_lat = lam * b_lat * lever_w**power / 2.0  # wheels 1, 3 (drive along body y)
    r_lon = (1.0 - lam) * b_lon * lever_r**power / 2.0  # rollers of 1, 3 (roll along x)
    r_lat = (1.0 - lam) * b_lat * lever_r**power / 2.0  # rollers of 2, 4 (roll along y)
    return (w_lat, w_lon, w_lat, w_lon), (r_lon, r_lat, r_lon, r_lat), extra, lam


def friction_map(params: RobotParams, opts: MujocoOptions | None = None) -> FrictionMap:
    r"""Joint losses that reproduce ``Bv, Bvn, Bw, Cv, Cvn, Cw`` as closely as MuJoCo allows.

    A wheel hinge damping ``b`` resists the wheel's own rolling: at a body velocity
    along its drive direction ``v`` the wheel spins at ``v / r`` and the robot feels
    ``b v / r^2``. Wheels 2 and 4 drive along the body x axis, 1 and 3 along y; a roller
    damping ``b_r`` resists sliding along the wheel axis with ``b_r v / rho^2``. Pure yaw
    spins all four wheels at ``d w / r`` and no roller. Hence, with ``lambda`` the share
    on the wheel hinges,

    .. math::
        B_v = \frac{2 b_{24}}{r^2} + \frac{2 b_{r,13}}{\rho^2},\quad
        B_{vn} = \frac{2 b_{13}}{r^2} + \frac{2 b_{r,24}}{\rho^2},\quad
        B_w = \frac{2 d^2 (b_{13} + b_{24})}{r^2} + b_{yaw}.

    Wheel losses alone give at most ``d^2 (Bv + Bvn)`` of yaw damping; when ``Bw`` is
    larger (as for the default robot: 0.2 > 0.132 N m s/rad) the rest goes on the
    chassis yaw hinge (``b_yaw``), otherwise ``lambda = Bw / (d^2 (Bv + Bvn)) < 1`` and
    the remainder of ``Bv``, ``Bvn`` goes on the rollers. The Coulomb terms are split
    the same way with levers ``r``, ``rho``, ``d`` to the first power (``frictionloss``).

    What maps exactly: the viscous coefficients along body x, body y and yaw, one at a
    time, and their superposition (damping is linear). What does not: the Coulomb terms
    act per wheel, so in a combined motion ``sign`` of each wheel's speed replaces
    ``sign`` of the body-axis velocity (e.g. spinning fast while translating slowly
    produces no translational Coulomb force); the roller lever varies by
    ``cos(phi)`` over a roller pitch; and contact creep of the soft contacts adds a
    small velocity-dependent slip that has no counterpart in the analytic model.
    """
    opts = opts if opts is not None else MujocoOptions()
    p = params
    rho = opts.roller_ratio * p.r
    wd, rd, yd, lv = _split(p.Bv, p.Bvn, p.Bw, p.r, rho, p.d, 2)
    wf, rf, yf, lc = _split(p.Cv, p.Cvn, p.Cw, p.r, rho, p.d, 1)
    return FrictionMap(wd, wf, rd, rf, yd, yf, lv, lc)


# ---------------------------------------------------------------------- MJCF
@dataclass(frozen=True)
class _Inertias:
    """Chassis mass and yaw inertia written into the MJCF (after compensation)."""

    base_mass: float
    base_izz: float


def _wheel_parts(params: RobotParams, opts: MujocoOptions) -> dict[str, float]:
    p, N = params, opts.n_rollers
    rho = opts.roller_ratio * p.r
    m_c, m_h, m_r = opts.carrier_frac * p.M, opts.hub_frac * p.M, opts.rollers_frac * p.M / N
    r_hub = p.r - rho  # hub disc reaches the roller centres
    return {
        "rho": rho,
        "Rc": p.r - rho,
        "m_c": m_c,
        "m_h": m_h,
        "m_r": m_r,
        # hub: thin disc of radius r_hub about its axis, and transverse
        "I_hub_ax": 0.5 * m_h * r_hub**2,
        "I_hub_tr": 0.25 * m_h * r_hub**2,
        # roller: the physical roller is a small barrel of radius ~rho/2
        "I_r_ax": 0.4 * m_r * (0.5 * rho) ** 2 + opts.roller_armature * 0.0,
        "I_r_tr": 0.4 * m_r * (0.5 * rho) ** 2,
        "I_c": 0.4 * m_c * (0.3 * p.r) ** 2,
    }


def _fmt(v) -> str:
    return " ".join(f"{float(x):.10g}" for x in np.atleast_1d(v))


def _mjcf(params: RobotParams, opts: MujocoOptions, inert: _Inertias) -> str:
    p = params
    w = _wheel_parts(p, opts)
    fm = friction_map(p, opts)
    N = opts.n_rollers
    n0 = p.M * GRAVITY / 4.0  # normal load per wheel, N
    m_below = w["m_c"] + w["m_h"] + N * w["m_r"]
    k_s = n0 / opts.suspension_travel
    preload = n0 - m_below * GRAVITY
    if preload <= 0:
        raise ConfigError(
            "MuJoCo model: the wheel masses exceed the share of M per wheel; "
            "reduce carrier_frac/hub_frac/rollers_frac"
        )
    c_s = 2.0 * math.sqrt(k_s * m_below)
    tc = opts.timeconst
    half_w = 0.2 * p.r  # visual half-width of a wheel
    lines = [
        '<mujoco model="omnihinf_omni4">',
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option timestep="{opts.timestep:.10g}" integrator="implicitfast" '
        f'cone="{opts.cone}" solver="Newton" iterations="50" tolerance="1e-10" '
        f'noslip_iterations="{int(opts.noslip_iterations)}" gravity="0 0 {-GRAVITY}"/>',
        '  <visual><global offwidth="640" offheight="480"/></visual>',
        "  <asset>",
        '    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" '
        'rgb2=".3 .4 .5" width="256" height="256"/>',
        '    <material name="grid" texture="grid" texrepeat="8 8" texuniform="true"/>',
        "  </asset>",
        "  <default>",
        f'    <joint solreffriction="{opts.friction_tc:.10g} 1" solimpfriction="0.99 0.99 0.001"/>',
        "  </default>",
        "  <worldbody>",
        '    <light pos="0 0 4" dir="0 0 -1" directional="true"/>',
        '    <geom name="floor" type="plane" size="0 0 0.05" material="grid" '
        'contype="0" conaffinity="0"/>',
        f'    <body name="base" pos="0 0 {p.r:.10g}">',
        f'      <inertial pos="0 0 0" mass="{inert.base_mass:.10g}" '
        f'diaginertia="{inert.base_izz / 2:.10g} {inert.base_izz / 2:.10g} '
        f'{inert.base_izz:.10g}"/>',
        '      <joint name="x" type="slide" axis="1 0 0"/>',
        '      <joint name="y" type="slide" axis="0 1 0"/>',
        f'      <joint name="yaw" type="hinge" axis="0 0 1" damping="{fm.yaw_damping:.10g}" '
        f'frictionloss="{fm.yaw_frictionloss:.10g}"/>',
        f'      <geom type="box" size="{0.8 * p.d:.10g} {0.8 * p.d:.10g} {0.3 * p.r:.10g}" '
        'pos="0 0 0" contype="0" conaffinity="0" rgba=".7 .7 .75 1"/>',
        f'      <geom type="box" size="{0.25 * p.d:.10g} {0.05 * p.d:.10g} {0.31 * p.r:.10g}" '
        f'pos="{0.55 * p.d:.10g} 0 0" contype="0" conaffinity="0" rgba=".9 .2 .2 1"/>',
    ]
    for i, a in enumerate(WHEEL_ANGLES, start=1):
        c, s = math.cos(a), math.sin(a)
        # local x = down, local z = spin axis = -[c, s, 0], local y = z cross x = [s, -c, 0]
        lines += [
            f'      <body name="carrier{i}" pos="{p.d * c:.10g} {p.d * s:.10g} 0">',
            f'        <inertial pos="0 0 0" mass="{w["m_c"]:.10g}" '
            f'diaginertia="{_fmt([w["I_c"]] * 3)}"/>',
            f'        <joint name="susp{i}" type="slide" axis="0 0 1" stiffness="{k_s:.10g}" '
            f'springref="{-preload / k_s:.10g}" damping="{c_s:.10g}"/>',
            f'        <body name="wheel{i}" xyaxes="0 0 -1 {s:.10g} {-c:.10g} 0">',
            f'          <inertial pos="0 0 0" mass="{w["m_h"]:.10g}" '
            f'diaginertia="{_fmt([w["I_hub_tr"], w["I_hub_tr"], w["I_hub_ax"]])}"/>',
            f'          <joint name="wheel{i}" type="hinge" axis="0 0 1" '
            f'damping="{fm.wheel_damping[i - 1]:.10g}" '
            f'frictionloss="{fm.wheel_frictionloss[i - 1]:.10g}"/>',
            f'          <geom type="cylinder" size="{w["Rc"]:.10g} {half_w:.10g}" '
            'contype="0" conaffinity="0" rgba=".2 .2 .2 1"/>',
        ]
        for k in range(N):
            b = 2.0 * math.pi * k / N
            cb, sb = math.cos(b), math.sin(b)
            lines += [
                f'          <body name="roller{i}_{k}" pos="{w["Rc"] * cb:.10g} '
                f'{w["Rc"] * sb:.10g} 0">',
                f'            <inertial pos="0 0 0" mass="{w["m_r"]:.10g}" '
                f'diaginertia="{_fmt([w["I_r_ax"], w["I_r_tr"], w["I_r_tr"]])}"/>',
                f'            <joint name="roller{i}_{k}" type="hinge" '
                f'axis="{-sb:.10g} {cb:.10g} 0" damping="{fm.roller_damping[i - 1]:.10g}" '
                f'frictionloss="{fm.roller_frictionloss[i - 1]:.10g}" '
                f'armature="{opts.roller_armature:.10g}"/>',
                f'            <geom name="roller{i}_{k}" type="sphere" size="{w["rho"]:.10g}" '
                'contype="0" conaffinity="0" rgba=".9 .6 .1 .35"/>',
                "          </body>",
            ]
        lines += ["        </body>", "      </body>"]
    # explicit roller-floor pairs: no broad phase over the many roller spheres, and no
    # roller-roller or roller-chassis contacts
    lines += ["    </body>", "  </worldbody>", "  <contact>"]
    for i in range(1, 5):
        for k in range(N):
            lines.append(
                f'    <pair geom1="floor" geom2="roller{i}_{k}" condim="3" '
                f'friction="{opts.mu:.10g} {opts.mu:.10g} 0 0 0" '
                f'solref="{tc:.10g} 1"/>'
            )
    lines += ["  </contact>", "  <actuator>"]
    for i in range(1, 5):
        lines.append(
            f'    <motor name="m{i}" joint="wheel{i}" gear="{p.I:.10g}" '
            f'ctrlrange="{-p.u_max:.10g} {p.u_max:.10g}"/>'
        )
    lines += ["  </actuator>", "</mujoco>"]
    return "\n".join(lines) + "\n"


def rolling_velocities(
    params: RobotParams, opts: MujocoOptions, v_world, theta: float = 0.0
) -> dict[str, np.ndarray]:
    r"""Wheel and bottom-roller spin rates consistent with rolling without slip.

    For a chassis velocity ``[xdot, ydot, thetadot]`` the centre of wheel ``i`` moves at
    ``v_i = v + w e_z x R(theta) p_i``; the wheel spins at ``(v_i . t_i) / r`` (rad/s)
    and its bottom roller at ``-(v_i . p_hat_i) / rho`` (rad/s).
    """
    xd, yd, w = (float(v) for v in v_world)
    rho = opts.roller_ratio * params.r
    wheel, roller = np.empty(4), np.empty(4)
    for i, a in enumerate(WHEEL_ANGLES):
        ang = a + theta
        ph = np.array([math.cos(ang), math.sin(ang)])
        t = np.array([-ph[1], ph[0]])
        vi = np.array([xd, yd]) + w * params.d * t
        wheel[i] = vi @ t / params.r
        roller[i] = -(vi @ ph) / rho
    return {"wheel": wheel, "roller": roller}


def _effective_inertias(model, data, params: RobotParams, opts: MujocoOptions, ids):
    """Effective translational mass and yaw inertia of the rolling robot, from qM."""
    mujoco = import_mujoco()
    mujoco.mj_forward(model, data)
    Mfull = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, Mfull)
    out = []
    for e in ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)):
        qd = np.zeros(model.nv)
        qd[ids.base_dof] = e
        rv = rolling_velocities(params, opts, e)
        qd[ids.wheel_dof] = rv["wheel"]
        qd[ids.bottom_roller_dof] = rv["roller"]
        out.append(float(qd @ Mfull @ qd))
    return out[0], out[1]


@dataclass
class _Ids:
    base_qpos: np.ndarray
    base_dof: np.ndarray
    susp_qpos: np.ndarray
    wheel_qpos: np.ndarray
    wheel_dof: np.ndarray
    bottom_roller_dof: np.ndarray
    base_body: int


def _ids(model) -> _Ids:
    mujoco = import_mujoco()

    def jid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    base = [jid(n) for n in ("x", "y", "yaw")]
    return _Ids(
        base_qpos=np.array([model.jnt_qposadr[j] for j in base]),
        base_dof=np.array([model.jnt_dofadr[j] for j in base]),
        susp_qpos=np.array([model.jnt_qposadr[jid(f"susp{i}")] for i in range(1, 5)]),
        wheel_qpos=np.array([model.jnt_qposadr[jid(f"wheel{i}")] for i in range(1, 5)]),
        wheel_dof=np.array([model.jnt_dofadr[jid(f"wheel{i}")] for i in range(1, 5)]),
        bottom_roller_dof=np.array([model.jnt_dofadr[jid(f"roller{i}_0")] for i in range(1, 5)]),
        base_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base"),
    )


def build_mjcf(params: RobotParams | None = None, opts: MujocoOptions | None = None) -> str:
    """MJCF text of the robot (effective inertias compensated to ``M`` and ``J``).

    Parameters
    ----------
    params : RobotParams, optional
        Physical parameters (default robot if omitted).
    opts : MujocoOptions, optional
        Modelling choices (roller count, time step, contact friction, ...).

    Returns
    -------
    str
        The XML, loadable with ``mujoco.MjModel.from_xml_string``.
    """
    mujoco = import_mujoco()
    params = params if params is not None else RobotParams()
    opts = opts if opts is not None else MujocoOptions()
    guess = _Inertias(params.M, params.J)
    model = mujoco.MjModel.from_xml_string(_mjcf(params, opts, guess))
    data = mujoco.MjData(model)
    m_eff, j_eff = _effective_inertias(model, data, params, opts, _ids(model))
    mb = guess.base_mass + (params.M - m_eff)
    jb = guess.base_izz + (params.J - j_eff)
    if mb <= 0.0 or jb <= 0.0:
        raise ConfigError(
            "MuJoCo model: wheels and rollers carry more inertia than M or J; "
            "reduce carrier_frac/hub_frac/rollers_frac"
        )
    return _mjcf(params, opts, _Inertias(mb, jb))

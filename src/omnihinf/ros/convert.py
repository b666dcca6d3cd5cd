r"""Conversions between the project's state and ROS 2's conventions (no ROS needed).

Frames follow REP 105: the pose is that of ``base_link`` in ``odom``, the twist is in
``base_link``. With the state :math:`x = [x, \dot x, y, \dot y, \theta, \dot\theta]`
(m, m/s, m, m/s, rad, rad/s):

* heading quaternion :math:`q = (0, 0, \sin(\theta/2), \cos(\theta/2))`, :func:`yaw_quaternion`
  and back :math:`\theta = \operatorname{atan2}(2(w z + x y), 1 - 2(y^2 + z^2))`,
  :func:`quaternion_yaw`;
* body twist :math:`v = c \dot x + s \dot y`, :math:`v_n = -s \dot x + c \dot y`,
  :math:`\omega = \dot\theta` (eq. (15)), :func:`body_twist`, :func:`world_velocity`;
* wheel speeds (rad/s) of wheels 1..4, whose drive directions in the body frame are
  :math:`(0, 1), (-1, 0), (0, -1), (1, 0)` (the columns of :math:`g(x)`),

  .. math:: \omega_w = \frac{1}{r} [v_n + d\omega,\; -v + d\omega,\; -v_n + d\omega,\;
            v + d\omega],

  and back :math:`v = r(\omega_4 - \omega_2)/2`, :math:`v_n = r(\omega_1 - \omega_3)/2`,
  :math:`\omega = r \sum_i \omega_i / (4 d)` (:func:`wheel_speeds`, :func:`twist_from_wheels`);
* joint effort of wheel ``i`` (N m at the wheel) = :math:`I u_i` (gear ratio times motor torque);
* stamps ``(sec, nanosec)`` of a time in s (:func:`to_stamp`, :func:`from_stamp`).
"""

from __future__ import annotations

import numpy as np

#: Names of the wheel joints in ``/joint_states`` and the controllers' ``joints``.
WHEEL_JOINTS = ("wheel_1", "wheel_2", "wheel_3", "wheel_4")
#: REP 105 frames.
ODOM_FRAME, BASE_FRAME = "odom", "base_link"


def yaw_quaternion(theta):
    """Quaternion ``(x, y, z, w)`` of a rotation by ``theta`` rad about z; shape ``(..., 4)``."""
    th = np.asarray(theta, dtype=float)
    out = np.zeros(th.shape + (4,))
    out[..., 2] = np.sin(0.5 * th)
    out[..., 3] = np.cos(0.5 * th)
    return out


def quaternion_yaw(q):
    """Heading (rad, in ``(-pi, pi]``) of quaternions ``(..., 4)`` ordered ``(x, y, z, w)``."""
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def body_twist(x):
    """Body-frame twist ``(v, v_n, omega)`` (m/s, m/s, rad/s) of states ``(..., 6)``."""
    x = np.asarray(x, dtype=float)
    c, s = np.cos(x[..., 4]), np.sin(x[..., 4])
    return np.stack(
        [c * x[..., 1] + s * x[..., 3], -s * x[..., 1] + c * x[..., 3], x[..., 5]], axis=-1
    )


def world_velocity(theta, twist):
    """Inertial ``(xdot, ydot, thetadot)`` of a body twist ``(..., 3)`` at heading ``theta``."""
    tw = np.asarray(twist, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    v, vn, w = tw[..., 0], tw[..., 1], tw[..., 2]
    return np.stack([c * v - s * vn, s * v + c * vn, w], axis=-1)


def wheel_speeds(twist, r: float, d: float):
    """Wheel speeds 1..4 (rad/s, shape ``(..., 4)``) of a body twist ``(..., 3)``."""
    tw = np.asarray(twist, dtype=float)
    v, vn, w = tw[..., 0], tw[..., 1], tw[..., 2]
    return np.stack([vn + d * w, -v + d * w, -vn + d * w, v + d * w], axis=-1) / r


def twist_from_wheels(omega, r: float, d: float):
    """Body twist ``(v, v_n, omega)`` of wheel speeds ``(..., 4)`` rad/s (least squares)."""
    om = np.asarray(omega, dtype=float)
    return np.stack(
        [
            0.5 * r * (om[..., 3] - om[..., 1]),
            0.5 * r * (om[..., 0] - om[..., 2]),
            r * om.sum(axis=-1) / (4.0 * d),
        ],
        axis=-1,
    )


def to_stamp(t: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a time ``t`` in s (``nanosec`` in ``[0, 1e9)``)."""
    ns = int(round(float(t) * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def from_stamp(sec: int, nanosec: int) -> float:
    """The time in s of a stamp ``(sec, nanosec)``."""
    return float(sec) + 1e-9 * float(nanosec)


def to_nanoseconds(t) -> np.ndarray:
    """Times in s as integer nanoseconds (the bag's log times)."""
    return np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64)

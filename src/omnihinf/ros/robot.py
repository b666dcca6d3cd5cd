r"""A simulated robot on the other side of the node (the logic; the DDS loop is in :mod:`.live`).

Like a Gazebo robot with ros2_control, it takes one of three inputs and reports its
odometry and joint states:

* ``effort``: wheel joint efforts (N m at the wheel), applied as motor torques
  :math:`u = \tau / I` clipped at ``u_max``, to the plant (the rigid model or MuJoCo);
* ``wheel-velocity`` (rad/s) or ``twist`` (body ``v, v_n, omega``): an ideal
  velocity-controlled drive whose body twist follows the command with a first-order
  lag of time constant ``tau`` (exact over each period:
  :math:`\nu \leftarrow \nu_c + (\nu - \nu_c) e^{-h/\tau}`) and integrates the pose
  (midpoint rule); the joint efforts are then not known and left empty.

A command takes effect at the first step at or after its time (when it was written):
like ros2_control's forward command controllers, the robot holds the last command
until the next one comes, also when commands come late, and a robot process that was
itself starved and catches up applies each command over the steps it would have held it.
A command with the wrong number of values or a non-finite one is dropped and counted;
without a valid command for ``cmd_timeout`` s the input is zero (a driver's watchdog).
The odometry of the state at ``t`` is stamped ``t`` and released ``odom_latency`` s
later (:meth:`SimRobot.due_odometry`).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from omnihinf.errors import ConfigError
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import RobotParams
from omnihinf.ros import convert as cv

#: Input modes of the simulated robot (the node's output modes).
INPUTS = ("effort", "wheel-velocity", "twist")


class SimRobot:
    """A real-time simulated robot (clock values passed in, in s).

    Parameters
    ----------
    params : RobotParams
    plant : {"rigid", "mujoco"}
        The plant of the ``effort`` input (the velocity inputs use the ideal drive).
    input : {"effort", "wheel-velocity", "twist"}
    odom_latency : float
        Delay between a state and the release of its odometry, s.
    x0 : array_like (3,)
        Start pose ``(x, y, theta)`` (m, m, rad).
    tau : float
        Time constant of the velocity drive, s.
    cmd_timeout : float
        Without a valid command for this long (s) the input is zero.
    """

    def __init__(
        self,
        params: RobotParams,
        plant: str = "rigid",
        input: str = "effort",
        odom_latency: float = 0.0,
        x0=(0.0, 0.0, 0.0),
        tau: float = 0.02,
        cmd_timeout: float = 0.5,
    ) -> None:
        from omnihinf._validation import as_positive

        if input not in INPUTS:
            raise ConfigError(f"input: unknown mode {input!r}; use effort, wheel-velocity or twist")
        if plant not in ("rigid", "mujoco"):
            raise ConfigError(f"plant: unknown plant {plant!r}; use rigid or mujoco")
        if plant == "mujoco" and input != "effort":
            raise ConfigError("plant: the MuJoCo robot takes efforts; use input 'effort'")
        self.params, self.input = params, input
        self.odom_latency = as_positive(odom_latency, "odom_latency", allow_zero=True)
        self.tau = as_positive(tau, "tau")
        self.cmd_timeout = as_positive(cmd_timeout, "cmd_timeout")
        p0 = np.asarray(x0, dtype=float)
        if p0.shape != (3,) or not np.all(np.isfinite(p0)):
            raise ConfigError(f"x0: expected three finite numbers x, y, theta, got {x0!r}")
        self.x = np.array([p0[0], 0.0, p0[1], 0.0, p0[2], 0.0])
        self.plant: Any = None
        if input == "effort":
            if plant == "mujoco":
                from omnihinf.mujoco.plant import MujocoPlant

                self.plant = MujocoPlant(params)
            else:
                from omnihinf.sim.plants import AnalyticPlant

                self.plant = AnalyticPlant(OmniModel(params))
            self.x = self.plant.reset(self.x)
        self.command = np.zeros(3 if input == "twist" else 4)
        self.last_cmd: float | None = None
        self._pending: deque = deque()
        self.u = np.zeros(4)
        self.angles = np.zeros(4)
        self.queue: deque = deque()
        self.counts = {"commands": 0, "dropped_commands": 0, "steps": 0, "odometry": 0}

    def on_command(self, values, now: float) -> bool:
        """Take a command (efforts, wheel speeds or twist) sent at ``now`` (s).

        It takes effect at the first :meth:`step` at or after ``now``.
        """
        v = np.asarray(values, dtype=float).ravel()
        if v.shape != self.command.shape or not np.all(np.isfinite(v)):
            self.counts["dropped_commands"] += 1
            return False
        self.counts["commands"] += 1
        self._pending.append((float(now), v))
        return True

    def _input(self, now: float) -> np.ndarray:
        while self._pending and self._pending[0][0] <= now + 1e-9:
            self.last_cmd, self.command = self._pending.popleft()
        if self.last_cmd is None or now - self.last_cmd > self.cmd_timeout:
            return np.zeros_like(self.command)
        return self.command

    def step(self, now: float, h: float) -> None:
        """Advance the robot over ``h`` s from ``now`` and queue the odometry of the new state."""
        cmd = self._input(now)
        p = self.params
        om0 = cv.wheel_speeds(cv.body_twist(self.x), p.r, p.d)
        if self.input == "effort":
            self.u = np.clip(cmd / p.I, -p.u_max, p.u_max)
            self.x = self.plant.advance(self.u, h)
        else:
            tw_c = cmd if self.input == "twist" else cv.twist_from_wheels(cmd, p.r, p.d)
            tw0 = cv.body_twist(self.x)
            tw1 = tw_c + (tw0 - tw_c) * np.exp(-h / self.tau)
            th0 = self.x[4]
            th1 = th0 + 0.5 * h * (tw0[2] + tw1[2])
            v0 = cv.world_velocity(th0, tw0)
            v1 = cv.world_velocity(th1, tw1)
            x = self.x.copy()
            x[0] += 0.5 * h * (v0[0] + v1[0])
            x[2] += 0.5 * h * (v0[1] + v1[1])
            x[4] = th1
            x[[1, 3, 5]] = v1
            self.x = x
        om1 = cv.wheel_speeds(cv.body_twist(self.x), p.r, p.d)
        self.angles = self.angles + 0.5 * h * (om0 + om1)
        self.counts["steps"] += 1
        self.queue.append((now + h, self.x.copy()))

    def due_odometry(self, now: float) -> list[tuple[float, np.ndarray]]:
        """The ``(stamp, state)`` pairs whose odometry is due by ``now`` (latency passed)."""
        out = []
        while self.queue and self.queue[0][0] + self.odom_latency <= now + 1e-9:
            out.append(self.queue.popleft())
        self.counts["odometry"] += len(out)
        return out

    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Wheel angles (rad), speeds (rad/s) and efforts (N m; empty in the velocity modes)."""
        p = self.params
        om = cv.wheel_speeds(cv.body_twist(self.x), p.r, p.d)
        eff = p.I * self.u if self.input == "effort" else np.zeros(0)
        return self.angles.copy(), om, eff

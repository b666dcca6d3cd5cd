r"""The H-infinity controller as a ROS 2 node (the logic; the DDS loop is :func:`run_node`).

Each period ``dt`` of its own timer (:meth:`HInfNode.tick`) the node

1. advances its clock: the filter's time is a grid of ``dt`` started at the first
   odometry's stamp (the robot's sample instants), and a tick that comes late (a loaded
   machine) first predicts the filter over the periods it missed with the torque the
   robot held meanwhile, so that the filter's time stays the wall clock's,
2. takes the newest accepted odometry pose :math:`y = [x, y, \theta]` as the filter's
   measurement (the paper's filter, eq. (29); the twist too with ``use_twist``) and runs
   the H-infinity Kalman filter's update, giving it the measurement's age (the grid time
   minus its stamp) when the estimator's ``update`` accepts ``age`` (latency
   compensation: the update is applied at the measurement's time and predicted to now),
3. predicts the estimate through the command's dead time :math:`d` (the time from the
   tick to the robot's next sample, from the odometry's stamps, or ``command_delay``)
   with the torque still held, steps the H-infinity controller on that state at the
   reference time :math:`t + d` (:math:`t = t_{grid} - t_0`, :math:`t_0` the stamp of the
   first odometry received), clips the motor torques at ``u_max`` and predicts the filter
   one period with the torque the robot applies over it (the held one for :math:`d`, the
   new one after),
4. returns the command of its output mode: the wheel joint efforts :math:`I u` (N m,
   ``effort``), the wheel speeds (rad/s) the model predicts one period after the
   command takes effect (``wheel-velocity``), or that predicted body twist
   ``(v, v_n, omega)`` (``twist``).

Safety: before the first odometry and when none arrived for ``odom_timeout`` s the
command is zero (zero efforts, zero speeds) and the filter is predicted with zero
torque (a node that finds itself starved of the CPU first gives the odometry of that
time :attr:`HInfNode.resume_grace` periods to arrive: :meth:`HInfNode.odometry_lost`);
at the first pose after a timeout the filter restarts at that pose (with the velocities
it predicted for an effort-driven robot, zero for a velocity drive, which the zero
command stopped). Odometry with a non-finite pose, an out-of-order stamp, or older
than ``odom_timeout`` is dropped and counted (:attr:`HInfNode.dropped`).
"""

from __future__ import annotations

import inspect
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from omnihinf.errors import ConfigError
from omnihinf.model.angles import wrap
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import RobotParams
from omnihinf.ros import convert as cv
from omnihinf.sim.plants import integrate

#: Output modes of the node.
OUTPUTS = ("effort", "wheel-velocity", "twist")


def check_output(output: str) -> str:
    """A valid output mode, or :class:`ConfigError` naming the modes."""
    if output not in OUTPUTS:
        raise ConfigError(f"output: unknown mode {output!r}; use effort, wheel-velocity or twist")
    return output


@dataclass
class OdomSample:
    """One odometry message: stamp (s), pose ``(x, y, theta)``, body twist ``(v, v_n, w)``."""

    stamp: float
    pose: np.ndarray
    twist: np.ndarray


@dataclass
class NodeStats:
    """What the node counted (reported at its end)."""

    received: int = 0
    accepted: int = 0
    dropped: dict = field(default_factory=lambda: {"nonfinite": 0, "out_of_order": 0, "stale": 0})
    ticks: int = 0
    zero_ticks: int = 0
    timeouts: int = 0
    missed: int = 0
    starved: int = 0
    ages: list = field(default_factory=list)
    #: ``(t, x, y, theta)`` of every accepted odometry after the first (t from ``t0``).
    poses: list = field(default_factory=list)


def _accepts(fn, name: str) -> bool:
    try:
        return name in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


def make_controller(params: RobotParams, dt: float, design: str | None = "auto", weights=None):
    """The node's :class:`~omnihinf.control.hinf.HInfController`.

    ``design`` is passed to the controller when its constructor takes one (``"auto"``:
    ``"discrete"`` there, nothing otherwise); a named design the constructor does not
    take is a :class:`ConfigError`.
    """
    from omnihinf.control.hinf import HInfController

    kw: dict = {}
    if _accepts(HInfController.__init__, "design"):
        if design not in (None, "auto"):
            kw["design"] = design
        elif design == "auto":
            kw["design"] = "discrete"
    elif design not in (None, "auto"):
        raise ConfigError(f"design: this controller has no design option (got {design!r})")
    return HInfController(OmniModel(params), dt=dt, weights=weights, **kw)


class HInfNode:
    """The node's logic, independent of DDS (clock values are passed in, in s).

    Parameters
    ----------
    params : RobotParams
        The robot (model, gear ratio ``I``, wheel ``r`` and ``d``, ``u_max``).
    reference : omnihinf.sim.references.Reference
        What to track; its time starts at the first odometry's stamp.
    dt : float
        Timer period, s.
    output : {"effort", "wheel-velocity", "twist"}
    odom_timeout : float
        No odometry for this long (s): zero command.
    use_twist : bool
        Also measure the odometry's body twist (many drivers fill it with zeros).
    noise : (float, float), optional
        Odometry noise std ``(m, rad)`` the filter is tuned for (default
        :data:`omnihinf.estimation.filters.DEFAULT_NOISE`).
    relative : bool
        Move the reference rigidly so that it starts at the first odometry pose.
    controller : optional
        A controller with the :class:`~omnihinf.protocols.Controller` API (default
        :func:`make_controller`).
    design : str or None
        The controller's design (:func:`make_controller`; ``"auto"``: discrete).
    command_delay : float, optional
        Time from a tick to when its command takes effect, s (clipped at ``dt``);
        ``None``: to the robot's next sample as the odometry's stamps show it.
    """

    #: Assumed time a command takes to reach the robot, s (:meth:`_delay`).
    transport = 1e-3

    def __init__(
        self,
        params: RobotParams,
        reference,
        dt: float = 0.01,
        output: str = "effort",
        odom_timeout: float = 0.1,
        use_twist: bool = False,
        noise=None,
        relative: bool = False,
        controller=None,
        design: str | None = "auto",
        command_delay: float | None = None,
    ) -> None:
        from omnihinf._validation import as_positive
        from omnihinf.estimation.filters import DEFAULT_NOISE, HInfKalmanFilter
        from omnihinf.estimation.tuning import default_filter_tuning

        self.params, self.reference = params, reference
        self.dt = as_positive(dt, "dt")
        self.output = check_output(output)
        self.odom_timeout = as_positive(odom_timeout, "odom_timeout")
        self.use_twist, self.relative = bool(use_twist), bool(relative)
        self.model = OmniModel(params)
        self.controller = (
            controller if controller is not None else make_controller(params, dt, design)
        )
        noise = tuple(noise) if noise is not None else DEFAULT_NOISE
        Q, R = default_filter_tuning(params, dt, noise)
        self.estimator: Any
        if self.use_twist:  # measure x, y, theta and the velocities
            C = np.eye(6)[[0, 2, 4, 1, 3, 5]]
            R = np.diag(np.r_[np.diag(R), (noise[0] / dt) ** 2 * np.ones(2), (noise[1] / dt) ** 2])
            self.estimator = HInfKalmanFilter(self.model, dt, Q, R, C=C)
        else:
            self.estimator = HInfKalmanFilter(self.model, dt, Q, R)
        self.aged_update = _accepts(self.estimator.update, "age")
        self.stats = NodeStats()
        self.t0: float | None = None
        self.last_stamp = -np.inf
        self.last_rx: float | None = None
        self.pending: OdomSample | None = None
        self.timed_out = False
        self.offset = (np.zeros(2), 0.0)  # reference shift (relative) and rotation
        self.log: list[np.ndarray] = []
        #: The filter's posterior of the last running tick (``None`` before).
        self.x_hat: np.ndarray | None = None
        self._x_meas = np.full(6, np.nan)
        self.command_delay = (
            None if command_delay is None else as_positive(command_delay, "command_delay", True)
        )
        self._stamps: deque[float] = deque(maxlen=9)
        self._tg: float | None = None
        self._fresh = True
        self._held = np.zeros(4)
        self._prev_tick: float | None = None
        self._resumed: float | None = None  # the tick that ended a starvation
        self._graced = False  # the grace of this silence was given
        self._recent_ages: deque[float] = deque(maxlen=50)

    # ------------------------------------------------------------ odometry in
    def on_odometry(self, sample: OdomSample, now: float) -> bool:
        """Take one odometry message received at ``now``; returns whether it is accepted."""
        st = self.stats
        st.received += 1
        vals = np.r_[sample.stamp, sample.pose, sample.twist]
        if not np.all(np.isfinite(vals)):
            st.dropped["nonfinite"] += 1
            return False
        if sample.stamp <= self.last_stamp:
            st.dropped["out_of_order"] += 1
            return False
        age = now - sample.stamp
        if age > self.odom_timeout:
            st.dropped["stale"] += 1
            return False
        st.accepted += 1
        st.ages.append(age)
        self._recent_ages.append(age)
        # when it would have arrived on time: a node starved when it came (it took it
        # late) counts the silence from then, not from when it got round to taking it
        on_time = sample.stamp + float(np.median(self._recent_ages))
        self.last_stamp, self.last_rx = sample.stamp, min(now, on_time)
        self._resumed, self._graced = None, False
        self.pending = sample
        self._stamps.append(sample.stamp)
        if self.t0 is None:
            self._start(sample)
        else:
            if self.timed_out:  # restart the filter at this pose
                self._reset_estimate(sample, keep_velocity=self.output == "effort")
            self.stats.poses.append((sample.stamp - self.t0, *sample.pose))
        return True

    def _reset_estimate(self, s: OdomSample, keep_velocity: bool = False) -> None:
        """Restart the filter at the pose of ``s`` (velocities: the twist, the filter's, or 0).

        ``keep_velocity``: the filter's velocities, predicted through the zero torques of
        a timeout (what an effort-driven robot coasted with).
        """
        if self.use_twist:
            vel = cv.world_velocity(s.pose[2], s.twist)
        elif keep_velocity:
            vel = np.asarray(self.estimator.x, dtype=float)[[1, 3, 5]]
        else:
            vel = np.zeros(3)
        self.estimator.reset(np.array([s.pose[0], vel[0], s.pose[1], vel[1], s.pose[2], vel[2]]))
        self._tg = s.stamp - self.dt  # as if predicted to the pose's time by a tick
        self._fresh = True
        self._held = np.zeros(4)

    def _start(self, s: OdomSample) -> None:
        self.t0 = s.stamp
        if self.relative:
            r0 = self.reference.initial_state()
            rot = s.pose[2] - r0[4]
            c, sn = np.cos(rot), np.sin(rot)
            shift = s.pose[:2] - np.array([[c, -sn], [sn, c]]) @ r0[[0, 2]]
            self.offset = (shift, rot)
        self._reset_estimate(s)
        self.controller.reset()

    def reference_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference state and its derivative (6,) at reference time ``t`` (s)."""
        xr, dxr = self.reference.sample(np.array([t]))
        xr, dxr = np.asarray(xr)[0], np.asarray(dxr)[0]
        shift, rot = self.offset
        if rot == 0.0 and not shift.any():
            return xr, dxr
        c, s = np.cos(rot), np.sin(rot)
        Rm = np.array([[c, -s], [s, c]])
        out, dout = xr.copy(), dxr.copy()
        out[[0, 2]] = Rm @ xr[[0, 2]] + shift
        out[[1, 3]] = Rm @ xr[[1, 3]]
        out[4] = xr[4] + rot
        dout[[0, 2]] = Rm @ dxr[[0, 2]]
        dout[[1, 3]] = Rm @ dxr[[1, 3]]
        return out, dout

    def tracking_errors(self) -> np.ndarray:
        """``(t, e_x, e_y, e_theta)`` rows: each accepted odometry pose minus the reference.

        Computed on request from the stored poses (no reference sampling in the loop).
        """
        rows = np.asarray(self.stats.poses, dtype=float).reshape(-1, 4)
        if not rows.shape[0]:
            return rows
        xr, _ = self.reference.sample(rows[:, 0])
        xr = np.asarray(xr, dtype=float)
        shift, rot = self.offset
        c, sn = np.cos(rot), np.sin(rot)
        ref = np.c_[
            c * xr[:, 0] - sn * xr[:, 2] + shift[0], sn * xr[:, 0] + c * xr[:, 2] + shift[1]
        ]
        e = np.c_[rows[:, 0], rows[:, 1:3] - ref, wrap(rows[:, 3] - xr[:, 4] - rot)]
        return e

    # ------------------------------------------------------------ the timer
    def zero_command(self) -> np.ndarray:
        """The safe command of the output mode (zero efforts, speeds or twist)."""
        return np.zeros(3 if self.output == "twist" else 4)

    def tick(self, now: float) -> tuple[np.ndarray, str]:
        """One period at ``now`` (s): the command of the output mode and the node's state.

        The state is ``"waiting"`` (no odometry yet), ``"timeout"`` (none for
        ``odom_timeout``) or ``"running"``; the command is zero unless running.
        """
        st = self.stats
        st.ticks += 1
        self._note_starvation(now)
        if self.t0 is None or self.last_rx is None:
            st.zero_ticks += 1
            return self.zero_command(), "waiting"
        tg = self._advance_clock(now)
        if self.odometry_lost(now):
            if not self.timed_out:
                st.timeouts += 1
            self.timed_out = True
            st.zero_ticks += 1
            self.pending = None
            self._held = np.zeros(4)
            self.estimator.predict(np.zeros(4))
            return self.zero_command(), "timeout"
        self.timed_out = False
        if self.pending is not None:
            x_hat = self._measure(self.pending, tg)
            self.pending = None
        else:
            x_hat = self.estimator.update(None)
        d = self._delay(now, tg)
        held = self._held
        x_act = integrate(self.model, x_hat, held, d) if d > 0 else x_hat
        t = tg - self.t0
        xr, dxr = self.reference_at(t + d)
        u = np.asarray(self.controller.step(t + d, x_act, xr, dxr), dtype=float)
        umax = self.params.u_max
        uc = np.clip(u, -umax, umax)
        if np.any(uc != u):
            self.controller.applied(uc)
        # the torque over [tg, tg + dt): the held one until the command takes effect
        self.estimator.predict(((d * held + (self.dt - d) * uc) / self.dt) if d > 0 else uc)
        self._held = uc
        self.x_hat = np.asarray(x_hat, dtype=float)
        self.log.append(np.r_[t, self._x_meas, xr, x_hat, uc])
        return self._command(x_act, uc), "running"

    #: After a tick that found the node itself starved of the CPU, periods the odometry
    #: is waited for before its absence counts as a timeout.
    resume_grace = 2

    def odometry_lost(self, now: float) -> bool:
        """No odometry for ``odom_timeout`` s at ``now``, as far as the node could see.

        The silence counts from when the newest odometry would have arrived on time (its
        stamp plus the median age of the last 50), or from when it arrived if sooner.

        A tick more than two periods after the one before found the node itself starved
        of the CPU (on a loaded machine the robot, and DDS, were likely starved with it):
        then the odometry is given :attr:`resume_grace` periods of the node's own time
        to arrive before its absence counts, once per silence (a node starved again and
        again gets no more). A node that runs is never given more.
        """
        if self.last_rx is None or now - self.last_rx <= self.odom_timeout:
            return False
        return self._resumed is None or now - self._resumed >= self.resume_grace * self.dt - 1e-9

    def _note_starvation(self, now: float) -> None:
        prev, self._prev_tick = self._prev_tick, now
        if prev is not None and self.last_rx is not None and now - prev > 2 * self.dt:
            self.stats.starved += 1
            if not self._graced:  # once per silence: a node starved again gets none
                self._resumed, self._graced = now, True

    def _advance_clock(self, now: float) -> float:
        """The node's grid time of this tick; predicts the filter over missed periods.

        The filter advances one period per predict: when the timer missed periods (a
        loaded machine), it is predicted over them with the torque the robot held, so
        that its time stays that of the wall clock (the odometry's age is then right).
        """
        if self._tg is None:
            self._tg = now
            return now
        # the nearest grid point; a tick half-way between two takes the later one
        n = max(1, int(np.floor((now - self._tg) / self.dt + 0.5 + 1e-6)))
        for _ in range(n - 1):
            self.estimator.predict(self._missed_torque())
        if not self._fresh:  # the first tick after a (re)start catches up from the pose
            self.stats.missed += n - 1
        self._fresh = False
        self._tg += n * self.dt
        return self._tg

    def _missed_torque(self) -> np.ndarray:
        r"""The torque the robot held over a missed period.

        ``effort``: the last torque. A velocity drive holds the last commanded body
        twist instead: the minimum-norm torque that keeps the model's body twist
        constant at the estimate, :math:`g_\nu u = \dot\nu_{hold} - f_\nu` over the
        velocity rows (the world velocity turning with the heading).
        """
        if self.output == "effort":
            return self._held
        x = np.asarray(self.estimator.x, dtype=float)
        w = x[5]
        a_hold = np.array([-w * x[3], w * x[1], 0.0])  # d/dt of R(theta) nu, nu held
        rows = [1, 3, 5]
        G = self.model.g(x)[rows]
        rhs = a_hold - self.model.f(x)[rows]
        u = np.linalg.lstsq(G, rhs, rcond=None)[0]
        return np.clip(u, -self.params.u_max, self.params.u_max)

    def _measure(self, s: OdomSample, tg: float) -> np.ndarray:
        """The filter's update with the odometry ``s`` at grid time ``tg``."""
        y = s.pose.copy()
        if self.use_twist:
            y = np.r_[y, cv.world_velocity(s.pose[2], s.twist)]
        self._x_meas = np.array([s.pose[0], np.nan, s.pose[1], np.nan, s.pose[2], np.nan])
        if self.aged_update:
            # a small positive age keeps the filter on its late-measurement path
            return self.estimator.update(y, age=max(1e-9 * self.dt, tg - s.stamp))
        return self.estimator.update(y)

    def _delay(self, now: float, tg: float) -> float:
        """Assumed time from this tick to when its command takes effect, s (in [0, dt]).

        ``command_delay`` when given; otherwise the time to the robot's next sample
        after ``now`` as its odometry stamps show it (the stamps' median spacing and the
        newest stamp; a driver reads its sensors and writes its commands in the same
        cycle), counted from the grid time ``tg``.
        """
        if self.command_delay is not None:
            return min(self.dt, self.command_delay)
        if len(self._stamps) < 3:
            return 0.0
        h = float(np.median(np.diff(self._stamps)))
        if not h > 0:
            return 0.0
        s = self._stamps[-1]
        t_next = s + np.ceil((now + self.transport - s) / h) * h
        return float(min(self.dt, max(0.0, t_next - tg)))

    def _command(self, x_hat: np.ndarray, u: np.ndarray) -> np.ndarray:
        if self.output == "effort":
            return self.params.I * u
        x_next = integrate(self.model, x_hat, u, self.dt)
        tw = cv.body_twist(x_next)
        if self.output == "twist":
            return tw
        return cv.wheel_speeds(tw, self.params.r, self.params.d)

    # ------------------------------------------------------------ the summary
    def summary(self) -> dict:
        """Counts, odometry ages (p50/p99, s) and the tracking error of the odometry."""
        st = self.stats
        ages = np.asarray(st.ages)
        err = self.tracking_errors()
        out = {
            "output": self.output,
            "dt": self.dt,
            "latency_compensation": self.aged_update,
            "received": st.received,
            "accepted": st.accepted,
            "dropped": dict(st.dropped),
            "ticks": st.ticks,
            "zero_ticks": st.zero_ticks,
            "timeouts": st.timeouts,
            "missed_periods": st.missed,
            "starved_ticks": st.starved,
            "controller": getattr(self.controller, "name", "?"),
        }
        if ages.size:
            out["odom_age_s"] = {
                "p50": float(np.percentile(ages, 50)),
                "p99": float(np.percentile(ages, 99)),
                "max": float(ages.max()),
            }
        if err.shape[0]:
            out["tracking"] = {
                "samples": int(err.shape[0]),
                "duration": float(err[-1, 0]),
                "rmse_position": float(np.sqrt(np.mean(err[:, 1] ** 2 + err[:, 2] ** 2))),
                "rmse_x": float(np.sqrt(np.mean(err[:, 1] ** 2))),
                "rmse_y": float(np.sqrt(np.mean(err[:, 2] ** 2))),
                "rmse_theta": float(np.sqrt(np.mean(err[:, 3] ** 2))),
            }
        return out

"""A physics controller: MuJoCo steps the exported trunk in real time on the setpoint stream.

:class:`TrunkPhysics` is the simulation alone (no transport): the model of
:func:`planner.mjcf.to_mjcf`, one position actuator per cable on its tendon length, and the
winch servo, a PI loop on the measured cable length (``ctrl = setpoint + I``,
``dI/dt = integral_gain (setpoint - measured)``, ``|I| <= integral_limit``) that takes out the
cable's stretch under tension. :class:`PhysicsSim` runs it on the zenoh protocol exactly as
:class:`service.sim.controller.ControllerSim` does (it is one: same session following, lost and
replayed counts, ``<prefix>/controller/alive/<id>``); it publishes MuJoCo's tendon lengths as the
measured cable lengths on ``<prefix>/state`` and answers ``<prefix>/controller/status`` with the
measured tip, the simulated time and the real-time factor.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time

import mujoco
import numpy as np
import zenoh

from planner import InvalidInputError, mjcf
from planner.errors import check_number
from planner.kinematics import configs_from_section_lengths
from planner.robot import as_robot
from planner.safety import limit_violations
from planner.tangle import untangle
from service.protocol import messages
from service.protocol.transport import JSON
from service.sim.controller import ControllerSim

log = logging.getLogger(__name__)


class SimulationUnstableError(RuntimeError):
    """MuJoCo reported a non-finite or huge acceleration (the model is stiffer than its time step)."""


class TrunkPhysics:
    """The exported MuJoCo model of a robot driven by cable-length setpoints (no transport).

    Parameters
    ----------
    robot : Robot or RobotModel
    options : planner.mjcf.MjcfOptions, optional
        Discretisation, mechanics, time step and gravity of the model.
    integral_gain : float
        Integral gain of the winch servo on the cable length (1/s); 0 turns it off.
    integral_limit : float
        Bound on the integral correction of each cable (m).
    initial : ndarray, shape (n_sections, N), optional
        Initial tangled cable lengths: the model starts in their discretised constant-curvature
        pose; default the straight mid-length pose.
    """

    def __init__(
        self,
        robot,
        options: mjcf.MjcfOptions | None = None,
        *,
        integral_gain: float = 10.0,
        integral_limit: float = 0.02,
        initial: np.ndarray | None = None,
    ):
        self.robot = as_robot(robot)
        self.options = options or mjcf.MjcfOptions()
        self.integral_gain = check_number(integral_gain, "integral_gain", low=0.0, strict=False)
        self.integral_limit = check_number(integral_limit, "integral_limit", low=0.0, strict=False)
        self.model = mjcf.build_model(self.robot, self.options)
        self.data = mujoco.MjData(self.model)
        self._shape = (self.robot.n_sections, self.robot.n_cables)
        self._tendons = self.robot.n_sections * self.robot.n_cables
        self._tip = self.model.site("tip").id
        start = self.robot.straight_cables if initial is None else self._check(initial, "initial")
        config = configs_from_section_lengths(self.robot, untangle(self.robot, start))
        mjcf.set_pose(self.model, self.data, self.robot, config, self.options)
        self.target = start.copy()
        self.integral = np.zeros(self._tendons)
        self.data.ctrl[: self._tendons] = self.target.ravel()
        self.unstable = 0

    def _check(self, cable_lengths, name: str) -> np.ndarray:
        arr = np.array(cable_lengths, dtype=float)
        if arr.shape != self._shape or not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{name}: expected finite cable lengths of shape {self._shape}, got {arr.shape}")
        return arr

    @property
    def timestep(self) -> float:
        """Simulation time step (s)."""
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return float(self.data.time)

    @property
    def gravity(self) -> float:
        """Gravity along -z (m/s^2): ``options.gravity``, which the backbone is sized for."""
        return float(-self.model.opt.gravity[2])

    def command(self, cable_lengths) -> None:
        """Set the cable-length setpoints (n_sections, N), m."""
        self.target = self._check(cable_lengths, "cable_lengths")

    def cable_lengths(self) -> np.ndarray:
        """Measured cable lengths (n_sections, N): MuJoCo's tendon lengths, m."""
        return np.array(self.data.ten_length[: self._tendons]).reshape(self._shape)

    def tensions(self) -> np.ndarray:
        """Cable tensions (n_sections, N), N (>= 0 pulls)."""
        return -np.array(self.data.actuator_force[: self._tendons]).reshape(self._shape)

    def tip_position(self) -> np.ndarray:
        """Measured tip position (3,), m, base frame."""
        return np.array(self.data.site_xpos[self._tip])

    def speed(self) -> float:
        """Largest joint speed (rad/s or m/s): how far from rest the trunk is."""
        return float(np.abs(self.data.qvel).max())

    def step(self, count: int = 1) -> None:
        """Advance ``count`` time steps with the servo loop.

        Raises
        ------
        SimulationUnstableError
            MuJoCo found the state diverging (it resets the data; the trunk restarts straight).
        """
        m, d = self.model, self.data
        gain = self.integral_gain * m.opt.timestep
        target = self.target.ravel()
        warning = d.warning[mujoco.mjtWarning.mjWARN_BADQACC]
        before = warning.number
        for _ in range(count):
            if gain:
                self.integral += gain * (target - d.ten_length[: self._tendons])
                np.clip(self.integral, -self.integral_limit, self.integral_limit, out=self.integral)
            d.ctrl[: self._tendons] = target + self.integral
            mujoco.mj_step(m, d)
        if warning.number != before:
            self.unstable += 1
            self.integral[:] = 0.0
            raise SimulationUnstableError(
                f"the MuJoCo model of {self.robot.name} went unstable at t = {d.time:.3f} s; "
                f"use a smaller timestep than {m.opt.timestep:g} s or softer cables"
            )

    def run(self, duration: float) -> None:
        """Advance by ``duration`` seconds of simulated time."""
        self.step(max(0, round(duration / self.timestep)))

    def settle(self, *, speed: float = 1e-4, timeout: float = 10.0, chunk: float = 0.1) -> float:
        """Step until every joint is slower than ``speed`` (or ``timeout`` s); returns the time taken (s)."""
        start = self.time
        while self.time - start < timeout:
            self.run(chunk)
            if self.speed() < speed:
                break
        return self.time - start


class PhysicsSim(ControllerSim):
    """The MuJoCo trunk on the service's protocol, in real time; constructed like ``ControllerSim``.

    Parameters
    ----------
    robot : Robot or RobotModel
    session : zenoh.Session
    prefix : str, optional
        Key prefix; default ``continuum/<robot name>``.
    rate_hz : float
        Rate of the control loop (Hz): every tick it reads the newest setpoint and steps MuJoCo up
        to the wall clock (several time steps per tick).
    state_rate_hz : float
        Rate of the published state (Hz).
    kp, kd : float
        Accepted for the same constructor as ``ControllerSim``; unused (the cables' stiffness and
        damping are in ``options``).
    initial : ndarray, shape (n_sections, N), optional
        Initial tangled cable lengths; default the straight mid-length pose.
    options : planner.mjcf.MjcfOptions, optional
        The model (gravity, time step, mechanics).
    gravity : float, optional
        Overrides ``options.gravity`` (m/s^2, along -z); default off.
    integral_gain, integral_limit : float
        The winch servo of :class:`TrunkPhysics`.
    settle : float
        Simulated seconds to let the model settle on its initial setpoints before it starts (s).
    """

    def __init__(
        self,
        robot,
        session: zenoh.Session,
        *,
        prefix: str | None = None,
        rate_hz: float = 1000.0,
        state_rate_hz: float = 100.0,
        kp: float = 3600.0,
        kd: float = 120.0,
        initial: np.ndarray | None = None,
        options: mjcf.MjcfOptions | None = None,
        gravity: float | None = None,
        integral_gain: float = 10.0,
        integral_limit: float = 0.02,
        settle: float = 1.0,
    ):
        super().__init__(
            robot, session, prefix=prefix, rate_hz=rate_hz, state_rate_hz=state_rate_hz, kp=kp, kd=kd, initial=initial
        )
        options = options or mjcf.MjcfOptions()
        if gravity is not None:
            options = dataclasses.replace(options, gravity=gravity)
        self.physics = TrunkPhysics(
            self.robot, options, integral_gain=integral_gain, integral_limit=integral_limit, initial=initial
        )
        self.physics.run(check_number(settle, "settle", low=0.0, strict=False))
        self._x = self.physics.cable_lengths()
        self._tip = self.physics.tip_position()
        self.sim_time = 0.0
        self.wall_time = 0.0
        self.slipped = 0.0  # simulated time given up when the simulation fell behind the clock (s)
        self.out_of_limits = 0  # published states that break a limit (planner.limit_violations)
        self.last_error: str | None = None
        self._tension = float(self.physics.tensions().max())

    @property
    def position(self) -> np.ndarray:
        """Measured cable lengths (n_sections, N): MuJoCo's tendon lengths, m."""
        with self._lock:
            return self._x.copy()

    @property
    def tip_position(self) -> np.ndarray:
        """Measured tip position (3,), m: the tip site of the MuJoCo model."""
        with self._lock:
            return self._tip.copy()

    def status(self) -> dict:
        """What ``<prefix>/controller/status`` answers: the measured tip, times and counters."""
        with self._lock:
            factor = self.sim_time / self.wall_time if self.wall_time > 0 else None
            return {
                "controller": "mujoco",
                "robot": self.robot.name,
                "session": self.session,
                "tip_position": self._tip.tolist(),
                "cable_lengths": self._x.tolist(),
                "tension_max": self._tension,
                "gravity": self.physics.gravity,
                "timestep": self.physics.timestep,
                "sim_time": self.sim_time,
                "real_time_factor": factor,
                "slipped": self.slipped,
                "last_error": self.last_error,
                "counters": {
                    "setpoints": self.setpoints_received,
                    "bad": self.bad_setpoints,
                    "foreign": self.foreign_setpoints,
                    "lost": self.lost_setpoints,
                    "replayed": self.replayed_setpoints,
                    "out_of_limits": self.out_of_limits,
                },
            }

    def start(self) -> PhysicsSim:
        """As ``ControllerSim.start``, plus the ``<prefix>/controller/status`` queryable."""
        super().start()
        self._entities.insert(
            1, self._session.declare_queryable(f"{self.prefix}/controller/status", self._on_status_query)
        )
        return self

    def _on_status_query(self, query: zenoh.Query) -> None:
        try:
            query.reply(f"{self.prefix}/controller/status", messages.encode(self.status()), encoding=JSON)
        except zenoh.ZError as exc:
            log.debug("status reply failed: %s", exc)

    def _loop(self) -> None:
        dt = 1.0 / self.rate_hz
        every = 1.0 / self.state_rate_hz
        physics = self.physics
        t0 = time.perf_counter()
        next_tick, next_state = t0, t0
        while not self._stop.is_set():
            with self._lock:
                target = self._target.copy()
            now = time.perf_counter() - t0
            behind = now - self.sim_time
            steps = math.floor(behind / physics.timestep)
            budget = max(1, math.ceil(10 * dt / physics.timestep))  # at most ten ticks' worth per tick
            if steps > budget:
                self.slipped += (steps - budget) * physics.timestep
                self.sim_time += (steps - budget) * physics.timestep
                steps = budget
            try:
                physics.command(target)
                physics.step(steps)
            except (mujoco.FatalError, SimulationUnstableError) as exc:
                self.last_error = str(exc)
                log.error("%s", exc)
            self.sim_time += steps * physics.timestep
            x, tip, tension = physics.cable_lengths(), physics.tip_position(), float(physics.tensions().max())
            with self._lock:
                self._x, self._tip, self._tension = x, tip, tension
                self.wall_time = time.perf_counter() - t0
            if time.perf_counter() >= next_state:
                next_state = max(next_state + every, time.perf_counter() - every)  # no burst after a stall
                if limit_violations(self.robot, x):
                    self.out_of_limits += 1
                try:
                    self._state_pub.put(messages.state_message(self.controller_id, self.sim_time, x))
                except zenoh.ZError as exc:
                    log.debug("state publish failed: %s", exc)
            next_tick += dt
            delay = next_tick - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -10 * dt:
                next_tick = time.perf_counter()

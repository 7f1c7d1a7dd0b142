"""The dual-loop runtime (paper section IV-A): outer 25 Hz, host 250 Hz, motor law 2 kHz.

One outer tick (40 ms) = 10 host ticks (4 ms) = 80 physics steps (0.5 ms, the motor law inside the plant):

- outer (25 Hz): take the newest target (``submit_target`` / ``step_outer`` / a ``TargetSource``), screen it,
  limit its Cartesian step, solve IK (``IKSolver``) for q_hat, start interpolating towards it;
- host (250 Hz): read the joints, screen the reading, estimate the wrench (twin + estimator), refresh the
  feed-forward tau_hat = g + C v, check force limit and watchdog, interpolate q_hat, limit it, build the MIT
  command of eq. 7, clamp it, send it;
- motor (2 kHz): the MIT law inside ``plant.step(8)`` (simulated) or inside the motors (hardware).

Holds (``hold_reason``): bad readings (NaN, frozen, too many lost replies) or a failed estimate re-send the
last good command (v_des = 0) and end when readings are good again; the watchdog freezes q_hat until a fresh
command; a force above the limit sets q_hat to the measured q (the spring lets go) and stays until
``clear_hold``. While holding, no IK runs; tracking resumes from the held set-point.

Time is counted in integer host ticks (t = tick / host_hz, no float accumulation). Two clocks: ``sim`` steps
a simulated robot (anything with ``step(n)`` and ``timestep``, like ``Plant``) as fast as it can; ``wall``
sleeps until each tick's deadline (hardware) and records the tick-start jitter.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from filic.control.feedforward import FeedForward
from filic.control.friction_compensation import FrictionCompensation
from filic.control.ik import IKConfig, IKResult, IKSolver, JointInterpolator, mat_to_quat
from filic.control.impedance import ImpedanceLaw, decoupled_stiffness
from filic.control.safety import SafetyConfig, SafetyMonitor, StaleReading
from filic.control.targets import CartesianTarget, TargetSource, as_target
from filic.control.tuning import resolve_gains
from filic.errors import FilicError
from filic.estimation.calibration import EstimatorCalibration
from filic.estimation.estimators import METHODS, make_estimator
from filic.estimation.twin import DigitalTwin
from filic.robots.config import RobotConfig
from filic.robots.interface import JointState, MitCommand, RobotInterface

ClockMode = Literal["auto", "sim", "wall"]
# holds that end by themselves once readings (and the estimate) are good again; watchdog holds end with a
# fresh command; force_limit and command_not_finite holds are latched until clear_hold()
_RESUMABLE = ("nan_reading", "frozen_readings", "stale_readings", "estimator_fault")


@runtime_checkable
class Steppable(Protocol):
    """A simulated robot: the runtime advances its physics by ``n`` steps of ``timestep`` seconds."""

    @property
    def timestep(self) -> float: ...

    def step(self, n: int = 1) -> None: ...


# a load tare first holds the start pose this long (s): under a load the feed-forward does not know the arm sags and
# rings for about half a second, and a tare inside that reads the spring's torque short of the load's (1 kg, the
# ideal plant: 81-88 % of the mass after the joint tare's 2 ticks, 100-101 % after 1 s; docs/experiments.md)
LOAD_SETTLE_S = 1.0


@dataclass(frozen=True)
class LoopConfig:
    """Rates, gains, estimator and limits of the inner loop. Gains ``None`` = the robot config's."""

    outer_hz: float = 25.0
    host_hz: float = 250.0
    motor_hz: float = 2000.0  # the MIT law's rate; a simulated robot's timestep must match it
    estimator: str = "inverse_dynamics"
    gains: str = "tuned"  # "tuned" (filic.control.tuning, per robot) or "robot" (the robot file's, v_hat = 0)
    kp_nm_per_rad: tuple[float, ...] | None = None  # per-joint override of the gain set
    kd_nm_s_per_rad: tuple[float, ...] | None = None
    velocity_feedforward: bool | None = None  # v_hat = d(q_hat)/dt; None: as the gain set says
    coriolis: bool = True  # tau_hat = g + C v (False: gravity only)
    # host ticks holding with feed-forward at start before any estimate (>= 1); None: 2, or LOAD_SETTLE_S with a
    # load tare (``settle``)
    settle_ticks: int | None = None
    tare_ticks: int = 25  # host ticks of still readings to tare the estimator at start (0: no tare)
    # the tare identifies a point load at this body's centre of mass and follows it through the pose (a gripper's
    # unknown object; filic.estimation.estimators, track_load); None: the paper's fixed joint-space tare
    tare_load_body: str | None = None
    # after a load tare, the feed-forward also holds the identified load (its gravity torque at the present pose):
    # the arm does not sag under it (beyond the paper; needs tare_load_body)
    load_feedforward: bool = False
    clock: ClockMode = "auto"  # sim for a Steppable robot, wall otherwise
    spin_s: float = 2e-4  # wall clock: busy-wait this long before each deadline
    ground_truth: bool = True  # query the robot's true_wrench() (simulation) for each observation
    ik: IKConfig = field(default_factory=IKConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    calibration: EstimatorCalibration | None = None  # torque scale + friction model for the estimator
    # Coulomb-friction feed-forward (filic.control.friction_compensation): fraction 0..1 of the calibration's
    # identified level (0 = off, the paper's law; needs ``calibration``), tanh width as a fraction of F_c / K
    friction_compensation: float = 0.0
    friction_band: float = 0.5
    # the estimator shrinks residuals by the friction's static band (filic.estimation.estimators; needs
    # ``calibration``): a free arm at rest reads no force, a contact at rest loses up to F_c per joint
    estimator_stiction: bool = False
    # the joint stiffness matrix whose TCP force-to-translation compliance is diagonal (filic.control.impedance.
    # decoupled_stiffness), from the twin's Jacobian at the host rate: a press along z no longer pushes the tip
    # sideways. Its diagonal is the motors' kp (2 kHz), the cross terms K_off (q_hat - q) go into tau_ff (250 Hz;
    # a hold on bad readings re-sends the last command, its cross terms as they were)
    compliance_decoupling: bool = False

    def settle(self) -> int:
        """Host ticks of holding before the tare: ``settle_ticks``, or by default 2 for the joint tare and
        LOAD_SETTLE_S for a load tare."""
        if self.settle_ticks is not None:
            return self.settle_ticks
        return round(LOAD_SETTLE_S * self.host_hz) if self.tare_load_body is not None else 2

    def validate(self) -> LoopConfig:
        for name in ("outer_hz", "host_hz", "motor_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise FilicError(f"loop {name} must be positive, got {value}")
        _ratio(self.host_hz, self.outer_hz, "host_hz / outer_hz")
        _ratio(self.motor_hz, self.host_hz, "motor_hz / host_hz")
        if self.estimator not in METHODS:
            raise FilicError(f"unknown estimator method {self.estimator!r} (known: {', '.join(METHODS)})")
        if self.clock not in ("auto", "sim", "wall"):
            raise FilicError(f"unknown clock {self.clock!r} (known: auto, sim, wall)")
        if self.tare_ticks < 0 or self.settle() < 1:
            raise FilicError(f"tare_ticks must be >= 0 and settle_ticks >= 1, got {self.tare_ticks}, "
                             f"{self.settle()}")
        if not (math.isfinite(self.friction_compensation) and 0.0 <= self.friction_compensation <= 1.0):
            raise FilicError(f"friction_compensation must be in 0..1, got {self.friction_compensation}")
        if self.friction_compensation > 0 and self.calibration is None:
            raise FilicError("friction compensation needs an estimator calibration (its identified friction model)")
        if self.load_feedforward and self.tare_load_body is None:
            raise FilicError("the load feed-forward needs a load tare (tare_load_body) to identify the load")
        if self.estimator_stiction and self.calibration is None:
            raise FilicError("the estimator's stiction band needs an estimator calibration (its friction model)")
        self.ik.validate()
        self.safety.validate()
        return self


def _ratio(fast: float, slow: float, what: str) -> int:
    r = fast / slow
    k = round(r)
    if k < 1 or abs(r - k) > 1e-9 * max(1.0, r):
        raise FilicError(f"{what} must be a whole number, got {r:g}")
    return int(k)


@dataclass(frozen=True)
class Observation:
    """What the outer loop sees at 25 Hz. Frames: world; wrench = robot on environment at the TCP."""

    t: float  # s since the loop started
    q: np.ndarray  # rad, screened reading
    v: np.ndarray  # rad/s
    tau: np.ndarray  # Nm, measured (motor current), spikes removed
    ee_pos: np.ndarray  # m, TCP position from the twin at q
    ee_quat: np.ndarray  # w x y z, TCP orientation (world from TCP)
    wrench: np.ndarray  # (6,) estimated: force N, torque Nm about the TCP
    # (6,) from the plant when simulated, None on hardware: the mean over the physics steps since the previous
    # observation (one outer tick in ``step_outer``) where the robot tracks its truth (``Plant``), else this step's
    true_wrench: np.ndarray | None
    q_hat: np.ndarray  # rad, the set-point sent last
    target: np.ndarray  # m, the target position the IK aimed at (after the safety limits)
    reachable: bool
    holding: str | None  # why the arm holds (watchdog, force_limit, nan_reading, ...), None when tracking
    true_force_peak: float | None = None  # N, the largest true |F| at any physics step of that window (simulated)


@dataclass(frozen=True)
class JitterStats:
    """Wall clock: |period - nominal| between consecutive host-tick starts (us), worst start lateness against
    the schedule (us), and overruns (ticks that started more than one period late)."""

    ticks: int
    period_error_us_median: float
    period_error_us_p99: float
    period_error_us_max: float
    lateness_us_max: float
    overruns: int


def _percentile_us(values_ns: Any, q: float) -> float:
    arr = np.asarray(values_ns, dtype=float)
    return float(np.percentile(arr, q) / 1e3) if arr.size else float("nan")


class ControlLoop:
    """The inner loop of one arm: IK, feed-forward, impedance, safety, estimation, at exact multi-rates."""

    def __init__(self, robot_config: RobotConfig, robot: RobotInterface, config: LoopConfig | None = None,
                 mjcf: str | Path | None = None) -> None:
        self.cfg = (config or LoopConfig()).validate()
        cfg = self.cfg
        n = robot_config.n_joints
        if robot.n_joints != n:
            raise FilicError(f"the robot drives {robot.n_joints} joints but the robot config names {n}")
        self.robot_config = robot_config
        self.robot = robot
        self.n = n
        self.twin = DigitalTwin(robot_config, mjcf)
        self.gains, self.velocity_feedforward = resolve_gains(
            robot_config, cfg.gains, cfg.kp_nm_per_rad, cfg.kd_nm_s_per_rad, cfg.velocity_feedforward)
        self.law = ImpedanceLaw(self.gains)
        if cfg.compliance_decoupling and np.any(self.gains.kp <= 0):  # else every tick would fall back
            raise FilicError("compliance decoupling needs a positive stiffness on every joint, got "
                             f"{self.gains.kp.tolist()}")
        self._kp_max = robot_config.motors.kp_max if robot_config.motors is not None else math.inf
        self.estimator = make_estimator(cfg.estimator, self.twin, rate_hz=cfg.host_hz)
        if cfg.calibration is not None:
            if np.shape(cfg.calibration.torque_scale) != (n,):
                raise FilicError(f"the estimator calibration is for {np.size(cfg.calibration.torque_scale)} joints, "
                                 f"the robot has {n}")
            cfg.calibration.apply(self.estimator)
            self.estimator.stiction = cfg.estimator_stiction
        if cfg.tare_load_body is not None:
            self.estimator.track_load(cfg.tare_load_body)
        self.feedforward = FeedForward(self.twin, coriolis=cfg.coriolis)
        self.friction_ff: FrictionCompensation | None = None
        if cfg.friction_compensation > 0 and cfg.calibration is not None:
            self.friction_ff = FrictionCompensation.from_friction(
                cfg.calibration.friction, self.gains.kp, cfg.friction_compensation, cfg.friction_band)
        margin = cfg.safety.joint_limit_margin_rad
        self.ik = IKSolver(robot_config, cfg.ik, mjcf, joint_limit_margin_rad=margin)
        self.safety = SafetyMonitor(robot_config, cfg.safety, self.ik.lower, self.ik.upper)
        self.ticks_per_outer = _ratio(cfg.host_hz, cfg.outer_hz, "host_hz / outer_hz")
        self.host_period = 1.0 / cfg.host_hz
        self.outer_period = 1.0 / cfg.outer_hz
        simulated = isinstance(robot, Steppable)
        mode = cfg.clock if cfg.clock != "auto" else ("sim" if simulated else "wall")
        if mode == "sim" and not simulated:
            raise FilicError("the sim clock needs a simulated robot (with step() and timestep)")
        self.mode = mode
        self.steps_per_host = 0
        if simulated:
            dt = float(robot.timestep)  # type: ignore[attr-defined]
            if not (dt > 0 and abs(1.0 / dt - cfg.motor_hz) <= 1e-6 * cfg.motor_hz):
                raise FilicError(f"the plant timestep {dt:g} s does not match motor_hz {cfg.motor_hz:g} "
                                 f"(the MIT law runs once per physics step)")
            self.steps_per_host = _ratio(1.0 / dt, cfg.host_hz, "physics rate / host_hz")
        self._has_stale = hasattr(robot, "stale")  # per-joint lost-reply flags (the hardware driver's)
        true_wrench = getattr(robot, "true_wrench", None)
        self._true_wrench: Callable[[], np.ndarray] | None = (
            true_wrench if cfg.ground_truth and callable(true_wrench) else None)
        window = getattr(robot, "true_wrench_window", None)
        self._true_window: Callable[[], tuple[np.ndarray, float] | None] | None = (
            window if self._true_wrench is not None and callable(window) else None)
        # run-time state
        self.tick = 0  # host ticks since start (after the tare)
        self.physics_steps = 0  # physics steps since start (after the tare)
        self.started = False
        self.host_ns: deque[int] = deque(maxlen=200_000)  # host work per tick (ns)
        self.outer_ns: deque[int] = deque(maxlen=20_000)  # outer planning (IK) per outer tick (ns)
        self._late_ns: deque[int] = deque(maxlen=200_000)  # wall clock: tick start - its deadline (ns)
        self._period_err_ns: deque[int] = deque(maxlen=200_000)  # |start - previous start - period| (ns)
        self._last_start: float | None = None
        self._overruns = 0
        self._wall_t0 = 0.0
        zeros = np.zeros(n)
        self.state = JointState(zeros.copy(), zeros.copy(), zeros.copy())
        self.wrench = np.zeros(6)
        self.q_set = zeros.copy()
        self.last_command: MitCommand | None = None
        # the motors' torque step (Nm) when the last command replaced the one before (MitCommand.torque_step),
        # handed to the estimator; offline estimators fed the same readings need it too (estimator dynamic)
        self.torque_step = zeros.copy()
        self.last_ik: IKResult | None = None
        self.hold_reason: str | None = None
        self._interp = JointInterpolator(zeros, self.ticks_per_outer)
        self._target: CartesianTarget | None = None
        self._t_command = 0.0
        self._planned_pos = np.zeros(3)
        self._planned_quat = np.array([1.0, 0, 0, 0])
        self._ik_target = np.zeros(3)
        self._ik_seed = zeros.copy()
        self._replan_from_set = False
        # called after each host tick's work, before the clock advances: ``fn(loop)`` sees that tick's screened
        # reading (``loop.state``), estimate and command (analysis, logging; keep it fast on hardware)
        self.tick_listeners: list[Callable[[ControlLoop], None]] = []
        # a tare asked for mid-run (``request_tare``): readings still wanted, those taken, tares done, the last refusal
        self._tare_wanted = 0
        self._tare_readings: list[JointState] = []
        self.retares = 0
        self.tare_error: str | None = None

    # -- time ------------------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Loop time (s): host ticks since start / host rate (exact integer count)."""
        return self.tick / self.cfg.host_hz

    def _advance(self) -> None:
        if self.steps_per_host:
            self.robot.step(self.steps_per_host)  # type: ignore[attr-defined]
            self.physics_steps += self.steps_per_host
        if self.mode == "wall":
            deadline = self._wall_t0 + (self.tick + 1) * self.host_period
            now = time.perf_counter()
            if deadline - now > self.cfg.spin_s:
                time.sleep(deadline - now - self.cfg.spin_s)
            while time.perf_counter() < deadline:
                pass

    def jitter(self) -> JitterStats:
        """Tick-timing statistics of the wall clock (empty under the sim clock)."""
        err = self._period_err_ns
        return JitterStats(
            ticks=len(self._late_ns),
            period_error_us_median=_percentile_us(err, 50),
            period_error_us_p99=_percentile_us(err, 99),
            period_error_us_max=float(max(err) / 1e3) if err else float("nan"),
            lateness_us_max=float(max(self._late_ns) / 1e3) if self._late_ns else float("nan"),
            overruns=self._overruns,
        )

    # -- start -----------------------------------------------------------------------------------------
    def _read(self) -> tuple[JointState | None, bool]:
        try:
            state = self.robot.read()
        except StaleReading:
            return None, True
        if not self._has_stale:
            return state, False
        stale = self.robot.stale  # type: ignore[attr-defined]
        return state, bool(np.any(stale))

    def start(self) -> Observation:
        """Enable the motors, hold the present pose with gravity feed-forward, tare the estimator; first obs.

        Readings taken before the first held tick (a motor's torque before motor mode) are never estimated
        on: ``settle_ticks`` host ticks of holding come first, then ``tare_ticks`` of taring (the tool must
        touch nothing meanwhile), then the loop's clock starts at t = 0.
        """
        if self.started:
            return self.observation()
        self.robot.enable()
        state, stale = self._read()
        if state is None or stale:
            raise FilicError("no reading from the robot at start")
        state.validate(self.n)
        self.state = state
        self.q_set = self.ik.clip(state.q)
        self._interp.retarget(self.q_set, self.q_set)
        self._ik_seed = self.q_set.copy()
        self.ik.reset(self.q_set)
        pos, rot = self.ik.forward(self.q_set)
        self._planned_pos, self._planned_quat = pos, mat_to_quat(rot)
        self._ik_target = pos.copy()
        self._target = CartesianTarget(pos.copy(), None)
        self.started = True
        self._wall_t0 = time.perf_counter()
        readings = []
        settle = self.cfg.settle()
        for k in range(settle + self.cfg.tare_ticks):
            tau_hat = self.feedforward.compute(self.state.q, self.state.v)
            self._send(self.law.command(self.q_set, tau_hat, t=self.t))
            self._advance()
            self.tick += 1
            state, stale = self._read()
            if state is not None and not stale:
                state.validate(self.n)
                self.state = state
                if k >= settle:
                    readings.append(state)
        if readings:
            self.estimator.tare(readings)
        self.tick = 0
        self.physics_steps = 0
        if self._true_window is not None:
            self.robot.track_true_wrench(True)  # type: ignore[attr-defined]  # the window starts at t = 0
        self._wall_t0 = time.perf_counter()
        self._last_start = None
        self._t_command = self.t
        self.wrench = self.estimator.update_arrays(self.state.q, self.state.v, self.state.tau, self.t).copy()
        self.safety.screen_reading(self.state, False, self.t)
        return self.observation()

    def stop(self) -> None:
        """Exit motor mode."""
        self.robot.disable()
        self.started = False

    def release(self) -> None:
        """Out of motor mode whatever happened: ``stop`` a started loop, and disable a robot whose ``start`` failed
        after enabling it (motors enabled, the loop not started)."""
        if self.started:
            self.stop()
        elif getattr(self.robot, "enabled", False):
            self.robot.disable()

    def request_tare(self, ticks: int | None = None) -> None:
        """Tare the estimator again on the next ``ticks`` usable readings (default ``tare_ticks``), as ``start``
        does: nothing may touch the tool and the arm should hold still meanwhile (between two episodes of a
        session). ``tare_pending`` stays True until it is done; a tare the estimator refuses (it found an
        impossible load: something touched the tool) keeps the previous one and says why in ``tare_error``."""
        n = self.cfg.tare_ticks if ticks is None else int(ticks)
        if n < 1:
            raise FilicError(f"a tare needs at least one reading, got {n}")
        self._tare_readings = []
        self._tare_wanted = n
        self.tare_error = None

    @property
    def tare_pending(self) -> bool:
        """A ``request_tare`` not finished yet."""
        return self._tare_wanted > 0

    def _collect_tare(self, state: JointState, t: float) -> None:
        self._tare_readings.append(replace(state, t=t))  # on the loop's clock, as the estimator's updates are
        if len(self._tare_readings) < self._tare_wanted:
            return
        readings, self._tare_readings, self._tare_wanted = self._tare_readings, [], 0
        snapshot = (self.estimator.bias.copy(), self.estimator.load_kg, self.estimator.load_torque_nm.copy())
        try:
            self.estimator.tare(readings)
            self.retares += 1
        except FilicError as exc:
            self.estimator.bias, self.estimator.load_kg, self.estimator.load_torque_nm = snapshot
            self.tare_error = str(exc)

    def clear_hold(self) -> None:
        """Operator reset after a force stop: release the latch and track again from the present pose."""
        self.safety.clear()
        self.hold_reason = None
        self._replan_from_set = True

    # -- outer rate ------------------------------------------------------------------------------------
    def submit_target(self, target: CartesianTarget | np.ndarray | list[float] | tuple[float, ...]) -> bool:
        """The newest outer-loop command (any time; time-stamped now). False if rejected (non-finite)."""
        tgt = as_target(target)
        if not self.safety.screen_target(tgt, self.t):
            return False
        self._target = tgt
        self._t_command = self.t
        return True

    def _plan(self) -> None:
        """Outer tick: IK on the newest target; interpolation from the present set-point towards it."""
        t0 = time.perf_counter_ns()
        if self.hold_reason == "watchdog" and self.t - self._t_command <= self.safety.watchdog_s:
            self.hold_reason = None  # a fresh command arrived
        if self.hold_reason is not None or self._target is None:
            self._interp.retarget(self.q_set, self.q_set)
            self._replan_from_set = True
            return
        if self._replan_from_set:
            self._ik_seed = self.q_set.copy()
            pos, rot = self.ik.forward(self.q_set)
            self._planned_pos, self._planned_quat = pos, mat_to_quat(rot)
            self._replan_from_set = False
        target = self.safety.limit_target(self._target, self._planned_pos, self._planned_quat, self.t)
        result = self.ik.solve(target, self._ik_seed, horizon_s=self.outer_period)
        self.safety.flag("unreachable", not result.reachable, self.t,
                         f"target {np.round(self._target.position, 3).tolist()} m out of reach")
        self.last_ik = result
        self._ik_target = np.asarray(target.position, dtype=float)
        self._ik_seed = result.q
        self._planned_pos, self._planned_quat = result.position, mat_to_quat(result.rotation)
        self._interp.retarget(self.q_set, result.q)
        self.outer_ns.append(time.perf_counter_ns() - t0)

    # -- host rate -------------------------------------------------------------------------------------
    def host_tick(self, lock: AbstractContextManager[Any] | None = None) -> None:
        """One 4 ms host tick (plans first on an outer-tick boundary), then advance the clock.

        ``lock`` (``filic.control.loop_thread``): held over the tick's work, released while it waits for the next
        deadline, so that another thread can submit targets and observe between ticks.
        An exception from the robot (a driver error, a keyboard interrupt) disables the motors, then propagates.
        """
        with lock if lock is not None else nullcontext():
            self._tick_work()
        self._advance()
        self.tick += 1

    def _tick_work(self) -> None:
        if not self.started:
            self.start()
        sub = self.tick % self.ticks_per_outer
        if sub == 0:
            self._plan()
        if self.mode == "wall":
            now = time.perf_counter()
            late = now - (self._wall_t0 + self.tick * self.host_period)
            self._late_ns.append(int(abs(late) * 1e9))
            if self._last_start is not None:
                self._period_err_ns.append(int(abs(now - self._last_start - self.host_period) * 1e9))
            self._last_start = now
            if late > self.host_period:
                self._overruns += 1
        t0 = time.perf_counter_ns()
        try:
            self._host_work(sub + 1)
        except BaseException:
            self._emergency_stop()
            raise
        self.host_ns.append(time.perf_counter_ns() - t0)
        for listener in self.tick_listeners:
            listener(self)

    def _emergency_stop(self) -> None:
        """An error escaped the host tick (e.g. the driver lost a motor): leave motor mode, best effort."""
        self.started = False
        try:
            self.robot.disable()
        except Exception:  # the original error matters more than a failed disable
            pass

    def _hold_last_command(self, reason: str) -> None:
        """Re-send the last good command with v_des = 0 (a hold carries no velocity), latching ``reason``."""
        cmd = self.last_command
        if self.hold_reason is None or self.hold_reason == "watchdog":
            self.hold_reason = reason
        if cmd is not None:
            if cmd.v_des.any():
                cmd = MitCommand(cmd.q_des, np.zeros(self.n), cmd.kp, cmd.kd, cmd.tau_ff, self.t)
            self._send(cmd)

    def _send(self, cmd: MitCommand) -> None:
        """Send ``cmd`` to the motors and hand the estimator the torque step it makes at the last good reading
        (``MitCommand.torque_step``, kept as ``torque_step``): every command goes through here."""
        self.robot.send(cmd)
        self.torque_step = cmd.torque_step(self.last_command, self.state.q, self.state.v, self.safety.torque_limit)
        self.estimator.command_step(self.torque_step)
        self.last_command = cmd

    def _host_work(self, k: int) -> None:
        t = self.t
        safety = self.safety
        raw, stale = self._read()
        check = safety.screen_reading(raw, stale, t)
        if not check.usable or check.state is None:
            self._hold_last_command(check.reason)
            return
        if self.hold_reason in _RESUMABLE:
            self.hold_reason = None  # readings are good again: track from the held set-point
        state = check.state
        self.state = state
        if self._tare_wanted:
            self._collect_tare(state, t)
        q, v = state.q, state.v
        try:
            wrench = self.estimator.update_arrays(q, v, state.tau, t)
        except FilicError:
            safety.flag("estimator_fault", True, t, "wrench estimate not finite")
            self._hold_last_command("estimator_fault")
            return
        safety.flag("estimator_fault", False, t)
        self.wrench = wrench
        tau_hat = self.feedforward.compute_synced() if self.cfg.coriolis else self.feedforward.compute(q, v)
        if self.cfg.load_feedforward:  # the estimate above computed it at this reading's pose
            tau_hat = tau_hat + self.estimator.load_torque_nm
        hold_q: np.ndarray | None = None
        if safety.check_force(wrench, t):
            if self.hold_reason != "force_limit":
                self.hold_reason = "force_limit"
                self.q_set = self.ik.clip(q)  # stop and hold where the arm is: the spring lets go
            hold_q = self.q_set
        elif safety.watchdog(t, self._t_command):
            self.hold_reason = "watchdog"
            hold_q = self.q_set
        elif self.hold_reason == "watchdog":
            self.hold_reason = None  # a fresh command arrived
        if self.hold_reason is not None and hold_q is None:
            hold_q = self.q_set
        v_hat = None
        if hold_q is not None:
            q_set = hold_q
        else:
            q_set = safety.limit_setpoint(self._interp.sample(k), self.q_set, t)
            if self.velocity_feedforward:
                v_hat = self._interp.rate_rad_per_tick * self.cfg.host_hz
        if self.friction_ff is not None:
            tau_hat = tau_hat + self.friction_ff.torque(q_set, q)
        kp = None
        if self.cfg.compliance_decoupling:  # the twin is synced to q: its Jacobian is this reading's
            try:
                stiffness = decoupled_stiffness(self.twin.jacobian(), self.gains.kp)
            except FilicError:  # near a singularity: the joint springs for this tick
                stiffness = None
            safety.flag("decoupling_singular", stiffness is None, t, "TCP Jacobian near a singularity")
            if stiffness is not None:
                kp = np.minimum(np.diag(stiffness), self._kp_max)  # the motors' springs, within their range
                stiffness[np.diag_indices(self.n)] -= kp
                tau_hat = tau_hat + stiffness @ (q_set - q)  # the cross terms (and any excess) at the host rate
        checked = safety.finalize_command(self.law.command(q_set, tau_hat, v_hat, t, kp), q, v, t)
        if checked is None:
            self._hold_last_command("command_not_finite")
            return
        self._send(checked)
        self.q_set = q_set

    # -- driving ---------------------------------------------------------------------------------------
    def step_outer(self, target: CartesianTarget | np.ndarray | list[float] | None = None) -> Observation:
        """One 40 ms outer step: submit ``target`` (None: no new command), run 10 host ticks, observe."""
        if not self.started:
            self.start()
        if self.tick % self.ticks_per_outer:
            raise FilicError("step_outer called off an outer-tick boundary (mixed with host_tick calls)")
        if target is not None:
            self.submit_target(target)
        for _ in range(self.ticks_per_outer):
            self.host_tick()
        return self.observation()

    def run(self, source: TargetSource, duration_s: float,
            on_outer: Callable[[Observation], None] | None = None) -> list[Observation]:
        """Drive the loop from a TargetSource for ``duration_s`` (rounded to whole outer ticks)."""
        obs = self.start() if not self.started else self.observation()
        out = []
        for _ in range(round(duration_s * self.cfg.outer_hz)):
            obs = self.step_outer(source.next_target(obs))
            out.append(obs)
            if on_outer is not None:
                on_outer(obs)
        return out

    def observation(self) -> Observation:
        """The 25 Hz observation at the present state."""
        s = self.state
        pos, rot = self.twin.tcp_pose()
        ik = self.last_ik
        true, peak = None, None
        window = self._true_window() if self._true_window is not None else None
        if window is not None:
            true, peak = window
        elif self._true_wrench is not None:
            true = self._true_wrench()
            peak = float(np.linalg.norm(true[:3]))
        return Observation(
            t=self.t, q=s.q.copy(), v=s.v.copy(), tau=s.tau.copy(), ee_pos=pos, ee_quat=mat_to_quat(rot),
            wrench=self.wrench.copy(), true_wrench=None if true is None else np.asarray(true).copy(),
            q_hat=self.q_set.copy(), target=self._ik_target.copy(),
            reachable=True if ik is None else ik.reachable, holding=self.hold_reason, true_force_peak=peak,
        )

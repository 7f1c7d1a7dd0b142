"""``filic hardware calibrate``: the estimator's calibration of one arm, measured over its motor bus.

The sim's environments calibrate on the plant (``filic.estimation.calibration.calibrate_plant``); this is the same
calibration on an arm, through the codec, bus and driver of ``filic hardware hold``. Its result is the file that
``filic hardware run --calibration`` and ``filic hardware hold --calibration`` read. It does two things:
- **The torque constants**, from one known mass: the arm holds ``--poses`` poses near home, first unloaded, then
  with the mass hung at the TCP (on hardware the command asks for it and waits for Enter, holding the arm
  meanwhile). Each joint's scale is the least-squares ratio of the model's torque change to the measured one
  (``fit_torque_scale``).
- **The joint friction**, from ``--friction-s`` s of free motion about home (each joint on its own sinusoid, up to
  0.5 rad, ``FrictionExcitation``): the momentum observer's residual, fitted per joint as Coulomb plus viscous.

The arm is held in joint space, as in the sim's calibration (``filic.estimation.hold``): the config's joint PD about
the target plus the twin's gravity, one MIT command every 4 ms. It moves between poses on joint ramps of at most
``--speed-rad-s``. The run stops, and the motors leave motor mode, when a joint moves 1.5 times faster than the
fastest planned motion (the friction motion's 2.8 rad/s on joint 6 of the AIRBOT Play) or leaves its range, on
Ctrl-C or on an error. At the end the arm ramps back to the pose it started in before the motors are disabled.
Out of motor mode an arm without brakes falls, so start it resting in its rest pose, as for ``hardware hold``.

``--sim`` runs it on the simulated arm behind MIT motors on a virtual CAN bus. The mass is a constant force of
``m g`` down at the TCP (``PlantMotorBank.push``); that is a hung mass for every static reading the calibration
takes. The plant's true torque-constant errors and friction (``filic.sim.profiles``) are written beside the
identified ones.

Writes:
- ``OUT/calibration.json``: the calibration (``EstimatorCalibration.to_json``);
- ``OUT/metrics.json``: every pose's readings, the fit, the timing, and in sim the truth;
- ``OUT/calibration.png``: the friction fit per joint (residual against velocity, the fitted curve).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import threading
import time
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np

from filic.errors import FilicError
from filic.estimation.hold import HOST_RATE_HZ
from filic.outputs import prepare_out, progress_bar, summary, write_metrics

SPEED_MARGIN = 1.5  # a joint faster than this times the fastest planned motion stops the run
RANGE_MARGIN_RAD = 0.02  # a reading this far outside a joint's range stops the run
HOST_HZ = HOST_RATE_HZ  # the hold's ticks, as the plant-side calibration's


class ArmHold:
    """The joint hold of ``filic.estimation.hold`` on an arm behind its driver: each ``tick`` reads the arm, sends
    ``kp (q_target - q) + kd (v_target - v) + g_twin(q)`` as one MIT command and waits out the 4 ms period (the wall
    clock on hardware; a simulated bus advances one round per command instead)."""

    def __init__(self, robot: Any, config: Any, wall_clock: bool, max_speed_rad_s: float) -> None:
        from filic.estimation.twin import DigitalTwin

        self.robot, self.config = robot, config
        self.twin = DigitalTwin(config)
        self.kp, self.kd = config.control.kp_nm_per_rad, config.control.kd_nm_s_per_rad
        self.lower, self.upper = self.twin.model.jnt_range[:, 0], self.twin.model.jnt_range[:, 1]
        self.wall_clock = wall_clock
        self.max_speed_rad_s = max_speed_rad_s
        self.period_s = 1.0 / HOST_HZ
        self.ticks = 0
        self.overruns = 0
        self._deadline = 0.0
        self.limit_nm = np.asarray(config.control.torque_limit_nm, dtype=float)
        self.command: Any = None
        self.torque_step = np.zeros(config.n_joints)  # Nm: the motors' torque step at the last tick's command

    def start(self) -> np.ndarray:
        """Enable the motors and hold the present pose; returns it (rad)."""
        from filic.robots.interface import MitCommand

        self.robot.enable()
        q = self._screen(self.robot.read()).q
        self.command = MitCommand.hold(q, self.kp, self.kd, self.twin.gravity(q))
        self.robot.send(self.command)
        self._deadline = time.perf_counter()
        return np.asarray(q, dtype=float).copy()

    def _screen(self, state: Any) -> Any:
        values = np.concatenate([state.q, state.v, state.tau])
        if not np.all(np.isfinite(values)):
            raise FilicError("a joint reading is not finite: stopped")
        fast = np.flatnonzero(np.abs(state.v) > self.max_speed_rad_s)
        if fast.size:
            j = int(fast[0])
            raise FilicError(f"joint {j + 1} moved at {state.v[j]:+.2f} rad/s (limit {self.max_speed_rad_s:.2f}): "
                             "stopped")
        out = np.flatnonzero((state.q < self.lower - RANGE_MARGIN_RAD) | (state.q > self.upper + RANGE_MARGIN_RAD))
        if out.size:
            j = int(out[0])
            raise FilicError(f"joint {j + 1} at {state.q[j]:+.3f} rad left its range "
                             f"{self.lower[j]:+.3f}..{self.upper[j]:+.3f}: stopped")
        return state

    def tick(self, q_target: np.ndarray, v_target: np.ndarray | None = None) -> Any:
        """One host period towards ``q_target`` (rad) at ``v_target`` (rad/s); returns the reading after it, stamped
        with the hold's time (ticks / 250 Hz, s)."""
        from filic.robots.interface import MitCommand

        state = self._screen(self.robot.read())
        command = MitCommand.hold(np.clip(q_target, self.lower, self.upper), self.kp, self.kd,
                                  self.twin.gravity(state.q))
        if v_target is not None:
            command.v_des = np.asarray(v_target, dtype=float)
        self.robot.send(command)
        self.torque_step = command.torque_step(self.command, state.q, state.v, self.limit_nm)
        self.command = command
        self.ticks += 1
        if self.wall_clock:
            self._deadline += self.period_s
            wait = self._deadline - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            elif wait < -self.period_s:
                self.overruns += 1
                self._deadline = time.perf_counter()
        # on the loop's clock, as ControlLoop gives its estimator: the reply's own stamp is the host's receipt time,
        # which over a simulated bus is not the plant's
        return dataclasses.replace(self.robot.read(), t=self.ticks / HOST_HZ)

    def ramp_to(self, q_goal: np.ndarray, speed_rad_s: float) -> None:
        """Move every joint on a straight line in joint space to ``q_goal`` (rad), the fastest at ``speed_rad_s``."""
        q0 = self.robot.read().q.copy()
        q_goal = np.clip(np.asarray(q_goal, dtype=float), self.lower, self.upper)
        ticks = max(1, int(np.ceil(float(np.max(np.abs(q_goal - q0))) / speed_rad_s * HOST_HZ)))
        rate = (q_goal - q0) / ticks * HOST_HZ
        for k in range(1, ticks + 1):
            self.tick(q0 + (q_goal - q0) * k / ticks, rate)

    def mean_reading(self, q0: np.ndarray, settle_s: float, average_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Hold ``q0`` ``settle_s`` s, then average the readings for ``average_s`` s: (tau Nm, q rad)."""
        for _ in range(round(settle_s * HOST_HZ)):
            self.tick(q0)
        taus, qs = [], []
        for _ in range(max(1, round(average_s * HOST_HZ))):
            state = self.tick(q0)
            taus.append(state.tau)
            qs.append(state.q)
        return np.mean(taus, axis=0), np.mean(qs, axis=0)

    def hold_until(self, q0: np.ndarray, done: Callable[[], bool]) -> None:
        """Hold ``q0`` until ``done()`` (checked every tick)."""
        while not done():
            self.tick(q0)


def build_parser() -> argparse.ArgumentParser:
    from filic.hardware.bringup import add_arm_arguments

    parser = argparse.ArgumentParser(prog="filic hardware calibrate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="output folder (calibration.json, metrics.json, "
                        "calibration.png)")
    add_arm_arguments(parser, force_limit=False)
    parser.add_argument("--mass-kg", type=float, default=1.5,
                        help="the known mass hung at the TCP for the torque constants (kg, default 1.5)")
    parser.add_argument("--poses", type=int, default=4, help="poses for the torque constants (default 4)")
    parser.add_argument("--settle-s", type=float, default=3.0, help="hold before each reading (s, default 3)")
    parser.add_argument("--average-s", type=float, default=1.0, help="each reading's average (s, default 1)")
    parser.add_argument("--friction-s", type=float, default=8.0,
                        help="the free motion friction is identified from (s, default 8)")
    parser.add_argument("--speed-rad-s", type=float, default=0.3,
                        help="the fastest joint's speed between poses (rad/s, default 0.3)")
    parser.add_argument("--no-torque-scale", action="store_true",
                        help="skip the known-mass step (torque scale 1 on every joint): friction only")
    parser.add_argument("--seed", type=int, default=0, help="the poses' draw (default 0, as the sim's calibration)")
    return parser


def _check(args: argparse.Namespace) -> None:
    from filic.hardware.bringup import check_arm_arguments

    for name, lo, hi in (("mass_kg", 0.05, 10.0), ("settle_s", 0.0, 30.0), ("average_s", 0.02, 30.0),
                         ("friction_s", 2.0, 120.0), ("speed_rad_s", 0.02, 1.0)):
        value = getattr(args, name)
        if not (np.isfinite(value) and lo <= value <= hi):
            raise FilicError(f"--{name.replace('_', '-')} must be in {lo:g}..{hi:g}, got {value:g}")
    if not 1 <= args.poses <= 20:
        raise FilicError(f"--poses must be 1..20, got {args.poses}")
    check_arm_arguments(args)


def _ask(prompt: str) -> Callable[[], bool]:
    """Ask on the terminal without blocking the hold: ``done()`` turns true once Enter is pressed."""
    pressed = threading.Event()

    def wait() -> None:
        try:
            input(prompt)
        except EOFError:  # no terminal: a scripted run goes on at once
            pass
        pressed.set()

    threading.Thread(target=wait, name="calibrate-prompt", daemon=True).start()
    return pressed.is_set


def calibrate(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """Run the calibration (the module's docstring); writes calibration.json and returns the metrics."""
    from filic.estimation.calibration import (
        EstimatorCalibration,
        FrictionExcitation,
        expected_load_delta,
        fit_torque_scale,
        free_motion_residuals,
    )
    from filic.estimation.estimators import MomentumObserver
    from filic.estimation.experiments import static_poses
    from filic.estimation.friction import FrictionModel
    from filic.estimation.twin import DigitalTwin
    from filic.hardware.bringup import open_arm, sim_channel
    from filic.robots.config import RobotConfig
    from filic.sim.plant import GRAVITY

    config = RobotConfig.load(args.robot)
    poses = [] if args.no_torque_scale else static_poses(config, args.poses + 1, args.seed + 1000)[1:]
    metrics: dict[str, Any] = {"robot": config.name, "sim": args.sim, "mass_kg": args.mass_kg,
                               "poses_rad": [p.tolist() for p in poses], "settle_s": args.settle_s,
                               "average_s": args.average_s, "friction_s": args.friction_s}
    wall_t0 = time.perf_counter()
    with ExitStack() as stack:
        bank = None
        if args.sim:
            from filic.sim.motor_bus import PlantMotorBank
            from filic.sim.plant import Plant

            plant = Plant(config, profile=args.profile, scene=config.mjcf.parent / "scene.xml")
            bank = stack.enter_context(PlantMotorBank(plant, sim_channel()))
        robot = open_arm(config, args, stack, bank)
        stack.callback(lambda: robot.disable() if robot.enabled else None)  # before the bus closes
        excitation = FrictionExcitation(config, DigitalTwin(config))
        planned = max(float(np.max(excitation.amplitude_rad * excitation.omega_rad_s)), args.speed_rad_s)
        hold = ArmHold(robot, config, wall_clock=bank is None, max_speed_rad_s=SPEED_MARGIN * planned)
        work = (len(poses) * 2 * (args.settle_s + args.average_s) + args.friction_s) * HOST_HZ
        bar = progress_bar(round(work), "calibrate")
        stack.callback(bar.close)
        q_rest = hold.start()
        metrics["start_q_rad"] = q_rest.tolist()
        scale = np.ones(config.n_joints)
        if poses:
            readings: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {"unloaded": [], "loaded": []}
            for phase, order in (("unloaded", poses), ("loaded", poses[::-1])):
                if phase == "loaded":
                    hold.ramp_to(order[0], args.speed_rad_s)
                    if bank is not None:
                        bank.push([0.0, 0.0, -args.mass_kg * GRAVITY], bank.sim_time_s, float("inf"))
                    else:
                        bar.clear()
                        hold.hold_until(order[0], _ask(f"hang {args.mass_kg:g} kg at the TCP, then press Enter "))
                for q0 in order:
                    bar.set_postfix_str(f"{phase} pose {len(readings[phase]) + 1}/{len(poses)}", refresh=False)
                    hold.ramp_to(q0, args.speed_rad_s)
                    readings[phase].append(hold.mean_reading(q0, args.settle_s, args.average_s))
                    bar.update(round((args.settle_s + args.average_s) * HOST_HZ))
            readings["loaded"].reverse()
            if bank is not None:
                bank.push([0.0, 0.0, 0.0], bank.sim_time_s, float("inf"))
            else:
                bar.clear()
                hold.hold_until(poses[0], _ask("take the mass off, then press Enter "))
            twin = DigitalTwin(config)
            expected = np.array([expected_load_delta(twin, un[1], lo[1], args.mass_kg)
                                 for un, lo in zip(readings["unloaded"], readings["loaded"], strict=True)])
            tau_un = np.array([r[0] for r in readings["unloaded"]])
            tau_lo = np.array([r[0] for r in readings["loaded"]])
            scale = fit_torque_scale(tau_lo, tau_un, expected)
            metrics.update(tau_unloaded_nm=tau_un.tolist(), tau_loaded_nm=tau_lo.tolist(),
                           expected_delta_nm=expected.tolist(),
                           scale_fit_residual_nm=float(np.sqrt(np.mean((scale * (tau_lo - tau_un) - expected) ** 2))))
        bar.set_postfix_str("friction", refresh=False)
        hold.ramp_to(excitation.home, args.speed_rad_s)
        observer = MomentumObserver(DigitalTwin(config))
        observer.torque_scale = scale.copy()
        v, residual = free_motion_residuals(lambda q, v: (hold.tick(q, v), hold.torque_step), excitation, observer,
                                            args.friction_s, on_tick=bar.update)
        friction = FrictionModel.identify(v, residual)
        hold.ramp_to(excitation.home, args.speed_rad_s)
        hold.ramp_to(q_rest, args.speed_rad_s)
        bar.close()
        calibration = EstimatorCalibration(scale, friction)
        calibration.to_json(out / "calibration.json")
        metrics.update(torque_scale=scale.tolist(), coulomb_nm=friction.coulomb_nm.tolist(),
                       viscous_nm_s_per_rad=friction.viscous_nm_s_per_rad.tolist(), host_ticks=hold.ticks,
                       overruns=hold.overruns, lost_replies=robot.lost_replies.tolist(),
                       wall_s=time.perf_counter() - wall_t0)
        if bank is not None:
            metrics["truth"] = _truth(config, args.profile)
        _plot(out / "calibration.png", v, residual, friction, metrics.get("truth"))
    return metrics


def _truth(config: Any, profile_name: str) -> dict[str, list[float]]:
    """The plant profile's torque scale (1 + e: the joint receives (1 + e) times the reading) and friction."""
    from filic.sim.profiles import get_profile

    profile = get_profile(profile_name)
    n = config.n_joints
    return {"torque_scale": (1.0 + profile.per_joint(profile.torque_constant_error, n, "torque")).tolist(),
            "coulomb_nm": profile.per_joint(profile.frictionloss_nm, n, "friction").tolist(),
            "viscous_nm_s_per_rad": profile.per_joint(profile.damping_nm_s_per_rad, n, "damping").tolist()}


def _plot(path: Path, v: np.ndarray, residual: np.ndarray, friction: Any, truth: dict[str, list[float]] | None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = v.shape[1]
    fig, axes = plt.subplots(2, (n + 1) // 2, figsize=(3.2 * ((n + 1) // 2), 5.6), squeeze=False)
    for j, ax in enumerate(axes.flat[:n]):
        ax.scatter(v[::4, j], residual[::4, j], s=2, alpha=0.3, color="tab:gray", label="observer residual")
        grid = np.linspace(float(v[:, j].min()), float(v[:, j].max()), 200)
        fc, b = friction.coulomb_nm[j], friction.viscous_nm_s_per_rad[j]
        ax.plot(grid, fc * np.tanh(grid / friction.v_eps_rad_s) + b * grid, color="tab:blue", label="fit")
        if truth is not None:
            tc, tb = truth["coulomb_nm"][j], truth["viscous_nm_s_per_rad"][j]
            ax.plot(grid, tc * np.sign(grid) + tb * grid, color="tab:green", ls="--", label="plant (truth)")
        ax.set_title(f"joint {j + 1}: Fc {fc:.3f} Nm, b {b:.3f}", fontsize=9)
        ax.set_xlabel("v (rad/s)", fontsize=8)
        ax.set_ylabel("Nm", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes.flat[n:]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7, loc="upper left")
    fig.suptitle("friction identified over the motor bus (momentum-observer residual vs joint velocity)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    _check(args)
    out = prepare_out(args.out)
    m = calibrate(args, out)
    write_metrics(out, m)
    truth = m.get("truth")
    against = ""
    if truth is not None:
        err = np.abs(np.array(m["torque_scale"]) - truth["torque_scale"]).max()
        fc_err = np.abs(np.array(m["coulomb_nm"]) - truth["coulomb_nm"]).max()
        b_err = np.abs(np.array(m["viscous_nm_s_per_rad"]) - truth["viscous_nm_s_per_rad"]).max()
        against = (f"; vs the plant: scale within {err:.3f}, Coulomb within {fc_err:.3f} Nm, viscous within "
                   f"{b_err:.3f} Nm s/rad")
    print(f"torque scale {np.round(m['torque_scale'], 3).tolist()}, Coulomb {np.round(m['coulomb_nm'], 3).tolist()} "
          f"Nm, viscous {np.round(m['viscous_nm_s_per_rad'], 3).tolist()} Nm s/rad", file=sys.stderr)
    summary(f"hardware calibrate: {m['host_ticks']} ticks in {m['wall_s']:.1f} s, {m['overruns']} overruns, lost "
            f"replies {sum(m['lost_replies'])}{against} -> {out / 'calibration.json'} (filic hardware run "
            f"--calibration)")
    return 0

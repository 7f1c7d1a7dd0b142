"""``filic hardware hold``: bring an arm up. Enable its motors, hold the present pose under the inner loop, read
the sensorless wrench estimate live, then disable the motors.

It is the first thing to run on a real arm, before any policy. It checks four things:
- the CAN wiring and motor ids (every motor must answer enter-motor-mode);
- the loop's timing (250 Hz host ticks on the wall clock: jitter, overruns, lost replies);
- the gravity feed-forward (the arm must hold still);
- the estimator (push the tool by hand and watch ``|F|`` in the progress line).

The loop is the one policies run on (``filic.control.runtime.ControlLoop``, wall clock), with all of its safety
layer: torque and joint limits, the watchdog, and the stop on an estimated force above ``--force-limit-n``. That
stop holds the measured pose until the end of the run. The motors are disabled whatever happens: at the end, on
Ctrl-C, or on an error. Out of motor mode an arm without brakes falls, so start it resting in its rest pose (on its
stops) or hold it up by hand at the end.

``--sim`` runs the same path on the simulated arm, the plant behind MIT motors on a python-can virtual bus
(``filic.sim.motor_bus.PlantMotorBank``). Everything goes through the same codec, bus and driver code as on
hardware. A push of ``--push-n`` N (down, on the tool, in the run's middle third) stands in for the hand, and the
plant's true wrench is recorded beside the estimate.

Writes:
- ``OUT/trace.csv``: per 40 ms, the estimate (N, Nm, world frame, robot on environment), the truth in sim, and the
  hold;
- ``OUT/wrench.png``, and ``OUT/hold.rrd`` (the same trace for the rerun viewer: ``rerun OUT/hold.rrd``);
- ``OUT/metrics.json``: the timing, the lost replies, the holds, and the force figures.
"""

from __future__ import annotations

import argparse
import csv
import time
import uuid
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np

from filic.errors import FilicError
from filic.outputs import prepare_out, progress_bar, summary, write_metrics

FIELDS = ("t_s", "fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm", "force_norm_n")
TRUE_FIELDS = ("true_fx_n", "true_fy_n", "true_fz_n")
SIM_REPLY_TIMEOUT_S = 0.05  # the simulated motors are a Python thread in the same process: allow for the GIL


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="filic hardware hold", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="output folder")
    add_arm_arguments(parser)
    parser.add_argument("--seconds", type=float, default=10.0, help="how long to hold (s, default 10)")
    parser.add_argument("--estimator", default="inverse_dynamics",
                        help="the wrench estimator (filic.estimation.estimators.METHODS; default the paper's)")
    parser.add_argument("--calibration", default=None, metavar="FILE",
                        help="the arm's estimator calibration (filic hardware calibrate's calibration.json: torque "
                             "scale and friction model; default none, the paper's estimator)")
    parser.add_argument("--push-n", type=float, default=None,
                        help="--sim only: push the tool down with this force (N) in the run's middle third "
                             "(default 10; 0: no push)")
    return parser


def add_arm_arguments(parser: argparse.ArgumentParser, force_limit: bool = True) -> None:
    """The options that reach an arm (shared by ``hardware hold``, ``run`` and ``calibrate``): robot, bus, sim, and
    with ``force_limit`` the estimated-force stop (the inner loop's; ``calibrate`` runs without that loop)."""
    parser.add_argument("--robot", default="airbot_play", help="robot config name or .toml path (its [motors])")
    parser.add_argument("--interface", default="socketcan",
                        help="python-can interface of the motor bus: socketcan (default), pcan, slcan, ...")
    parser.add_argument("--channel", default="can0", help="CAN channel (default can0)")
    parser.add_argument("--bitrate", type=int, default=None,
                        help="CAN bitrate for interfaces that set it (pcan, slcan); socketcan's is `ip link`'s")
    parser.add_argument("--sim", action="store_true",
                        help="the simulated arm behind MIT motors on a virtual CAN bus instead of hardware")
    if force_limit:
        parser.add_argument("--force-limit-n", type=float, default=40.0,
                            help="stop and hold the measured pose above this estimated force (N, default 40)")
    parser.add_argument("--reply-timeout-ms", type=float, default=None,
                        help="how long an exchange waits for the motors' replies (ms; default 3, with --sim 50)")
    parser.add_argument("--profile", default="default",
                        help="--sim only: how the plant differs from the twin (filic.sim.profiles; default default)")


def check_seconds(value: float, flag: str = "--seconds") -> None:
    """One-line error unless ``value`` (s) is in (0, 3600], naming ``flag``."""
    if not (np.isfinite(value) and 0.0 < value <= 3600.0):
        raise FilicError(f"{flag} must be in (0, 3600], got {value:g}")


def check_arm_arguments(args: argparse.Namespace) -> None:
    """One-line errors for ``add_arm_arguments``'s values (the force limit where the parser has it)."""
    force_limit = getattr(args, "force_limit_n", None)
    if force_limit is not None and not (np.isfinite(force_limit) and force_limit > 0):
        raise FilicError(f"--force-limit-n must be positive, got {force_limit:g}")
    if args.reply_timeout_ms is not None and not (np.isfinite(args.reply_timeout_ms) and args.reply_timeout_ms > 0):
        raise FilicError(f"--reply-timeout-ms must be positive, got {args.reply_timeout_ms:g}")
    if not args.sim and args.profile != "default":
        raise FilicError("--profile is for the simulated arm: add --sim")


def open_arm(config: Any, args: argparse.Namespace, stack: ExitStack, bank: Any = None) -> Any:
    """The arm's driver (``HardwareRobot``) on ``args``' bus, or on ``bank``'s virtual channel (``--sim``); the bus
    closes when ``stack`` unwinds. Motors are not enabled yet."""
    from filic.hardware.robot import HardwareRobot

    if config.motors is None:
        raise FilicError(f"robot {config.name!r} has no [motors] section in its config; cannot drive hardware")
    timeout_s = (args.reply_timeout_ms / 1e3 if args.reply_timeout_ms is not None
                 else SIM_REPLY_TIMEOUT_S if bank is not None else 0.003)
    channel, interface = (bank.channel, bank.interface) if bank is not None else (args.channel, args.interface)
    bus_kwargs = {"bitrate": args.bitrate} if args.bitrate is not None else None
    robot = HardwareRobot.open(config, channel, interface, reply_timeout_s=timeout_s,
                               enable_timeout_s=max(0.1, timeout_s), bus_kwargs=bus_kwargs)
    stack.callback(robot.bus.close)
    return robot


def sim_channel() -> str:
    """A fresh virtual CAN channel's name (``--sim``)."""
    return f"filic-sim-{uuid.uuid4().hex}"


def _check(args: argparse.Namespace) -> None:
    from filic.estimation.estimators import METHODS

    check_seconds(args.seconds)
    check_arm_arguments(args)
    if args.estimator not in METHODS:
        raise FilicError(f"unknown --estimator {args.estimator!r} (known: {', '.join(METHODS)})")
    if not args.sim and args.push_n is not None:
        raise FilicError("--push-n is for the simulated arm: add --sim")
    if args.push_n is not None and not (np.isfinite(args.push_n) and 0.0 <= args.push_n <= 200.0):
        raise FilicError(f"--push-n must be 0..200 N, got {args.push_n:g}")


def hold(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """Run the hold (see the module's docstring); returns the metrics (also written, with the trace, as it ends)."""
    from filic.control.runtime import ControlLoop, LoopConfig
    from filic.control.safety import SafetyConfig
    from filic.estimation.calibration import EstimatorCalibration
    from filic.robots.config import RobotConfig

    config = RobotConfig.load(args.robot)
    calibration = None if args.calibration is None else EstimatorCalibration.from_json(args.calibration,
                                                                                        config.n_joints)
    rows: list[list[float]] = []
    holds: list[tuple[float, str]] = []
    metrics: dict[str, Any] = {"robot": config.name, "sim": args.sim, "seconds_asked": args.seconds,
                               "estimator": args.estimator, "force_limit_n": args.force_limit_n,
                               "calibration": args.calibration}
    with ExitStack() as stack:
        bank = None
        if args.sim:
            from filic.sim.motor_bus import PlantMotorBank
            from filic.sim.plant import Plant

            plant = Plant(config, profile=args.profile, scene=config.mjcf.parent / "scene.xml")
            bank = stack.enter_context(PlantMotorBank(plant, sim_channel()))
        robot = open_arm(config, args, stack, bank)
        loop = ControlLoop(config, robot, LoopConfig(estimator=args.estimator, clock="wall", ground_truth=False,
                                                     calibration=calibration,
                                                     safety=SafetyConfig(force_limit_n=args.force_limit_n)))
        stack.callback(loop.release)  # runs before the bus closes (the stack unwinds last in, first out)
        t_wall = time.perf_counter()
        obs = loop.start()
        target = obs.ee_pos.copy()
        steps = max(1, round(args.seconds * loop.cfg.outer_hz))
        push = 10.0 if args.push_n is None else args.push_n
        if bank is not None and push > 0:
            t0 = bank.sim_time_s
            bank.push([0.0, 0.0, -push], t0 + args.seconds / 3, t0 + 2 * args.seconds / 3)
            metrics["push_n"] = push
        bar = progress_bar(steps, "hold")
        stack.callback(bar.close)
        try:
            for _ in range(steps):
                obs = loop.step_outer(target)
                row = [obs.t, *obs.wrench, float(np.linalg.norm(obs.wrench[:3]))]
                if bank is not None:
                    row += list(bank.true_wrench()[:3])
                rows.append(row)
                bar.set_postfix_str(track_hold(holds, obs), refresh=False)
                bar.update()
        finally:
            metrics.update(_figures(loop, robot, rows, holds, bank is not None, time.perf_counter() - t_wall))
            _write(out, rows, bank is not None, metrics)
    return metrics


def track_hold(holds: list[tuple[float, str]], obs: Any) -> str:
    """Append ``obs``'s hold to ``holds`` (t s, reason) where one begins or changes; the progress line's text."""
    if obs.holding and (not holds or holds[-1][1] != obs.holding):
        holds.append((obs.t, obs.holding))
    force = float(np.linalg.norm(obs.wrench[:3]))
    return f"|F| {force:5.1f} N" + (f", holding: {obs.holding}" if obs.holding else "")


def loop_figures(loop: Any, robot: Any, holds: list[tuple[float, str]], wall_s: float) -> dict[str, Any]:
    """A wall-clock run's loop figures: host ticks, their period error and overruns, the lost replies per joint,
    the feed-forward clamps, the holds and the safety layer's counts."""
    jitter = loop.jitter()
    return {
        "wall_s": wall_s, "host_ticks": loop.tick,
        "period_error_us_median": jitter.period_error_us_median, "period_error_us_p99": jitter.period_error_us_p99,
        "period_error_us_max": jitter.period_error_us_max,
        "overruns": jitter.overruns, "lost_replies": robot.lost_replies.tolist(),
        "tau_ff_clamps": robot.tau_ff_clamps, "holds": [{"t_s": t, "reason": r} for t, r in holds],
        "safety_counts": dict(loop.safety.counts),
    }


def _figures(loop: Any, robot: Any, rows: list[list[float]], holds: list[tuple[float, str]], sim: bool,
             wall_s: float) -> dict[str, Any]:
    figures = {"seconds_held": rows[-1][0] if rows else 0.0, **loop_figures(loop, robot, holds, wall_s)}
    if rows:
        trace = np.array(rows)
        figures["force_norm_n_median"] = float(np.median(trace[:, 7]))
        figures["force_norm_n_max"] = float(trace[:, 7].max())
        if sim:
            err = trace[:, 1:4] - trace[:, 8:11]
            pushed = np.linalg.norm(trace[:, 8:11], axis=1) > 0
            for name, mask in (("pushed", pushed), ("free", ~pushed)):
                if mask.any():
                    figures[f"force_error_n_median_{name}"] = float(np.median(np.linalg.norm(err[mask], axis=1)))
    return figures


def write_trace(path: Path, header: list[str], rows: list[list[float]]) -> None:
    """A run's trace as CSV: the header, then one row per tick at 6 significant digits."""
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows([[f"{x:.6g}" for x in row] for row in rows])


def _write(out: Path, rows: list[list[float]], sim: bool, metrics: dict[str, Any]) -> None:
    write_trace(out / "trace.csv", [*FIELDS, *(TRUE_FIELDS if sim else ())], rows)
    write_metrics(out, metrics)
    if rows:
        _plot(out / "wrench.png", np.array(rows), sim, metrics)
        _rerun(out / "hold.rrd", np.array(rows), sim, metrics)


def _rerun(path: Path, trace: np.ndarray, sim: bool, metrics: dict[str, Any]) -> None:
    """The trace as a rerun recording (no viewer spawned): the estimate, the truth in sim, the holds as text."""
    import rerun as rr

    rec = rr.RecordingStream("filic_hardware_hold")
    rec.save(path)
    indexes = [rr.TimeColumn("time", duration=trace[:, 0])]
    columns = [(f"estimate/{name}", k + 1) for k, name in enumerate(FIELDS[1:])]
    columns += [(f"truth/{name.removeprefix('true_')}", 8 + k) for k, name in enumerate(TRUE_FIELDS)] if sim else []
    for entity, k in columns:
        rec.send_columns(entity, indexes=indexes, columns=rr.Scalars.columns(scalars=trace[:, k]))
    for hold in metrics.get("holds", []):
        rec.set_time("time", duration=float(hold["t_s"]))
        rec.log("holds", rr.TextLog(f"holding: {hold['reason']}"))
    rec.flush()
    rec.disconnect()


def _plot(path: Path, trace: np.ndarray, sim: bool, metrics: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 3.6))
    for k, (axis, colour) in enumerate(zip("xyz", ("tab:red", "tab:green", "tab:blue"), strict=True)):
        ax.plot(trace[:, 0], trace[:, 1 + k], color=colour, lw=1.2, label=f"estimated f_{axis}")
        if sim:
            ax.plot(trace[:, 0], trace[:, 8 + k], color=colour, lw=1.0, ls="--", label=f"true f_{axis}")
    for hold in metrics.get("holds", []):
        ax.axvline(hold["t_s"], color="black", lw=0.8, ls=":")
        ax.text(hold["t_s"], ax.get_ylim()[1], f" {hold['reason']}", fontsize=7, va="top")
    ax.axhline(metrics["force_limit_n"], color="grey", lw=0.8)
    ax.set_xlabel("time since the tare (s)")
    ax.set_ylabel("force, robot on environment (N, world)")
    ax.set_title(f"filic hardware hold ({'simulated arm over a virtual CAN bus' if sim else 'hardware'}; "
                 f"{metrics['estimator']})", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    _check(args)
    out = prepare_out(args.out)
    m = hold(args, out)
    stop = next((h for h in m["holds"] if h["reason"] == "force_limit"), None)
    words = f"; force stop at {stop['t_s']:.2f} s" if stop else ""
    truth = (f", error vs truth {m['force_error_n_median_pushed']:.2f} N pushed / {m['force_error_n_median_free']:.2f} "
             "N free (medians)" if "force_error_n_median_pushed" in m and "force_error_n_median_free" in m else "")
    summary(f"hardware hold: {m['seconds_held']:.1f} s held, |F| median {m.get('force_norm_n_median', 0):.2f} N, max "
            f"{m.get('force_norm_n_max', 0):.2f} N{truth}; {m['overruns']} overruns, lost replies "
            f"{sum(m['lost_replies'])}{words} -> {out}")
    return 0

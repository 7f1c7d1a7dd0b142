"""``filic hardware run``: a trained policy on an arm. Cameras and the 25 Hz policy in the main thread, the
250 Hz inner loop in its own (``filic.control.loop_thread``), the motors over CAN.

What happens, in order:
1. the policy loads and its inputs are checked against the cameras given (``--camera NAME=SOURCE``, one per
   camera the policy reads; ``filic.hardware.cameras``);
2. the motors are enabled, the arm holds its pose with gravity feed-forward, the estimator tares (touch nothing),
   with the inner loop the policy's demonstrations ran (estimator, load tare and feed-forward, decoupling; their
   friction feed-forward needs the arm's ``--calibration``, ``filic hardware calibrate``);
3. the arm moves to the task's start pose (``--start-tcp``, default the policy's training start, with the tool
   turned as in the demonstrations: the home pose's orientation) at ``--start-speed-mm-s`` and 0.3 rad/s;
4. each 40 ms: the newest frames and observation in, one policy tick, its target to the loop. A tick whose
   frames are stale submits nothing (the loop's watchdog holds the arm once commands are late); a tick that
   overruns 40 ms is counted, and the next starts at once rather than catching up;
5. at ``--seconds``, on Ctrl-C or on any error the ticks stop and the motors are disabled. Out of motor mode an
   arm without brakes falls: hold it, or end near its rest.

The safety layer is the loop's (torque and joint limits, target rate limits, the watchdog, the stop above
``--force-limit-n`` of estimated force, which holds the measured pose to the end of the run).

``--sim`` runs the same path on the simulated peg-in-hole: the plant (with the task's hole, block and payload
drawn from ``--seed``) behind MIT motors on a python-can virtual bus, the cameras rendered from a copy of its
state on the ticks that run a forward pass (and every 15th) unless ``--camera`` gives sources, the run ended at the
insertion. On hardware, nothing judges
success: the run ends at ``--seconds``.

Writes ``OUT/trace.csv`` (per policy tick: the EE position, the target, the estimated force, the hold, the time the
policy took; in sim the true force), ``OUT/run.png``, ``OUT/frames.png`` (the cameras every 15 ticks) and
``OUT/metrics.json`` (policy timing, loop timing, lost replies, holds, and in sim the outcome).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np

from filic.errors import FilicError
from filic.estimation.calibration import EstimatorCalibration
from filic.eval.rollout import (
    DEFAULT_ACTION_STEPS,
    EXECUTION_MODES,
    STRIP_EVERY,
    check_device,
    env_config_of,
    resolve_action_steps,
    save_strip,
)
from filic.hardware.bringup import (
    add_arm_arguments,
    check_arm_arguments,
    check_seconds,
    loop_figures,
    open_arm,
    track_hold,
    write_trace,
)
from filic.hardware.cameras import add_camera_arguments, parse_camera
from filic.hardware.sim_scene import SimScene
from filic.outputs import prepare_out, progress_bar, summary, write_metrics
from filic.settings import parse_size

FIELDS = ("t_s", "x_m", "y_m", "z_m", "target_x_m", "target_y_m", "target_z_m", "fx_n", "fy_n", "fz_n",
          "holding", "policy_ms", "frames_stale")
TRUE_FIELDS = ("true_fx_n", "true_fy_n", "true_fz_n")
START_RATE_RAD_S = 0.3  # how fast the move to the start pose turns the tool (rad/s)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="filic hardware run", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, help="the policy: a run folder or a checkpoint step folder")
    parser.add_argument("--out", required=True, help="output folder")
    add_arm_arguments(parser)
    add_camera_arguments(parser, "a camera the policy reads: its name (eye_arm, eye_side) and a V4L2 device "
                         "(/dev/video0) or a video file; once per camera (with --sim: instead of rendering)",
                         "the tick submits nothing")
    parser.add_argument("--seconds", type=float, default=None,
                        help="how long the policy runs (s of wall time; default the task's 12 s episode)")
    parser.add_argument("--calibration", default=None, metavar="FILE",
                        help="the arm's estimator calibration (filic hardware calibrate's calibration.json): with it "
                             "the inner loop is the demonstrations' in full, friction feed-forward and stiction band "
                             "included; without it both are off on hardware (--sim: the plant's own calibration)")
    parser.add_argument("--start-tcp", default=None, metavar="X,Y,Z",
                        help="the pose (m, base frame) to move to before the policy starts (default the task's)")
    parser.add_argument("--start-speed-mm-s", type=float, default=30.0,
                        help="how fast to move there (mm/s, default 30)")
    parser.add_argument("--execution", default="chunk", choices=EXECUTION_MODES,
                        help="chunk (default, as filic eval): each forward pass's first --action-steps targets are "
                             "executed open loop; ensemble: ACT's temporal ensembling, a forward pass every tick")
    parser.add_argument("--action-steps", type=int, default=None, metavar="N",
                        help=f"chunk execution: targets executed per forward pass (default {DEFAULT_ACTION_STEPS})")
    parser.add_argument("--backend", default="auto", help="inference backend: torch, onnx or auto (default)")
    parser.add_argument("--device", default="auto",
                        help="where the policy runs: auto (default: cuda where torch sees a GPU), cpu or cuda")
    parser.add_argument("--threads", type=int, default=None,
                        help="inference threads (default: the CPU's cores less one, which the inner loop keeps)")
    parser.add_argument("--seed", type=int, default=0, help="--sim only: the episode's draws (hole, block, payload)")
    return parser


def parse_tcp(text: str) -> np.ndarray:
    try:
        tcp = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise FilicError(f"--start-tcp is X,Y,Z in m, got {text!r}") from None
    if tcp.shape != (3,) or not np.all(np.isfinite(tcp)):
        raise FilicError(f"--start-tcp is three finite numbers X,Y,Z in m, got {text!r}")
    return tcp


def _check(args: argparse.Namespace) -> None:
    if args.seconds is None:
        args.seconds = 12.0
    check_seconds(args.seconds)
    check_arm_arguments(args)
    if not args.sim and args.seed != 0:
        raise FilicError("--seed is for the simulated arm: add --sim")
    if not args.sim and not args.camera:
        raise FilicError("a policy on hardware needs its cameras: --camera eye_arm=/dev/videoN --camera "
                         "eye_side=/dev/videoM")
    if not (np.isfinite(args.max_frame_age_ms) and args.max_frame_age_ms > 0):
        raise FilicError(f"--max-frame-age-ms must be positive, got {args.max_frame_age_ms:g}")
    if not (np.isfinite(args.start_speed_mm_s) and 0 < args.start_speed_mm_s <= 200):
        raise FilicError(f"--start-speed-mm-s must be in (0, 200], got {args.start_speed_mm_s:g}")
    if not (np.isfinite(args.camera_fps) and 0 < args.camera_fps <= 240):
        raise FilicError(f"--camera-fps must be in (0, 240], got {args.camera_fps:g}")
    if args.threads is not None and not 1 <= args.threads <= 256:
        raise FilicError(f"--threads must be 1..256, got {args.threads}")
    for spec in args.camera:
        parse_camera(spec)
    args.device = check_device(args.device)
    args.camera_size = parse_size(args.camera_size, "--camera-size", layout="WxH")
    args.start_tcp = None if args.start_tcp is None else parse_tcp(args.start_tcp)


def run(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """Run the policy on the arm (see the module's docstring); returns the metrics (also written, with the trace)."""
    from filic.control.loop_thread import LoopThread
    from filic.control.runtime import ControlLoop
    from filic.control.safety import SafetyConfig
    from filic.hardware.cameras import CameraSet, StaleFrame
    from filic.policy.inference import FilicPolicy
    from filic.robots.config import RobotConfig
    from filic.sim.env import loop_observation, start_joints
    from filic.sim.tasks.peg_in_hole import PegInHoleConfig

    device = args.device
    threads = args.threads if args.threads is not None else max(1, (os.cpu_count() or 2) - 1)
    ensemble = args.execution == "ensemble"
    policy = FilicPolicy.load(args.checkpoint, backend=args.backend, num_threads=threads, device=device,
                              ensemble=ensemble, action_steps=resolve_action_steps(ensemble, args.action_steps))
    config = RobotConfig.load(args.robot)
    calibration = (None if args.calibration is None
                   else EstimatorCalibration.from_json(args.calibration, config.n_joints))
    names = [k.removeprefix("observation.images.") for k in policy.config.camera_keys]
    rows: list[list[float]] = []
    holds: list[tuple[float, str]] = []
    sources = dict(parse_camera(c) for c in args.camera)
    metrics: dict[str, Any] = {"checkpoint": str(args.checkpoint), "variant": policy.variant, "robot": config.name,
                               "sim": args.sim, "seconds_asked": args.seconds, "device": device, "threads": threads,
                               "execution": args.execution, "action_steps": policy.action_steps,
                               "force_limit_n": args.force_limit_n, "cameras": sources or "rendered",
                               "calibration": args.calibration}
    infer_ms: list[float] = []
    work_ms: list[float] = []  # each tick's whole work: observation, frames, policy, target
    strip: list[np.ndarray] = []  # the cameras every STRIP_EVERY ticks, one above the other
    counts = {"ticks": 0, "late_ticks": 0, "stale_ticks": 0, "rendered_ticks": 0}
    with ExitStack() as stack:
        cameras = None
        if args.camera:
            given = sorted(sources)
            if given != sorted(names):
                raise FilicError(f"the {policy.variant} policy reads the cameras {', '.join(names)}; --camera gave "
                                 f"{', '.join(given)}")
            cameras = stack.enter_context(CameraSet(args.camera, args.camera_size, args.camera_fps,
                                                    args.max_frame_age_ms / 1e3))
        scene = (SimScene(env_config_of(policy.config, args.profile, render=not args.camera), args.seed, stack)
                 if args.sim else None)
        robot = open_arm(config, args, stack, scene.bank if scene is not None else None)
        if scene is not None:
            base = scene.loop_config if calibration is None else dataclasses.replace(scene.loop_config,
                                                                                    calibration=calibration)
        else:
            base = _hardware_loop_config(policy, calibration)
            recorded = env_config_of(policy.config, render=False).friction_compensation
            if calibration is None and recorded > 0:
                print(f"filic: the demonstrations ran {recorded:g} x the friction feed-forward; without --calibration "
                      "(filic hardware calibrate) it is off here", file=sys.stderr, flush=True)
        cfg = dataclasses.replace(base, clock="wall", ground_truth=False,
                                  safety=SafetyConfig(force_limit_n=args.force_limit_n))
        metrics.update(friction_compensation=cfg.friction_compensation, estimator_stiction=cfg.estimator_stiction)
        thread = stack.enter_context(LoopThread(ControlLoop(config, robot, cfg)))
        period = 1.0 / policy.fps
        t_wall = time.perf_counter()
        steps = max(1, round(args.seconds * policy.fps))
        success_tick: int | None = None
        truth = np.zeros(6)
        try:
            start = args.start_tcp if args.start_tcp is not None else np.array(PegInHoleConfig().start_tcp_m)
            # the demonstrations' tool pose (the loop's IK is free until its thread starts)
            _, start_rot = thread.loop.ik.forward(start_joints(config, start))
            thread.start()
            metrics["start_move_s"] = move_to(thread, start, start_rot, args.start_speed_mm_s / 1e3, period)
            policy.reset(seed=args.seed)
            bar = progress_bar(steps, "policy")
            stack.callback(bar.close)
            deadline = t_policy = time.perf_counter()
            for k in range(steps):
                if time.perf_counter() - t_policy >= args.seconds:  # late ticks: the wall clock ends the run
                    break
                t_tick = time.perf_counter()
                obs = thread.observe()
                frames: dict[str, np.ndarray] = {}
                if scene is not None:  # rendered only where the policy reads them (and for the strip)
                    render = policy.needs_frames or k % STRIP_EVERY == 0
                    frames, inserted, truth = scene.observe(render)
                    counts["rendered_ticks"] += render and scene.env.cameras is not None
                    if inserted:
                        success_tick = k
                        break
                stale = False
                try:
                    if cameras is not None:
                        frames = cameras.frames()
                except StaleFrame:
                    stale = True
                    counts["stale_ticks"] += 1
                target, tick_ms = np.full(3, np.nan), math.nan
                if not stale:
                    t0 = time.perf_counter()
                    target = policy.act({**loop_observation(obs), **frames})[:3]
                    tick_ms = (time.perf_counter() - t0) * 1e3
                    infer_ms.append(tick_ms)
                    thread.submit(target)
                if k % STRIP_EVERY == 0 and frames:  # what the policy saw, for a person to look at
                    strip.append(np.concatenate([frames[key] for key in sorted(frames)], axis=0))
                counts["ticks"] += 1
                rows.append([obs.t, *obs.ee_pos, *target, *obs.wrench[:3], float(obs.holding is not None),
                             tick_ms, float(stale), *(truth[:3] if scene is not None else ())])
                bar.set_postfix_str(track_hold(holds, obs), refresh=False)
                bar.update()
                work_ms.append((time.perf_counter() - t_tick) * 1e3)
                deadline += period
                wait = deadline - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
                else:  # over the 40 ms: start the next tick now, do not catch up
                    counts["late_ticks"] += 1
                    deadline = time.perf_counter()
        finally:
            loop = thread.loop
            thread.close()
            metrics.update(_figures(loop, robot, rows, holds, infer_ms, work_ms, counts,
                                    time.perf_counter() - t_wall))
            if scene is not None:
                metrics.update(seed=args.seed, success=success_tick is not None,
                               time_s=None if success_tick is None else success_tick / policy.fps,
                               hole_xy_m=[float(x) for x in scene.hole_xy])
            _write(out, rows, scene is not None, metrics)
            if strip:
                save_strip(out / "frames.png", strip, f"filic hardware run: {', '.join(sorted(sources) or names)}, "
                           f"every {STRIP_EVERY} policy ticks")
    if thread.error is not None:
        raise FilicError(f"the control loop stopped: {thread.error}")
    return metrics


def _hardware_loop_config(policy: Any, calibration: Any = None) -> Any:
    """The inner loop of the policy's demonstrations, on hardware: the estimator, decoupling, load tare and feed-
    forward as recorded. The friction feed-forward and the stiction band need the arm's ``calibration``
    (``filic hardware calibrate``; the sim's came from the plant): without one both are off."""
    from filic.eval.rollout import env_config_of
    from filic.sim.env import loop_config_of

    recorded = env_config_of(policy.config, render=False)
    if calibration is None:
        recorded = dataclasses.replace(recorded, friction_compensation=0.0, estimator_stiction=False)
    return loop_config_of(recorded, calibration)


def move_to(thread: Any, goal: np.ndarray, goal_rot: np.ndarray, speed_m_s: float, period: float) -> float:
    """Ramp the target from the present TCP pose to ``goal`` (m, world) at ``speed_m_s`` and the held tool
    orientation to ``goal_rot`` (world from TCP) at START_RATE_RAD_S, then hold there 0.5 s; seconds taken."""
    from filic.control.ik import mat_to_quat, quat_to_mat, rotation_angle, slerp

    obs = thread.observe()
    here, q0, q1 = obs.ee_pos, obs.ee_quat, mat_to_quat(goal_rot)
    angle = rotation_angle(quat_to_mat(q0), goal_rot)
    n = max(1, math.ceil(float(np.linalg.norm(goal - here)) / (speed_m_s * period)),
            math.ceil(angle / (START_RATE_RAD_S * period)))
    t0 = deadline = time.perf_counter()
    for i in range(1, n + 1 + round(0.5 / period)):
        s = min(1.0, i / n)
        thread.hold_rotation(quat_to_mat(slerp(q0, q1, s)))
        thread.submit(here + (goal - here) * s)
        deadline += period
        time.sleep(max(0.0, deadline - time.perf_counter()))
    return time.perf_counter() - t0


def _figures(loop: Any, robot: Any, rows: list[list[float]], holds: list[tuple[float, str]], infer_ms: list[float],
             work_ms: list[float], counts: dict[str, int], wall_s: float) -> dict[str, Any]:
    figures: dict[str, Any] = {
        "policy_ticks": counts["ticks"], "late_policy_ticks": counts["late_ticks"],
        "stale_frame_ticks": counts["stale_ticks"], "rendered_ticks": counts["rendered_ticks"],
        "seconds_run": rows[-1][0] - rows[0][0] if rows else 0.0, **loop_figures(loop, robot, holds, wall_s),
    }
    if infer_ms:  # the policy's whole tick: a forward pass, or with chunk execution mostly a queued target
        figures["policy_tick_ms_median"] = float(np.median(infer_ms))
        figures["policy_tick_ms_p95"] = float(np.percentile(infer_ms, 95))
        figures["policy_tick_ms_max"] = float(np.max(infer_ms))
    if work_ms:
        figures["tick_work_ms_median"] = float(np.median(work_ms))
        figures["tick_work_ms_p95"] = float(np.percentile(work_ms, 95))
    if rows:
        force = np.linalg.norm(np.array(rows)[:, 7:10], axis=1)
        figures["force_norm_n_max"] = float(force.max())
    return figures


def _write(out: Path, rows: list[list[float]], sim: bool, metrics: dict[str, Any]) -> None:
    write_trace(out / "trace.csv", [*FIELDS, *(TRUE_FIELDS if sim else ())], rows)
    write_metrics(out, metrics)
    if rows:
        _plot(out / "run.png", np.array(rows), sim, metrics)


def _plot(path: Path, trace: np.ndarray, sim: bool, metrics: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.0, 5.0), sharex=True)
    t = trace[:, 0]
    for k, (axis, colour) in enumerate(zip("xyz", ("tab:red", "tab:green", "tab:blue"), strict=True)):
        top.plot(t, 1e3 * (trace[:, 1 + k] - trace[0, 1 + k]), color=colour, lw=1.2, label=f"EE {axis}")
        top.plot(t, 1e3 * (trace[:, 4 + k] - trace[0, 1 + k]), color=colour, lw=0.8, ls=":", label=f"target {axis}")
        bottom.plot(t, trace[:, 7 + k], color=colour, lw=1.2, label=f"estimated f_{axis}")
        if sim:
            bottom.plot(t, trace[:, 13 + k], color=colour, lw=0.8, ls="--", label=f"true f_{axis}")
    for hold in metrics.get("holds", []):
        for ax in (top, bottom):
            ax.axvline(hold["t_s"], color="black", lw=0.8, ls=":")
        bottom.text(hold["t_s"], bottom.get_ylim()[1], f" {hold['reason']}", fontsize=7, va="top")
    top.set_ylabel("from the first tick (mm, world)")
    bottom.set_ylabel("force, robot on environment (N)")
    bottom.set_xlabel("time since the tare (s)")
    outcome = ("" if "success" not in metrics else
               f"; inserted at {metrics['time_s']:.2f} s" if metrics["success"] else "; not inserted")
    top.set_title(f"filic hardware run ({'simulated arm over a virtual CAN bus' if sim else 'hardware'}; "
                  f"{metrics['variant']}{outcome})", fontsize=9)
    for ax in (top, bottom):
        ax.legend(fontsize=6, ncol=3)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    _check(args)
    out = prepare_out(args.out)
    m = run(args, out)
    outcome = ("" if not args.sim else
               f"; inserted at {m['time_s']:.2f} s" if m["success"] else "; not inserted")
    summary(f"hardware run: {m['policy_ticks']} policy ticks ({m.get('policy_tick_ms_p95', 0):.1f} ms p95, "
            f"{m.get('policy_tick_ms_max', 0):.1f} ms max), {m['late_policy_ticks']} late, "
            f"{m['stale_frame_ticks']} with stale frames; host loop period error p99 "
            f"{m['period_error_us_p99'] / 1e3:.1f} ms, lost replies {sum(m['lost_replies'])}{outcome} -> {out}")
    return 0

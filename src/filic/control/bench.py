"""``filic bench control``: tracking, contact force, host tick and real-time factor of the inner loop.

1. Free-space tracking: a 10 cm straight line at 5 cm/s (0.1 s speed ramps) through the home pose, TCP
   (true, from the plant) against the path at every host tick; RMS and max (mm). Run with the loop's default
   gains (``tuned``, see ``filic.control.tuning``) and, for reference, with the robot file's driver gains.
2. Contact: the tool (TCP at the peg tip) is lowered onto the desk (z = 0) and commanded 1 cm into it.
   The steady true contact force is compared with what the joint springs predict: K_x = (J K^-1 J^T)^-1 at
   the contact pose, times the 6-D displacement from the contact pose to the set-point pose (``predicted``),
   and K_x,zz x 1 cm (``predicted_apriori``); with ``--decouple-compliance`` K_x is the decoupled stiffness
   matrix's (``filic.control.impedance.decoupled_stiffness``). ``sideways``: how far the steady tip rests from
   the commanded x, y (mm): the joint springs' cross-axis compliance, less the desk's friction. Overshoot =
   peak |f_z| over the press minus the steady |f_z|; chatter = the standard deviation of f_z over the steady
   window. The first touch is reported apart: the impact peak (first 50 ms) and the bounces (contact lost and
   regained) until the flat peg face, touching at a fraction of a degree of tilt, settles on the desk.
3. Host tick: the 250 Hz host work alone (read, screen, estimate, feed-forward, interpolate, limit, send),
   median and p99 (us). Outer planning (IK at 25 Hz) is timed separately.
4. Real-time factor: simulated / wall time of the closed loop (plant physics, IK, host work, observations;
   no rendering, no policy) over a scripted back-and-forth path; also simulated / CPU time of the process,
   which other load on a shared machine disturbs less.
5. Wall clock: one second paced by sleep-until scheduling (the hardware mode): host-tick period error.
6. Friction deadband: from rest at home, for 1 s every outer tick commands the present TCP (as the twin
   sees it) plus a small lead straight down; how far the true TCP sinks per tick, for leads of 0.1-1 mm. Joint
   Coulomb friction holds the arm against small leads (the breakaway lead is the smallest lead that the TCP
   follows by a quarter of it or more per tick);
   ``--friction-compensation`` shrinks it (``filic.control.friction_compensation``).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from filic.control.impedance import cartesian_stiffness, decoupled_stiffness
from filic.control.runtime import ControlLoop, LoopConfig
from filic.control.targets import ScriptedTrajectory, line_path
from filic.control.tuning import resolve_gains
from filic.outputs import prepare_out, progress, summary, write_metrics
from filic.robots.config import RobotConfig
from filic.sim.plant import Plant


@dataclass
class Trace:
    """Samples at the host rate: time (s) and columns."""

    t: list[float]
    values: list[np.ndarray]

    def array(self) -> np.ndarray:
        return np.asarray(self.values)


def _settle_to(loop: ControlLoop, start: np.ndarray, end: np.ndarray, speed: float) -> None:
    path = line_path(start, end, speed)
    duration = float(np.linalg.norm(end - start)) / speed + 0.5
    loop.run(ScriptedTrajectory(path, lookahead_s=loop.outer_period), duration)


def tracking(robot: RobotConfig, profile: str, config: LoopConfig, seed: int = 0,
             axis: int = 1, length_m: float = 0.10, speed_m_s: float = 0.05) -> dict[str, Any]:
    """Free-space line tracking; returns figures (mm) and the traces."""
    plant = Plant(robot, profile=profile, seed=seed)
    loop = ControlLoop(robot, plant, config)
    obs = loop.start()
    home = obs.ee_pos.copy()
    half = np.zeros(3)
    half[axis] = length_m / 2
    start, end = home - half, home + half
    _settle_to(loop, home, start, speed_m_s)
    path = line_path(start, end, speed_m_s)
    src = ScriptedTrajectory(path, lookahead_s=loop.outer_period)
    t0 = loop.t
    duration = length_m / speed_m_s + 0.4
    times, ref, act = [], [], []
    obs = loop.observation()
    for _ in range(round(duration * loop.cfg.outer_hz)):
        loop.submit_target(src.next_target(obs))
        for _ in range(loop.ticks_per_outer):
            loop.host_tick()
            times.append(loop.t - t0)
            ref.append(path(loop.t - t0))
            act.append(plant.tcp_pose()[0])
        obs = loop.observation()
    err = np.linalg.norm(np.asarray(act) - np.asarray(ref), axis=1)
    return {
        "rms_mm": float(np.sqrt(np.mean(err**2)) * 1e3),
        "max_mm": float(err.max() * 1e3),
        "final_mm": float(err[-1] * 1e3),
        "t": np.asarray(times), "ref": np.asarray(ref), "act": np.asarray(act), "err_mm": err * 1e3,
        "host_ns": list(loop.host_ns), "outer_ns": list(loop.outer_ns),
        "events": [e.name for e in loop.safety.events],
    }


def _pose_delta(loop: ControlLoop, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
    """6-D displacement (m, rad; world) of the TCP from the pose at q_from to the pose at q_to."""
    p_a, r_a = loop.ik.forward(q_from)
    p_b, r_b = loop.ik.forward(q_to)
    rel = r_a.T @ r_b
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rel.reshape(9))
    rotvec = np.zeros(3)
    mujoco.mju_quat2Vel(rotvec, quat, 1.0)
    return np.concatenate([p_b - p_a, r_a @ rotvec])


def contact(robot: RobotConfig, profile: str, config: LoopConfig, seed: int = 0, depth_m: float = 0.01,
            hold_s: float = 1.5) -> dict[str, Any]:
    """Press the tool ``depth_m`` into the desk; steady force vs the joint-stiffness prediction."""
    scene = robot.mjcf.parent / "scene.xml"
    plant = Plant(robot, profile=profile, scene=scene, seed=seed)
    loop = ControlLoop(robot, plant, config)
    obs = loop.start()
    home = obs.ee_pos.copy()
    above = np.array([home[0], home[1], 0.005])
    press = np.array([home[0], home[1], -depth_m])
    _settle_to(loop, home, above, 0.05)
    path = line_path(above, press, 0.01)
    src = ScriptedTrajectory(path, lookahead_s=loop.outer_period)
    t0 = loop.t
    times, fz_true, fz_est = [], [], []
    obs = loop.observation()
    total = (0.005 + depth_m) / 0.01 + hold_s
    for _ in range(round(total * loop.cfg.outer_hz)):
        loop.submit_target(src.next_target(obs))
        for _ in range(loop.ticks_per_outer):
            loop.host_tick()
            times.append(loop.t - t0)
            fz_true.append(plant.true_wrench()[2])
            fz_est.append(loop.wrench[2])
        obs = loop.observation()
    t = np.asarray(times)
    f_true = np.asarray(fz_true)
    f_est = np.asarray(fz_est)
    steady = t >= t[-1] - 0.5
    force = float(-f_true[steady].mean())  # N, pressing down reads f_z < 0
    # joint-stiffness prediction at the steady contact pose
    q = plant.q_true
    loop.twin.sync(q, np.zeros(loop.n))
    jac = loop.twin.jacobian()
    joint = decoupled_stiffness(jac, loop.gains.kp) if config.compliance_decoupling else loop.gains.kp
    k_x = cartesian_stiffness(jac, joint)
    tip, _ = plant.tcp_pose()
    delta = _pose_delta(loop, q, loop.q_set)
    predicted = float(-(k_x @ delta)[2])
    apriori = float(k_x[2, 2] * depth_m)
    touching = f_true < -0.05
    first = int(np.argmax(touching)) if touching.any() else 0
    press_part = f_true[first:]
    lost = np.flatnonzero(touching[first:-1] & ~touching[first + 1:])  # contact -> no contact after first touch
    bounce_s = float(t[first + lost[-1] + 1] - t[first]) if lost.size else 0.0
    return {
        "force_n": force,
        "force_std_n": float(f_true[steady].std()),
        "overshoot_n": float(max(0.0, -press_part.min() - force)),
        "impact_peak_n": float(-press_part[: round(0.05 / loop.host_period)].min()),
        "bounces": int(lost.size),
        "bounce_s": bounce_s,
        "predicted_n": predicted,
        "predicted_apriori_n": apriori,
        "estimated_n": float(-f_est[steady].mean()),
        "sideways_mm": float(1000 * np.linalg.norm(tip[:2] - press[:2])),
        "stiffness_zz_n_per_m": float(k_x[2, 2]),
        "error_vs_predicted": float(abs(force - predicted) / abs(predicted)) if predicted else float("nan"),
        "t": t, "fz_true": f_true, "fz_est": f_est,
        "host_ns": list(loop.host_ns),
        "events": [e.name for e in loop.safety.events],
    }


DEADBAND_LEADS_MM = (0.1, 0.2, 0.3, 0.5, 0.7, 1.0)


def deadband(robot: RobotConfig, profile: str, config: LoopConfig, seed: int = 0,
             leads_mm: tuple[float, ...] = DEADBAND_LEADS_MM, seconds: float = 1.0) -> dict[str, Any]:
    """Sink per outer tick (mm, true TCP) of a target re-led ``lead`` mm below the TCP, from rest, per lead."""
    sink = []
    for lead in leads_mm:
        plant = Plant(robot, profile=profile, seed=seed)
        loop = ControlLoop(robot, plant, config)
        home = loop.start().ee_pos.copy()
        for _ in range(round(0.5 * loop.cfg.outer_hz)):  # settle
            obs = loop.step_outer(home)
        start = plant.tcp_pose()[0][2]
        ticks = round(seconds * loop.cfg.outer_hz)
        for _ in range(ticks):
            obs = loop.step_outer(obs.ee_pos - np.array([0.0, 0.0, lead / 1000]))
        sink.append(float((start - plant.tcp_pose()[0][2]) * 1000 / ticks))
    moving = [lead for lead, v in zip(leads_mm, sink, strict=True) if v >= 0.25 * lead]
    return {"leads_mm": list(leads_mm), "sink_mm_per_tick": sink,
            "breakaway_lead_mm": min(moving) if moving else None}


def realtime_factor(robot: RobotConfig, profile: str, config: LoopConfig, seconds: float = 8.0,
                    seed: int = 0) -> dict[str, Any]:
    """Closed-loop simulated/wall time over a back-and-forth path; and the host tick timing of that run."""
    plant = Plant(robot, profile=profile, seed=seed)
    loop = ControlLoop(robot, plant, config)
    obs = loop.start()
    home = obs.ee_pos.copy()
    amp = np.array([0.05, 0.08, 0.04])

    def path(t: float) -> np.ndarray:
        w = 2 * np.pi / 4.0
        return home + amp * np.array([np.sin(w * t), np.sin(0.5 * w * t), 0.5 * (1 - np.cos(w * t))])

    src = ScriptedTrajectory(path, lookahead_s=loop.outer_period)
    loop.host_ns.clear()
    loop.outer_ns.clear()
    wall = time.perf_counter()
    cpu = time.process_time()
    loop.run(src, seconds)
    cpu = time.process_time() - cpu
    wall = time.perf_counter() - wall
    host = np.asarray(loop.host_ns, dtype=float) / 1e3
    outer = np.asarray(loop.outer_ns, dtype=float) / 1e3
    return {
        "realtime_factor": seconds / wall,
        "realtime_factor_cpu": seconds / cpu,  # simulated / process CPU time: less sensitive to other load
        "wall_s": wall,
        "sim_s": seconds,
        "host_tick_us_median": float(np.median(host)),
        "host_tick_us_p99": float(np.percentile(host, 99)),
        "outer_tick_us_median": float(np.median(outer)),
        "ticks": int(loop.tick),
        "physics_steps": int(loop.physics_steps),
    }


def wall_clock(robot: RobotConfig, profile: str, config: LoopConfig, seconds: float = 1.0,
               seed: int = 0) -> dict[str, Any]:
    """The loop paced by the wall clock (sleep-until, as on hardware) with the plant: tick jitter (us)."""
    from dataclasses import replace

    plant = Plant(robot, profile=profile, seed=seed)
    loop = ControlLoop(robot, plant, replace(config, clock="wall"))
    home = loop.start().ee_pos
    path = line_path(home, home + np.array([0.0, 0.03, 0.0]), 0.05)
    loop.run(ScriptedTrajectory(path, lookahead_s=loop.outer_period), seconds)
    j = loop.jitter()
    return {"period_error_us_median": j.period_error_us_median, "period_error_us_p99": j.period_error_us_p99,
            "period_error_us_max": j.period_error_us_max, "overruns": j.overruns, "ticks": j.ticks}


def _plot(out: Path, track: dict[str, Any], press: dict[str, Any]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    ax = axes[0]
    ax.plot(track["t"], track["ref"][:, 1] * 1e3, "k--", label="path y")
    ax.plot(track["t"], track["act"][:, 1] * 1e3, label="TCP y (true)")
    ax.set(xlabel="time (s)", ylabel="y (mm)", title="free-space tracking, 5 cm/s")
    ax.legend()
    ax = axes[1]
    ax.plot(track["t"], track["err_mm"])
    ax.set(xlabel="time (s)", ylabel="|TCP - path| (mm)", title=f"tracking error, RMS {track['rms_mm']:.2f} mm")
    ax = axes[2]
    ax.plot(press["t"], -press["fz_true"], label="true (plant)")
    ax.plot(press["t"], -press["fz_est"], alpha=0.7, label="estimated (inverse dynamics)")
    ax.axhline(press["predicted_n"], color="k", ls="--", label="K_x prediction")
    ax.set(xlabel="time (s)", ylabel="downward force (N)", title="1 cm into the desk")
    ax.legend()
    fig.tight_layout()
    path = out / "control_bench.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="filic bench control", description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--robot", default="airbot_play", help="robot config name or .toml path")
    parser.add_argument("--profile", default="default", help="plant mismatch profile")
    parser.add_argument("--gains", default="tuned", choices=("tuned", "robot"), help="gain set of the loop")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seconds", type=float, default=8.0, help="simulated seconds of the real-time-factor run")
    parser.add_argument("--friction-compensation", type=float, default=0.0, metavar="C",
                        help="Coulomb-friction feed-forward, fraction 0..1 of the level a calibration on the plant "
                        "identifies (filic.control.friction_compensation); 0: the paper's law")
    parser.add_argument("--decouple-compliance", action="store_true",
                        help="the joint stiffness matrix with no cross terms between the TCP's forces "
                        "(filic.control.impedance.decoupled_stiffness); default: the paper's diagonal springs")
    args = parser.parse_args(argv)
    robot = RobotConfig.load(args.robot)
    calibration = None
    if args.friction_compensation:
        from filic.estimation.calibration import calibrate_plant

        calibration = calibrate_plant(robot, args.profile, seed=args.seed)
    config = LoopConfig(gains=args.gains, calibration=calibration,
                        friction_compensation=args.friction_compensation,
                        compliance_decoupling=args.decouple_compliance).validate()
    out = prepare_out(args.out)
    steps = ["tracking", "tracking (robot gains)", "contact", "real-time factor", "wall clock", "deadband"]
    results: dict[str, dict[str, Any]] = {}
    for step in progress(steps, desc="bench control"):
        if step == "tracking":
            results[step] = tracking(robot, args.profile, config, args.seed)
        elif step == "tracking (robot gains)":
            results[step] = tracking(robot, args.profile, LoopConfig(gains="robot"), args.seed)
        elif step == "contact":
            results[step] = contact(robot, args.profile, config, args.seed)
        elif step == "real-time factor":
            results[step] = realtime_factor(robot, args.profile, config, args.seconds, args.seed)
        elif step == "wall clock":
            results[step] = wall_clock(robot, args.profile, config, 1.0, args.seed)
        else:
            results[step] = deadband(robot, args.profile, config, args.seed)
    track, track_robot, press, rtf, wall, dead = (results[s] for s in steps)
    gains, vff = resolve_gains(robot, config.gains)
    metrics = {
        "host_tick_us_median": rtf["host_tick_us_median"],
        "host_tick_us_p99": rtf["host_tick_us_p99"],
        "outer_tick_us_median": rtf["outer_tick_us_median"],
        "realtime_factor": rtf["realtime_factor"],
        "realtime_factor_cpu": rtf["realtime_factor_cpu"],
        "wall_clock_period_error_us_median": wall["period_error_us_median"],
        "wall_clock_period_error_us_p99": wall["period_error_us_p99"],
        "wall_clock_period_error_us_max": wall["period_error_us_max"],
        "wall_clock_overruns": wall["overruns"],
        "tracking_rms_mm": track["rms_mm"],
        "tracking_max_mm": track["max_mm"],
        "tracking_rms_mm_robot_gains": track_robot["rms_mm"],
        "tracking_max_mm_robot_gains": track_robot["max_mm"],
        "contact_force_n": press["force_n"],
        "contact_force_predicted_n": press["predicted_n"],
        "contact_force_predicted_apriori_n": press["predicted_apriori_n"],
        "contact_force_error_vs_predicted": press["error_vs_predicted"],
        "contact_force_std_n": press["force_std_n"],
        "contact_force_overshoot_n": press["overshoot_n"],
        "contact_impact_peak_n": press["impact_peak_n"],
        "contact_bounces": press["bounces"],
        "contact_bounce_s": press["bounce_s"],
        "contact_force_estimated_n": press["estimated_n"],
        "contact_sideways_mm": press["sideways_mm"],
        "contact_stiffness_zz_n_per_m": press["stiffness_zz_n_per_m"],
        "deadband_leads_mm": dead["leads_mm"],
        "deadband_sink_mm_per_tick": dead["sink_mm_per_tick"],
        "deadband_breakaway_lead_mm": dead["breakaway_lead_mm"],
        "robot": robot.name,
        "profile": args.profile,
        "gains": args.gains,
        "friction_compensation": args.friction_compensation,
        "compliance_decoupling": args.decouple_compliance,
        "kp_nm_per_rad": gains.kp,
        "kd_nm_s_per_rad": gains.kd,
        "velocity_feedforward": vff,
        "rates_hz": {"outer": config.outer_hz, "host": config.host_hz, "motor": config.motor_hz},
        "trajectory": "10 cm line along world y through the home pose at 5 cm/s",
        "safety_events": {"tracking": track["events"], "contact": press["events"]},
        "seed": args.seed,
    }
    write_metrics(out, metrics)
    _plot(out, track, press)
    lead = dead["breakaway_lead_mm"]
    breakaway = f"the arm follows from a {lead:g} mm lead" if lead is not None else "no lead up to 1 mm moves the arm"
    summary(
        f"bench control: tracking {track['rms_mm']:.2f} mm RMS ({track_robot['rms_mm']:.2f} at robot gains), "
        f"contact {press['force_n']:.2f} N vs {press['predicted_n']:.2f} N predicted "
        f"(overshoot {press['overshoot_n']:.2f} N, std {press['force_std_n']:.3f} N, "
        f"{press['sideways_mm']:.2f} mm sideways), "
        f"host tick {rtf['host_tick_us_median']:.0f} us, real-time x{rtf['realtime_factor']:.1f}, "
        f"friction deadband: {breakaway} -> {out}"
    )
    return 0

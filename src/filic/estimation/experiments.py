"""Estimator experiments against plant ground truth: ``filic estimator static-load`` and ``... dynamic``.

static-load (paper Fig. 4): real bodies of 0-2 kg bolted at the plant's TCP, at several poses; the arm is held
by a joint PD + twin gravity feed-forward; after settling, 30 estimates 0.2 s apart per pose and load. The error
is estimated f_z minus the true load m g (g = 9.81 m/s^2), world frame, robot-on-environment sign (+m g).
Every method is fed the same readings at 250 Hz; tared variants subtract a joint-space bias measured at the
same pose with no load (what a user does before hanging a load: zero the sensor).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

from filic.errors import FilicError
from filic.estimation.calibration import calibrate_torque_scale
from filic.estimation.estimators import METHODS, WrenchEstimator, make_estimator
from filic.estimation.hold import HOST_RATE_HZ, JointHold
from filic.estimation.twin import DigitalTwin
from filic.outputs import prepare_out, progress, summary, write_metrics
from filic.robots.config import RobotConfig
from filic.sim.plant import GRAVITY, Payload, Plant
from filic.sim.profiles import PROFILES

LOADS_KG = (0.0, 0.5, 1.0, 1.5, 2.0)


def static_poses(robot: RobotConfig, count: int, seed: int = 0) -> list[np.ndarray]:
    """``count`` joint poses around home: TCP at least 12 cm above the desk, away from singularities."""
    twin = DigitalTwin(robot)
    rng = np.random.default_rng(seed)
    lo, hi = twin.model.jnt_range[:, 0], twin.model.jnt_range[:, 1]
    poses = [robot.home_q_rad.copy()]
    while len(poses) < count:
        q = np.clip(robot.home_q_rad + rng.uniform(-0.45, 0.45, robot.n_joints), lo + 0.1, hi - 0.1)
        twin.sync(q, np.zeros(robot.n_joints))
        pos, rot = twin.tcp_pose()
        sigma = np.linalg.svd(twin.jacobian(), compute_uv=False)
        if pos[2] > 0.12 and sigma[-1] > 0.05 and rot[2, 2] < -0.5:
            poses.append(q)
    return poses


@dataclass
class _Run:
    """Estimates (samples, 6) of every estimator for one pose and load, plus the truth."""

    estimates: dict[str, np.ndarray]
    truth: np.ndarray


def _hold_and_sample(
    plant: Plant,
    q0: np.ndarray,
    estimators: dict[str, WrenchEstimator],
    settle_s: float,
    samples: int,
    period_s: float,
) -> _Run:
    twin = DigitalTwin(plant.robot)
    hold = JointHold(plant, twin, q0)
    for est in estimators.values():
        est.reset()
    settle_ticks = round(settle_s * HOST_RATE_HZ)
    period_ticks = round(period_s * HOST_RATE_HZ)
    out: dict[str, list[np.ndarray]] = {k: [] for k in estimators}
    truth = []
    for tick in range(settle_ticks + samples * period_ticks):
        hold.tick()
        state = plant.read()
        for name, est in estimators.items():
            est.command_step(hold.torque_step)
            w = est.update(state)
            if tick >= settle_ticks and (tick - settle_ticks) % period_ticks == period_ticks - 1:
                out[name].append(w.copy())
        if tick >= settle_ticks and (tick - settle_ticks) % period_ticks == period_ticks - 1:
            truth.append(plant.true_wrench())
    return _Run({k: np.array(v) for k, v in out.items()}, np.array(truth))


def run_static_load(
    robot: RobotConfig,
    profile: str,
    methods: list[str],
    n_poses: int = 5,
    samples: int = 30,
    period_s: float = 0.2,
    settle_s: float = 3.0,
    loads: tuple[float, ...] = LOADS_KG,
    seed: int = 0,
    calibration_poses: int = 4,
) -> dict:
    """The static-load protocol; returns per-method mean/std of the f_z error per load (N).

    Variants of every method: raw, ``+tare`` (joint bias at the pose, no load), ``+cal+tare`` (torque scale from a
    1 kg calibration at other poses than the test poses, then tare).
    """
    poses = static_poses(robot, n_poses, seed)
    cal_poses = static_poses(robot, calibration_poses + 1, seed + 1000)[1:]
    scale = calibrate_torque_scale(robot, profile, cal_poses, mass_kg=1.5, seed=seed + 5000)
    variants = {m: (m, False) for m in methods} | {f"{m}+cal": (m, True) for m in methods}
    names = [*methods, *(f"{m}+tare" for m in methods), *(f"{m}+cal+tare" for m in methods)]
    errors: dict[str, list[list[float]]] = {n: [[] for _ in loads] for n in names}
    truth_err: list[list[float]] = [[] for _ in loads]
    jobs = [(p, k) for p in range(len(poses)) for k in range(len(loads))]
    bias: dict[str, np.ndarray] = {}
    for p, k in progress(jobs, desc="static load", total=len(jobs)):
        mass = loads[k]
        plant = Plant(
            robot, profile=profile, payloads=[Payload(mass)] if mass > 0 else [], seed=seed + 17 * p + k
        )
        ests = {}
        for name, (method, calibrated) in variants.items():
            ests[name] = make_estimator(method, DigitalTwin(robot))
            if calibrated:
                ests[name].torque_scale = scale
        run = _hold_and_sample(plant, poses[p], ests, settle_s, samples, period_s)
        if k == 0:  # tare: the same pose with nothing on the tool
            bias = {name: run.estimates[name].mean(axis=0) for name in variants}
        true_fz = mass * GRAVITY
        for name in variants:
            est = run.estimates[name]
            if not name.endswith("+cal"):
                errors[name][k].extend(est[:, 2] - true_fz)
            errors[f"{name}+tare"][k].extend((est - bias[name])[:, 2] - true_fz)
        truth_err[k].extend(run.truth[:, 2] - true_fz)
    result = {
        name: {
            "mean_error_n": [float(np.mean(e)) for e in errs],
            "std_error_n": [float(np.std(e)) for e in errs],
            "max_abs_error_n": [float(np.max(np.abs(e))) for e in errs],
        }
        for name, errs in errors.items()
    }
    return {
        "methods": result,
        "truth_check_max_abs_n": float(max(np.max(np.abs(e)) for e in truth_err)),
        "poses_rad": [p.tolist() for p in poses],
        "calibrated_torque_scale": scale.tolist(),
    }


def _plot_static(out, loads, methods: dict, primary: str, profile: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    names = list(methods)
    width = 0.8 / len(names)
    for i, name in enumerate(names):
        x = np.arange(len(loads)) + (i - (len(names) - 1) / 2) * width
        ax.errorbar(
            x,
            methods[name]["mean_error_n"],
            yerr=methods[name]["std_error_n"],
            fmt="o",
            capsize=3,
            label=name,
            lw=2 if name == primary else 1,
        )
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(np.arange(len(loads)), [f"{m:g}" for m in loads])
    ax.set_xlabel("load (kg)")
    ax.set_ylabel("estimated $f_z$ - m g (N)")
    ax.set_title(f"Static-load error, profile '{profile}' (mean +- std)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "static_load.png", dpi=130)
    plt.close(fig)


def static_load_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="filic estimator static-load", description=__doc__)
    parser.add_argument("--out", required=True)
    parser.add_argument(
        "--method",
        default="inverse_dynamics+cal+tare",
        help="the method whose figures are the top-level metrics (all are reported)",
    )
    parser.add_argument("--profile", default="default", choices=sorted(PROFILES))
    parser.add_argument("--robot", default="airbot_play")
    parser.add_argument("--poses", type=int, default=5)
    parser.add_argument("--samples", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    base_methods = list(METHODS)
    valid = [*base_methods, *(f"{m}+tare" for m in base_methods), *(f"{m}+cal+tare" for m in base_methods)]
    if args.method not in valid:
        raise FilicError(f"unknown method {args.method!r} (known: {', '.join(valid)})")
    if args.poses < 1 or args.samples < 1:
        raise FilicError("--poses and --samples must be at least 1")
    out = prepare_out(args.out)
    robot = RobotConfig.load(args.robot)
    t0 = time.perf_counter()
    res = run_static_load(robot, args.profile, base_methods, args.poses, args.samples, seed=args.seed)
    primary = res["methods"][args.method]
    metrics = {
        "method": args.method,
        "profile": args.profile,
        "robot": robot.name,
        "loads_kg": list(LOADS_KG),
        "mean_error_n": primary["mean_error_n"],
        "std_error_n": primary["std_error_n"],
        "poses": args.poses,
        "samples_per_pose": args.samples,
        "sample_period_s": 0.2,
        "g_m_s2": GRAVITY,
        "methods": res["methods"],
        "truth_check_max_abs_n": res["truth_check_max_abs_n"],
        "calibrated_torque_scale": res["calibrated_torque_scale"],
        "poses_rad": res["poses_rad"],
        "seconds": time.perf_counter() - t0,
    }
    write_metrics(out, metrics)
    _plot_static(out, LOADS_KG, res["methods"], args.method, args.profile)
    worst = max(abs(e) for e in primary["mean_error_n"])
    summary(
        f"static-load [{args.profile}, {args.method}]: worst |mean error| {worst:.3f} N, "
        f"worst std {max(primary['std_error_n']):.3f} N over {args.poses} poses -> {out}/metrics.json"
    )
    return 0

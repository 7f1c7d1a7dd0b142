"""``filic estimator dynamic``: estimators against plant truth in motion and in contact with the desk.

A 16 s scripted run of the full inner loop (IK -> impedance at 2 kHz -> plant, on the desk scene):
settle (1 s), fast free motion (a 16 cm circle at 0.25 m/s, 4 s), move down over the desk, press the tool
(command 5 mm into it), hold, slide 8 cm while pressing and back (4 cm/s), lift off, hold still in the air (2 s).
Every estimator variant is fed the same 250 Hz readings; "+cal" variants use the plant calibration
(torque-constant scale from a known mass, friction identified from free motion, ``filic.estimation.calibration``),
"+stiction" ones also shrink residuals by the friction's static band, "+mean" ones read the torque's mean over
each host period (``period_mean``, the single-reading methods; both ``filic.estimation.estimators``); all
variants are tared at the start. ``force_rmse_free_rest_n`` is the error while the arm holds still in the air
after the lift (from 14.5 s): what joint friction, holding the springs, makes an estimator read with no contact.
Contact samples are those where the true force exceeds 1 N. The metrics give the error against the raw truth, against
the truth low-passed at 10 Hz (zero phase, ``force_rmse_contact_lowpass_n``: what 250 Hz joint torques can follow)
and during the static press alone (``force_rmse_press_n``). The desk contact's friction reference (``scene.xml``,
pair ``peg_desk``) keeps the sliding contact from hopping, a MuJoCo soft-cone artefact described there.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from filic.errors import FilicError
from filic.estimation.calibration import calibrate_plant
from filic.estimation.estimators import METHODS, SINGLE_READING_METHODS, WrenchEstimator, make_estimator
from filic.estimation.twin import DigitalTwin
from filic.outputs import prepare_out, progress, summary, write_metrics
from filic.robots.config import RobotConfig
from filic.sim.plant import Plant
from filic.sim.profiles import PROFILES

DURATION_S = 16.0
REST_FROM_S = 14.5  # still in the air after the lift
HOME = np.array([0.32, 0.0, 0.20])
PRESS_M = 0.005  # command depth below the desk surface (m)


def scripted_target(t: float) -> np.ndarray:
    """TCP target (m, world) of the dynamic run at time t (s)."""
    if t < 1.0:
        return HOME.copy()
    if t < 5.0:  # circle, radius 8 cm, period 2 s, eased in over the first half second
        s = t - 1.0
        ease = min(1.0, s / 0.5)
        phase = 2 * np.pi * (s / 2.0)
        return HOME + ease * 0.08 * np.array([np.cos(phase) - 1.0, np.sin(phase), 0.0])
    if t < 7.0:
        s = (t - 5.0) / 2.0
        return HOME + s * (np.array([0.32, 0.0, 0.03]) - HOME)
    if t < 8.0:
        return np.array([0.32, 0.0, 0.03 - 0.035 * (t - 7.0)])  # to 5 mm below the desk surface
    if t < 9.0:
        return np.array([0.32, 0.0, -PRESS_M])
    if t < 11.0:
        return np.array([0.32 + 0.04 * (t - 9.0), 0.0, -PRESS_M])
    if t < 13.0:
        return np.array([0.40 - 0.04 * (t - 11.0), 0.0, -PRESS_M])
    return np.array([0.32, 0.0, -PRESS_M + 0.06 * min(1.0, t - 13.0)])


LOWPASS_HZ = 10.0


def _lowpass(x: np.ndarray, cutoff_hz: float, rate_hz: float) -> np.ndarray:
    """Zero-phase first-order low-pass (forward-backward), per column."""
    from scipy.signal import butter, filtfilt

    b, a = butter(1, cutoff_hz / (rate_hz / 2))
    return filtfilt(b, a, x, axis=0)


def run_dynamic(robot: RobotConfig, profile: str, seed: int = 0) -> dict:
    from filic.control.runtime import ControlLoop, LoopConfig

    plant = Plant(robot, profile=profile, scene=robot.mjcf.parent / "scene.xml", seed=seed)
    calibration = calibrate_plant(robot, profile, seed=seed)

    def calibrated(method: str, stiction: bool = False, period_mean: bool = False) -> WrenchEstimator:
        est = calibration.apply(make_estimator(method, DigitalTwin(robot)))
        est.stiction, est.period_mean = stiction, period_mean
        return est

    variants = {}
    for method in METHODS:
        variants[method] = make_estimator(method, DigitalTwin(robot))
        variants[f"{method}+cal"] = calibrated(method)
        variants[f"{method}+cal+stiction"] = calibrated(method, stiction=True)
        if method in SINGLE_READING_METHODS:
            variants[f"{method}+cal+mean"] = calibrated(method, period_mean=True)
    loop = ControlLoop(robot, plant, LoopConfig(tare_ticks=25))
    loop.start()
    tare_states = [plant.read() for _ in range(10)]
    for est in variants.values():
        est.tare(tare_states)
    n_ticks = round(DURATION_S * loop.cfg.host_hz)
    est_log = {name: np.zeros((n_ticks, 6)) for name in variants}
    truth = np.zeros((n_ticks, 6))
    times = np.zeros(n_ticks)
    for k in progress(range(n_ticks), desc="dynamic", total=n_ticks):
        if k % loop.ticks_per_outer == 0:
            loop.submit_target(scripted_target(loop.t + loop.outer_period))
        loop.host_tick()
        state = loop.state
        for name, est in variants.items():
            est_log[name][k] = est.update_arrays(state.q, state.v, state.tau, state.t)
            est.command_step(loop.torque_step)
        truth[k] = plant.true_wrench()
        times[k] = loop.t
    contact = np.linalg.norm(truth[:, :3], axis=1) > 1.0
    smooth = _lowpass(truth, LOWPASS_HZ, loop.cfg.host_hz)
    contact_smooth = np.linalg.norm(smooth[:, :3], axis=1) > 1.0
    pressing = (times > 8.2) & (times < 9.0)
    resting = (times > REST_FROM_S) & ~contact
    methods = {}
    for name, wrenches in est_log.items():
        err = wrenches - truth
        err_s = wrenches - smooth
        methods[name] = {
            "force_rmse_contact_lowpass_n": float(np.sqrt(np.mean(np.sum(err_s[contact_smooth, :3] ** 2, axis=1)))),
            "force_rmse_press_n": float(np.sqrt(np.mean(np.sum(err[pressing, :3] ** 2, axis=1)))),
            "force_rmse_n": float(np.sqrt(np.mean(np.sum(err[:, :3] ** 2, axis=1)))),
            "torque_rmse_nm": float(np.sqrt(np.mean(np.sum(err[:, 3:] ** 2, axis=1)))),
            "force_rmse_contact_n": float(np.sqrt(np.mean(np.sum(err[contact, :3] ** 2, axis=1))))
            if contact.any() else None,
            "force_rmse_free_n": float(np.sqrt(np.mean(np.sum(err[~contact, :3] ** 2, axis=1)))),
            "force_rmse_free_rest_n": float(np.sqrt(np.mean(np.sum(err[resting, :3] ** 2, axis=1))))
            if resting.any() else None,
        }
    return {"methods": methods, "times": times, "truth": truth, "estimates": est_log, "contact": contact,
            "calibration": calibration, "peak_true_force_n": float(np.max(np.linalg.norm(truth[:, :3], axis=1)))}


def _plot(out, res: dict, best: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, truth = res["times"], res["truth"]
    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    shown = ["inverse_dynamics", best] if best != "inverse_dynamics" else ["inverse_dynamics"]
    for i, label in enumerate(("f_x", "f_y", "f_z")):
        ax = axes[i]
        ax.plot(t, truth[:, i], "k", lw=1.6, label="truth (plant)")
        for name in shown:
            ax.plot(t, res["estimates"][name][:, i], lw=0.9, label=name)
        ax.set_ylabel(f"{label} (N)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3)
    axes[3].plot(t, np.linalg.norm(truth[:, 3:], axis=1), "k", lw=1.2, label="|torque| truth")
    axes[3].plot(t, np.linalg.norm(res["estimates"][best][:, 3:], axis=1), lw=0.9, label=f"|torque| {best}")
    axes[3].set_ylabel("Nm")
    axes[3].set_xlabel("time (s)")
    axes[3].legend(fontsize=7)
    for ax in axes:
        ax.fill_between(t, *ax.get_ylim(), where=res["contact"], color="orange", alpha=0.1, lw=0)
    for x, text in ((1, "circle 0.25 m/s"), (7, "press"), (9, "slide"), (13, "lift"), (14, "rest")):
        axes[0].annotate(text, (x, axes[0].get_ylim()[1]), fontsize=7, va="top")
    fig.suptitle("Wrench estimate vs plant truth (shaded: contact)")
    fig.tight_layout()
    fig.savefig(out / "dynamic.png", dpi=120)
    plt.close(fig)


def dynamic_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="filic estimator dynamic", description=__doc__)
    parser.add_argument("--out", required=True)
    parser.add_argument("--profile", default="default", choices=sorted(PROFILES))
    parser.add_argument("--robot", default="airbot_play")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    robot = RobotConfig.load(args.robot)
    if robot.name != "airbot_play":
        raise FilicError("the dynamic run's trajectory is written for the AIRBOT Play workspace")
    out = prepare_out(args.out)
    t0 = time.perf_counter()
    res = run_dynamic(robot, args.profile, args.seed)
    methods = res["methods"]
    best = min(methods, key=lambda m: methods[m]["force_rmse_contact_lowpass_n"])
    cal = res["calibration"]
    write_metrics(out, {
        "profile": args.profile,
        "methods": methods,
        "best_method": best,
        "duration_s": DURATION_S,
        "contact_fraction": float(np.mean(res["contact"])),
        "truth_lowpass_hz": LOWPASS_HZ,
        "peak_true_force_n": res["peak_true_force_n"],
        "calibration": {"torque_scale": cal.torque_scale, "coulomb_nm": cal.friction.coulomb_nm,
                        "viscous_nm_s_per_rad": cal.friction.viscous_nm_s_per_rad},
        "seconds": time.perf_counter() - t0,
    })
    _plot(out, res, best)
    b = methods[best]
    summary(f"dynamic [{args.profile}]: best {best}: contact force RMSE {b['force_rmse_contact_n']:.2f} N raw, "
            f"{b['force_rmse_contact_lowpass_n']:.2f} N vs 10 Hz truth, {b['force_rmse_press_n']:.2f} N pressing "
            f"-> {out}/metrics.json")
    return 0

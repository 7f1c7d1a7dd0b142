"""``filic eval``: roll out a trained policy through the full dual loop on seeded episodes.

Policy (25 Hz) -> EE target -> IK -> impedance at 2 kHz -> plant. Trial i always uses the
environment seed ``seed + i`` (hole perturbation), the same for every checkpoint and whatever the number of
worker processes; the policy is deterministic (eval mode, one torch thread per worker; its CVAE latent z = 0, or
with ``--latent episode`` one draw from the prior per trial, seeded by the trial's seed, so the same for every
checkpoint).
Per trial: success, time to insert (s), peak true contact force (N, plant truth: the largest at any 0.5 ms
physics step, and the largest 40 ms mean), and the landing (``filic.eval.landing``: the tip's speed before first
contact, mm/s, and the impact's 0.5 ms peak, N). Failed trials are kept as
frame strips (``OUT/failures/trial_XXX.png``) so a person can see how they failed.
``--trace 0,3`` also keeps those trials' per-tick state, command and wrench (``OUT/traces/trace_XXX.csv`` and a
plot of the tip's height, the commanded lead and the estimated vs true force), to see why a policy stalls
(``scripts/face_search.py`` reads them: when the tip touched, lifted off and dropped in). ``--clock-limit-s S``
holds the time a policy with the episode clock reads at S s: what it does past its demonstrations' times.

Execution (``--execution``): ``chunk`` (default) runs the policy every ``--action-steps`` ticks (default 5) and
executes the first that many targets of its chunk open loop; 1 is a receding horizon, the policy every tick, and
there a policy that sees its own motion can stop for good: its first target leads the arm by less than the joint
friction's deadband, the arm stays, the next observation is the same (measured: a stalled ``pos_ef`` went from
35/50 with 1 to 50/50 with 3, 5, 10 or 25; docs/experiments.md). ``ensemble`` is
ACT's temporal ensembling (weights exp(-0.01 i), i = 0 the oldest of the up to 25 predictions covering the tick).
Which mode is better depends on the checkpoint (measured on the same checkpoints: -28 to +62 pp,
docs/experiments.md); ``filic experiment table2`` reports both.
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from filic.control.contact_search import ContactSearch, ContactSearchConfig
from filic.data.collection import camera_supersample_of, wrist_fovy_of
from filic.data.protocol import LoopProtocol
from filic.errors import FilicError
from filic.estimation.calibration import EstimatorCalibration
from filic.estimation.estimators import METHODS
from filic.eval.failures import failure_summary
from filic.eval.landing import LandingTracker, landing_summary
from filic.eval.stats import wilson_interval
from filic.outputs import prepare_out, progress, summary, write_metrics
from filic.policy.configuration_filic import LATENT_MODES, FilicConfig

if TYPE_CHECKING:
    from filic.sim.env import EnvConfig

EVAL_SEED = 100_000
EXECUTION_MODES = ("chunk", "ensemble")
DEFAULT_ACTION_STEPS = 5  # chunk execution: targets executed open loop per forward pass (0.2 s at 25 Hz)
STRIP_EVERY = 15
TRACE_COLUMNS = ("t_s", "state_x_m", "state_y_m", "state_z_m", "action_x_m", "action_y_m", "action_z_m",
                 "wrench_est_fx_n", "wrench_est_fy_n", "wrench_est_fz_n", "wrench_true_fx_n", "wrench_true_fy_n",
                 "wrench_true_fz_n")


@dataclass(frozen=True)
class TrialJob:
    checkpoint: str
    trial: int
    seed: int
    profile: str
    backend: str
    ensemble: bool = False
    keep_frames: bool = True
    trace: bool = False  # keep the per-tick trace (``TRACE_COLUMNS``)
    friction_compensation: float | None = None  # None: as the policy's demonstrations were recorded
    action_steps: int = DEFAULT_ACTION_STEPS  # chunk execution: targets executed open loop per forward pass
    estimator: str | None = None  # None: the wrench estimator the policy's demonstrations were recorded with
    contact_search_m: float = 0.0  # > 0: the contact search's start radius (m; filic.control.contact_search)
    latent: str = "zero"  # the CVAE latent: "zero" (ACT) or "episode" (a draw from the prior per trial)
    clock_limit_s: float | None = None  # ``episode_time`` policies: the time they read stops here (s; None: runs on)
    device: str = "cpu"  # where the policy runs: cpu, or cuda (the torch backend on the GPU)
    calibration: str | None = None  # the estimator's calibration: None the plant's, a calibration.json, or "none"


_CACHE: dict[str, Any] = {}
DEVICES = ("cpu", "cuda")  # where ``filic eval`` runs the policy
NO_CALIBRATION = "none"  # ``--calibration none``: the loop of an arm not yet calibrated


def check_device(device: str) -> str:
    """``device`` for the policy if it can run there, else a one-line FilicError; ``auto``: cuda where torch sees
    a GPU, else cpu."""
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device not in DEVICES:
        raise FilicError(f"the policy's device must be one of {', '.join(DEVICES)}, not {device!r}")
    if device == "cuda":
        if not torch.cuda.is_available():
            raise FilicError("--device cuda: torch sees no CUDA GPU here; run with --device cpu")
    return device


def resolve_action_steps(ensemble: bool, action_steps: int | None) -> int:
    """The targets executed open loop per forward pass: None gives 1 with temporal ensembling (it runs every
    tick), ``DEFAULT_ACTION_STEPS`` with chunk execution. ``FilicPolicy`` checks the value against the chunk."""
    if action_steps is None:
        return 1 if ensemble else DEFAULT_ACTION_STEPS
    return int(action_steps)


def env_config_of(config: FilicConfig, profile: str = "default", image_hw: tuple[int, int] | None = None,
                  estimator: str | None = None, friction_compensation: float | None = None,
                  render: bool = True) -> EnvConfig:
    """The peg-in-hole environment a policy was trained for: its recording's inner loop, estimator and task draws
    (``estimator`` and ``friction_compensation`` None: as recorded), rendered as its training data were (at
    ``image_hw``, default the policy's input size; checkpoints from before those settings saw point sampling and a
    75 deg wrist camera)."""
    from filic.sim.env import EnvConfig

    height, width = image_hw or config.image_size
    loop = LoopProtocol.of(config.extra).replace(estimator=estimator, friction_compensation=friction_compensation)
    return EnvConfig(profile=profile, image_hw=(int(height), int(width)),
                     camera_supersample=camera_supersample_of(config.extra), wrist_fovy_deg=wrist_fovy_of(config.extra),
                     render=render, **loop.env_settings())


def worker_setup(checkpoint: str, profile: str, backend: str, ensemble: bool,
                  image_hw: tuple[int, int] | None = None,
                  estimator: str | None = None,
                  friction_compensation: float | None = None,
                  action_steps: int | None = None, latent: str = "zero",
                  clock_limit_s: float | None = None, device: str = "cpu",
                  calibration: str | None = None) -> tuple[Any, Any]:
    """The policy and its environment, cached per worker process. ``image_hw``: render at this size (a
    recording's, for ``filic dagger``) instead of the policy's input size; the policy resizes either way.
    ``friction_compensation``: the inner loop's Coulomb feed-forward (``filic.control.friction_compensation``);
    None runs it as the policy's demonstrations were recorded; so does ``estimator`` None (the wrench estimator,
    ``filic.estimation.estimators.METHODS``). ``calibration``: the estimator's calibration, None the one the
    environment measures on its plant (as in the demonstrations), a ``filic hardware calibrate`` file, or ``"none"``
    (no calibration: the loop an arm runs before it is calibrated; ``evaluate`` turns the friction feed-forward off
    with it)."""
    import torch

    torch.set_num_threads(1)
    action_steps = resolve_action_steps(ensemble, action_steps)
    key = (f"{checkpoint}|{profile}|{backend}|{ensemble}|{image_hw}|{estimator}|{friction_compensation}|{action_steps}"
           f"|{latent}|{clock_limit_s}|{device}|{calibration}")
    if _CACHE.get("key") != key:
        from filic.policy.inference import FilicPolicy
        from filic.sim.env import PegInHoleEnv

        if _CACHE.get("env") is not None:  # close its renderer on this thread; left to the GC it may be freed
            _CACHE.pop("env").close()     # on another, where its GL context cannot be made current

        policy = FilicPolicy.load(checkpoint, backend=backend, ensemble=ensemble, action_steps=action_steps,
                                  latent=latent, clock_limit_s=clock_limit_s, device=device)
        env_config = env_config_of(policy.config, profile, image_hw, estimator, friction_compensation)
        env = PegInHoleEnv(dataclasses.replace(env_config, calibrate=calibration is None))
        if calibration not in (None, NO_CALIBRATION):
            env.calibration = EstimatorCalibration.from_json(calibration, env.robot.n_joints)
        first, _ = env.reset(seed=0)
        policy.check_features({k: {"shape": list(np.shape(v))} for k, v in first.items()},
                              what="the peg-in-hole environment")
        _CACHE.update(key=key, policy=policy, env=env)
    return _CACHE["policy"], _CACHE["env"]


def run_trial(job: TrialJob) -> dict[str, Any]:
    """One seeded evaluation episode."""
    policy, env = worker_setup(job.checkpoint, job.profile, job.backend, job.ensemble,
                               estimator=job.estimator, friction_compensation=job.friction_compensation,
                               action_steps=job.action_steps, latent=job.latent, clock_limit_s=job.clock_limit_s,
                               device=job.device, calibration=job.calibration)
    obs, start = env.reset(seed=job.seed)
    policy.reset(seed=job.seed)
    strip: list[np.ndarray] = []
    info: dict[str, Any] = {"success": False}
    steps = 0
    trace: list[list[float]] = []
    tracker = LandingTracker(obs)
    search = ContactSearch(ContactSearchConfig(amplitude_m=job.contact_search_m)) if job.contact_search_m else None
    for steps in range(1, env.cfg.task.max_steps + 1):
        action = policy.act(obs)
        if search is not None:  # the executed (and traced) target: the policy's, spiralling while stuck under a press
            action = search.apply(action, obs["observation.state"], obs["observation.wrench"])
        if job.trace:
            trace.append([(steps - 1) / 25.0, *obs["observation.state"][:3], *np.asarray(action)[:3],
                          *obs["observation.wrench"][:3], *obs["observation.wrench_true"][:3]])
        if job.keep_frames and (steps - 1) % STRIP_EVERY == 0:
            strip.append(np.concatenate([obs["observation.images.eye_side"], obs["observation.images.eye_arm"]], 0))
        obs, _, terminated, truncated, info = env.step(action)
        tracker.step(obs, info)
        if terminated or truncated:
            break
    success = bool(info["success"])
    touch = tracker.landing()
    return {
        "trial": job.trial,
        "seed": job.seed,
        "success": success,
        "steps": steps,
        "time_s": steps / 25.0 if success else None,
        "peak_force_n": tracker.peak_n,  # the largest of every physics step's
        "peak_force_frame_n": tracker.peak_frame_n,  # of the 40 ms means
        "landing_time_s": None if touch["touch_tick"] is None else touch["touch_tick"] / 25.0,
        "landing_speed_mm_s": touch["speed_mm_s"],
        "landing_peak_n": touch["peak_n"],
        "holding": info.get("holding"),
        "final_tcp_m": [float(x) for x in info.get("tcp_true", np.zeros(3))],
        "hole_xy_m": [float(x) for x in info.get("hole_xy", np.zeros(2))],
        "start_tcp_m": [float(x) for x in env.cfg.task.start_tcp_m],
        "block_top_m": float(env.task.block_top),
        "payload_kg": float(env.task.payload_kg),
        "tare_load_kg": float(start["tare_load_kg"]),
        "search_ticks": search.active_ticks if search is not None else 0,
        "strip": None if success else strip,
        "trace": trace if job.trace else None,
    }


def save_strip(path: Path, frames: list[np.ndarray], title: str) -> None:
    """Frames taken every STRIP_EVERY policy ticks side by side, each titled with its time (s at 25 Hz)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = max(1, len(frames))
    fig, axes = plt.subplots(1, cols, figsize=(1.8 * cols, 2.8), squeeze=False)
    for i, ax in enumerate(axes[0]):
        ax.imshow(frames[i])
        ax.set_title(f"t={i * STRIP_EVERY / 25:.1f}s", fontsize=7)
        ax.axis("off")
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _save_trace(out: Path, trial: dict[str, Any], rows: list[list[float]]) -> None:
    """``trace_XXX.csv`` (``TRACE_COLUMNS``; m, N, world frame, estimated and true wrench at the TCP) and a plot:
    the peg tip's height, the commanded lead (action - state, mm) and the estimated vs true force."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.asarray(rows, dtype=float)
    name = f"trace_{trial['trial']:03d}"
    np.savetxt(out / f"{name}.csv", data, delimiter=",", header=",".join(TRACE_COLUMNS), comments="", fmt="%.6g")
    t, state, action = data[:, 0], data[:, 1:4], data[:, 4:7]
    fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    axes[0].plot(t, state[:, 2] * 1000.0, label="tip z")
    axes[0].set_ylabel("tip z (mm, world)")
    for i, axis in enumerate("xyz"):
        color = f"C{i}"
        axes[1].plot(t, (action[:, i] - state[:, i]) * 1000.0, color=color, label=f"lead {axis}")
        axes[2].plot(t, data[:, 7 + i], color=color, label=f"estimated f{axis}")
        axes[2].plot(t, data[:, 10 + i], "--", color=color, lw=0.8, label=f"true f{axis}")
    axes[1].axhline(0.0, color="k", lw=0.5)
    axes[1].set_ylabel("command - tip (mm)")
    axes[2].set_ylabel("force at the TCP (N)")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.legend(fontsize=7, ncol=3)
    fig.suptitle(f"trial {trial['trial']} (seed {trial['seed']}): {'inserted' if trial['success'] else 'failed'}",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=100)
    plt.close(fig)


def summarize_trials(per_trial: list[dict[str, Any]]) -> dict[str, Any]:
    """The contract's figures of a list of trial results: success rate, Wilson 95 % interval, trials, successes,
    mean time to insert (s, successful trials), median peak true contact force (N; the largest at any 0.5 ms
    physics step, impacts included) and median peak of the 40 ms means (N; what a 25 Hz sensor would show; trials
    recorded before it existed have none), how the peg landed (``filic.eval.landing``) and where the failures
    ended (``filic.eval.failures``)."""
    successes = sum(bool(r["success"]) for r in per_trial)
    times = [r["time_s"] for r in per_trial if r["success"]]
    peaks = [r["peak_force_n"] for r in per_trial]
    frame_peaks = [r["peak_force_frame_n"] for r in per_trial if r.get("peak_force_frame_n") is not None]
    return {
        "success_rate": successes / len(per_trial),
        "ci95": list(wilson_interval(successes, len(per_trial))),
        "trials": len(per_trial),
        "successes": successes,
        "mean_time_s": float(np.mean(times)) if times else None,
        "peak_force_n_median": float(np.median(peaks)) if peaks else None,
        "peak_force_frame_n_median": float(np.median(frame_peaks)) if frame_peaks else None,
        **landing_summary(per_trial),
        "failures": failure_summary(per_trial),
    }


def evaluate(checkpoint: str | Path, trials: int, out: Path, workers: int = 1, seed: int = EVAL_SEED,
             profile: str = "default", backend: str = "auto", max_strips: int = 10,
             execution: str = "chunk", trace_trials: tuple[int, ...] = (),
             friction_compensation: float | None = None, action_steps: int | None = None,
             estimator: str | None = None, contact_search_m: float = 0.0, latent: str = "zero",
             clock_limit_s: float | None = None, device: str = "cpu",
             calibration: str | None = None) -> dict[str, Any]:
    """Run ``trials`` seeded trials (in ``workers`` processes); writes failures (and ``OUT/traces/`` of the
    trials in ``trace_trials``) and returns the metrics. ``friction_compensation``, ``estimator`` None: as
    recorded. ``contact_search_m`` > 0: the targets follow a spiral of this start radius (m) while the tool is
    pressed and stuck (``filic.control.contact_search``; 0: the policy's targets as they are).
    ``action_steps``: with ``chunk`` execution, the chunk's targets executed open loop per forward pass (None:
    ``DEFAULT_ACTION_STEPS``; temporal ensembling takes only 1). ``latent``: the CVAE's z, ``zero`` (ACT) or
    ``episode`` (one draw from the prior per trial, seeded by the trial's seed; ``FilicPolicy``).
    ``clock_limit_s``: a policy trained with the episode clock reads at most this time (s; None: the true time).
    ``device``: where the policy runs, ``cpu`` or ``cuda`` (each worker process on the one GPU, torch backend).
    ``calibration``: the estimator's calibration (``worker_setup``); ``"none"`` also turns the friction
    feed-forward off, which needs one."""
    checkpoint = str(checkpoint)
    from filic.policy.inference import FilicPolicy

    if execution not in EXECUTION_MODES:
        raise FilicError(f"unknown execution mode {execution!r} (known: {', '.join(EXECUTION_MODES)})")
    ensemble = execution == "ensemble"
    action_steps = resolve_action_steps(ensemble, action_steps)
    device = check_device(device)
    if device == "cuda":  # onnxruntime here is the CPU build: on the GPU the policy runs in torch
        if backend == "onnx":
            raise FilicError("--device cuda runs the policy in torch: use --backend torch or auto, not onnx")
        backend = "torch"
    # clear errors now (a bad checkpoint, action steps outside the chunk, a clock limit for a policy without a
    # clock), and the ONNX export cached once
    loaded = FilicPolicy.load(checkpoint, backend=backend, ensemble=ensemble, action_steps=action_steps, latent=latent,
                              clock_limit_s=clock_limit_s, device="cpu")  # the checks; CUDA only in the workers
    # as trained unless given; a feed-forward outside 0..1 is a FilicError
    loop = LoopProtocol.of(loaded.config.extra).replace(estimator=estimator,
                                                        friction_compensation=friction_compensation)
    if calibration == NO_CALIBRATION:
        if friction_compensation:
            raise FilicError("--calibration none runs without the friction feed-forward, which needs a calibration: "
                             "drop --friction-compensation")
        loop = loop.replace(friction_compensation=0.0)
    elif calibration is not None:
        from filic.robots.config import RobotConfig

        EstimatorCalibration.from_json(calibration, RobotConfig.load(env_config_of(loaded.config).robot).n_joints)
    friction_compensation, estimator = loop.friction_compensation, loop.estimator
    if estimator not in METHODS:
        raise FilicError(f"unknown estimator {estimator!r} (known: {', '.join(METHODS)})")
    if contact_search_m:
        ContactSearchConfig(amplitude_m=contact_search_m).validate()
    bad = sorted(i for i in trace_trials if not 0 <= i < trials)
    if bad:
        raise FilicError(f"trial {bad[0]} cannot be traced: the trials are 0..{trials - 1}")
    jobs = [TrialJob(checkpoint, i, seed + i, profile, backend, ensemble, trace=i in trace_trials,
                     friction_compensation=friction_compensation, action_steps=action_steps, estimator=estimator,
                     contact_search_m=contact_search_m, latent=latent, clock_limit_s=clock_limit_s, device=device,
                     calibration=calibration)
            for i in range(trials)]
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    if workers <= 1:
        for job in progress(jobs, desc="eval", total=len(jobs)):
            results.append(run_trial(job))
    else:
        ctx = mp.get_context("spawn")
        with ctx.Pool(workers) as pool:
            for res in progress(pool.imap(run_trial, jobs, chunksize=1), desc="eval", total=len(jobs)):
                results.append(res)
    results.sort(key=lambda r: r["trial"])
    fail_dir = out / "failures"
    kept = 0
    for r in results:
        rows = r.pop("trace")
        if rows:
            (out / "traces").mkdir(exist_ok=True)
            _save_trace(out / "traces", r, rows)
        strip = r.pop("strip")
        if strip and kept < max_strips:
            fail_dir.mkdir(exist_ok=True)
            save_strip(fail_dir / f"trial_{r['trial']:03d}.png", strip,
                        f"trial {r['trial']} (seed {r['seed']}) failed: top eye_side, bottom eye_arm")
            kept += 1
    return {
        "checkpoint": checkpoint,
        **summarize_trials(results),
        "seed": seed,
        "profile": profile,
        **dataclasses.asdict(loop),  # the loop, the estimator and the task's draws the trials ran
        "workers": workers,
        "execution": execution,
        "action_steps": action_steps,
        "contact_search_mm": 1000 * contact_search_m,
        "latent": latent,
        "clock_limit_s": clock_limit_s,
        "device": device,
        "calibration": calibration if calibration is not None else "plant",
        "backend": loaded.backend,
        "seconds": time.perf_counter() - t0,
        "per_trial": results,
    }


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="filic eval", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, help="a training run folder or one checkpoint folder")
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--out", required=True)
    parser.add_argument("--workers", type=int, default=max(1, min(2, os.cpu_count() or 1)))
    parser.add_argument("--seed", type=int, default=EVAL_SEED)
    parser.add_argument("--profile", default="default")
    parser.add_argument("--backend", default="auto", choices=["auto", "torch", "onnx"],
                        help="auto: onnx on the CPU, torch on a GPU")
    parser.add_argument("--device", default="cpu", choices=DEVICES,
                        help="where the policy runs: cpu (default; the same trials on every machine) or cuda (each "
                             "worker on the GPU; for the paper preset)")
    parser.add_argument("--execution", default="chunk", choices=EXECUTION_MODES,
                        help="chunk: each forward pass's first --action-steps targets are executed open loop; "
                             "ensemble: ACT's temporal ensembling over all chunks that cover the tick")
    parser.add_argument("--action-steps", type=int, default=None, metavar="N",
                        help="chunk execution: run the policy every N ticks and execute N targets of its chunk "
                             f"open loop (LeRobot's n_action_steps; default {DEFAULT_ACTION_STEPS}; 1: every tick)")
    parser.add_argument("--friction-compensation", type=float, default=None, metavar="C",
                        help="inner-loop Coulomb feed-forward, fraction 0..1 of the identified level (default: as "
                             "the policy's demonstrations were recorded)")
    parser.add_argument("--calibration", default=None, metavar="FILE|none",
                        help="the estimator's calibration: default the one each environment measures on its plant "
                             "(as in the demonstrations); a filic hardware calibrate calibration.json; or none, the "
                             "loop an arm runs uncalibrated (no torque scale, no friction model, no friction "
                             "feed-forward)")
    parser.add_argument("--estimator", default=None, choices=METHODS,
                        help="the wrench estimator of the loop (default: the one the policy's demonstrations were "
                             "recorded with)")
    parser.add_argument("--contact-search-mm", type=float, default=0.0, metavar="MM",
                        help="beyond the paper: move the policy's targets along a spiral (radius MM, e.g. 1.5, growing "
                             "by MM a turn up to 3 MM, one turn a second) while the estimated press is 3 N or more and "
                             "the tip does not go down (filic.control.contact_search); default 0: the policy's "
                             "targets as they are")
    parser.add_argument("--latent", default="zero", choices=LATENT_MODES,
                        help="the CVAE latent: zero (ACT's inference, default) or episode (beyond the paper: one draw "
                             "from the prior N(0, I) per trial, seeded by its seed; for policies trained with a small "
                             "kl_weight, whose latent carries the demonstrations' choices)")
    parser.add_argument("--clock-limit-s", type=float, default=None, metavar="S",
                        help="policies trained with the episode clock (episode_time): the time they read stops at S "
                             "seconds, e.g. the demonstrations' longest, so that they never read a time they were not "
                             "trained on; default: the clock runs on")
    parser.add_argument("--trace", default="", metavar="TRIALS",
                        help="comma-separated trial numbers (e.g. 0,3) whose per-tick state, command and wrench "
                             "go to OUT/traces/trace_XXX.csv and .png")
    args = parser.parse_args(argv)
    try:
        trace_trials = tuple(int(v) for v in args.trace.split(",") if v.strip())
    except ValueError as exc:
        raise FilicError(f"--trace expects comma-separated trial numbers, got {args.trace!r}") from exc
    if args.trials < 1 or args.workers < 1:
        raise FilicError("--trials and --workers must be at least 1")
    if not Path(args.checkpoint).exists():
        raise FilicError(f"checkpoint not found: {args.checkpoint}")
    out = prepare_out(args.out)
    metrics = evaluate(args.checkpoint, args.trials, out, args.workers, args.seed, args.profile, args.backend,
                       execution=args.execution, trace_trials=trace_trials,
                       friction_compensation=args.friction_compensation, action_steps=args.action_steps,
                       estimator=args.estimator, contact_search_m=args.contact_search_mm / 1000, latent=args.latent,
                       clock_limit_s=args.clock_limit_s, device=args.device, calibration=args.calibration)
    write_metrics(out, metrics)
    lo, hi = metrics["ci95"]
    ended = ", ".join(f"{n} {o}" for o, n in metrics["failures"]["counts"].items() if n)
    summary(f"eval: {metrics['successes']}/{metrics['trials']} = {100 * metrics['success_rate']:.1f}% "
            f"(95% CI {100 * lo:.0f}-{100 * hi:.0f}%){'; failures: ' + ended if ended else ''} -> {out}/metrics.json")
    return 0

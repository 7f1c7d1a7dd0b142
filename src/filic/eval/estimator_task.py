"""``filic experiment estimators``: every wrench estimator against plant truth during expert demonstrations.

The question a force-conditioned policy asks of its estimate is whether it tells contact from free air during the
task, under the recording protocol's own motion. This runs ``--episodes`` scripted expert peg-in-hole episodes
(the demonstrations of ``filic collect``: seeds ``seed + i``, two in three with force-guided corrections, DART
noise on the executed command, the inner loop's friction feed-forward) and feeds every estimator variant the same
250 Hz readings as the loop's own (``--estimator``, which the expert watches for touch). All are calibrated
on the plant (torque scale + friction, as the environment does) and share the loop's tare; ``+stiction`` also
shrinks residuals by the friction's static band, ``+mean`` reads the torque's mean over each host period
(``period_mean``, the single-reading methods).

Per variant, force norms (N) over the host ticks, against the plant's true contact force over the same tick (the
mean of its 8 physics steps: one step's contact force flickers, ``filic.sim.plant``; this takes the window the
loop's observation would otherwise have, and the expert does not read the truth):
free air (true |F| < 0.05 N): median, 95th percentile, and the share above the expert's 4 N touch threshold;
contact (true |F| >= 1 N): median estimate, median error |F_est - F_true|; and the AUC, the probability that a
contact tick reads a larger force than a free-air tick (0.5: the norm says nothing about contact; 1: a threshold
separates them). And the expert's own touch cue against the truth: per episode, how long before the peg's
first true contact (|F| >= 1 N) the expert declared "touch" (s; < 0: after it). Writes ``metrics.json`` and
``estimators.png``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from filic.data.collection import check_protocol_flags
from filic.data.protocol import check_ranges
from filic.errors import FilicError
from filic.estimation.estimators import METHODS, SINGLE_READING_METHODS
from filic.outputs import prepare_out, progress, summary, write_metrics
from filic.sim.profiles import PROFILES

FREE_AIR_N = 0.05  # true force below this: nothing touches the peg
CONTACT_N = 1.0  # true force from this on: contact
TOUCH_THRESHOLD_N = 4.0  # the scripted expert's estimated-force touch cue (filic.teleop.expert)


def variant_names() -> list[str]:
    """The estimator variants compared: every method calibrated, with and without the stiction band, and the
    single-reading methods with the period's mean torque (``+mean``)."""
    names = [f"{m}+cal{s}" for m in METHODS for s in ("", "+stiction")]
    return names + [f"{m}+cal+mean" for m in SINGLE_READING_METHODS]


@dataclass(frozen=True)
class EpisodeJob:
    """One expert episode (picklable, for worker processes)."""

    index: int
    seed: int
    corrective: bool
    command_noise_m: float
    friction_compensation: float
    estimator: str
    profile: str
    command_noise_tau_s: float = 0.0  # DART's time constant (play_expert_episode); 0: a new draw each tick


_ENV: Any = None


def run_episode(job: EpisodeJob) -> dict[str, Any]:
    """One expert episode; per host tick the true force (T, 3) and every variant's estimate (T, 3), N, world."""
    from filic.estimation.estimators import make_estimator
    from filic.estimation.twin import DigitalTwin
    from filic.sim.env import EnvConfig, PegInHoleEnv
    from filic.teleop.collect import play_expert_episode

    global _ENV
    cfg = EnvConfig(profile=job.profile, estimator=job.estimator, render=False,
                    friction_compensation=job.friction_compensation)
    if _ENV is None or _ENV.cfg != cfg:
        _ENV = PegInHoleEnv(cfg)
    env = _ENV
    assert env.calibration is not None
    obs, _ = env.reset(seed=job.seed)
    loop = env.loop
    variants = {}
    for name in variant_names():
        method = name.split("+")[0]
        est = env.calibration.apply(make_estimator(method, DigitalTwin(env.robot), rate_hz=loop.cfg.host_hz))
        est.stiction = name.endswith("+stiction")
        est.period_mean = name.endswith("+mean")
        est.bias = loop.estimator.bias.copy()  # the loop's tare, taken at rest before any motion
        variants[name] = est
    truth: list[np.ndarray] = []
    estimates: dict[str, list[np.ndarray]] = {name: [] for name in variants}

    def log(lp: Any) -> None:
        s = lp.state
        window = env.plant.true_wrench_window()  # the 8 physics steps since the last host tick (this reading's)
        truth.append((env.plant.true_wrench() if window is None else window[0])[:3].copy())
        for name, est in variants.items():
            estimates[name].append(est.update_arrays(s.q, s.v, s.tau, s.t)[:3].copy())
            est.command_step(lp.torque_step)

    loop.tick_listeners.append(log)
    action_ticks: list[int] = []  # host ticks logged when each expert action was decided
    success, _, expert = play_expert_episode(env, obs, job.seed, job.corrective, job.command_noise_m,
                                             lambda o, a: action_ticks.append(len(truth)),
                                             command_noise_tau_s=job.command_noise_tau_s)
    truth_arr = np.asarray(truth)
    touch = next((step for name, step in expert.events if name == "touch"), None)
    return {"index": job.index, "success": success, "corrective": job.corrective, "truth": truth_arr,
            "estimates": {k: np.asarray(v) for k, v in estimates.items()},
            "touch_lead_s": touch_lead_s(truth_arr, action_ticks, touch, loop.cfg.host_hz),
            "touch_tick": None if touch is None else action_ticks[touch - 1]}


def touch_lead_s(truth: np.ndarray, action_ticks: list[int], touch_step: int | None, host_hz: float) -> float | None:
    """Seconds from the expert's "touch" (declared at its ``touch_step``-th action, 1-based, which saw the host
    tick ``action_ticks[touch_step - 1]``) to the first host tick of ``truth`` (T, 3; N) with |F| >= 1 N:
    > 0 when it was declared before the peg touched anything. None without a touch or a contact."""
    contact = np.flatnonzero(np.linalg.norm(truth, axis=1) >= CONTACT_N) if len(truth) else np.array([])
    if touch_step is None or contact.size == 0:
        return None
    return float(contact[0] - action_ticks[touch_step - 1]) / host_hz


def touch_figures(results: list[dict[str, Any]]) -> dict[str, Any]:
    """The expert's touch timing over episodes: how many declared one, and the lead (s) before true contact."""
    leads = np.array([r["touch_lead_s"] for r in results if r["touch_lead_s"] is not None])
    return {
        "episodes_with_touch": int(leads.size),
        "single_shot_with_touch": sum(r["touch_lead_s"] is not None and not r["corrective"] for r in results),
        "lead_median_s": float(np.median(leads)) if leads.size else None,
        "lead_max_s": float(np.max(leads)) if leads.size else None,
        "early_over_0p1_s": int(np.sum(leads > 0.1)),
    }


def separation_auc(free: np.ndarray, contact: np.ndarray) -> float:
    """P(a contact value > a free-air value), ties counted half (the Mann-Whitney AUC)."""
    if free.size == 0 or contact.size == 0:
        return float("nan")
    ranked = np.sort(free)
    below = np.searchsorted(ranked, contact, side="left")
    not_above = np.searchsorted(ranked, contact, side="right")
    return float(np.mean((below + not_above) / 2.0) / free.size)


def force_figures(truth: np.ndarray, estimate: np.ndarray) -> dict[str, float]:
    """The figures of one variant from (N, 3) true and estimated forces (N)."""
    true_norm = np.linalg.norm(truth, axis=1)
    est_norm = np.linalg.norm(estimate, axis=1)
    free, contact = true_norm < FREE_AIR_N, true_norm >= CONTACT_N
    err = np.linalg.norm(estimate - truth, axis=1)

    def pct(x: np.ndarray, q: float) -> float:
        return float(np.percentile(x, q)) if x.size else float("nan")

    return {
        "free_air_median_n": pct(est_norm[free], 50),
        "free_air_p95_n": pct(est_norm[free], 95),
        "free_air_above_touch_threshold": float(np.mean(est_norm[free] > TOUCH_THRESHOLD_N)) if free.any()
        else float("nan"),
        "contact_median_n": pct(est_norm[contact], 50),
        "contact_error_median_n": pct(err[contact], 50),
        "auc_contact_vs_free": separation_auc(est_norm[free], est_norm[contact]),
    }


def _plot(out: Path, results: list[dict[str, Any]], figures: dict[str, dict[str, float]], estimator: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(figures)
    fig, (ax_t, ax_b) = plt.subplots(2, 1, figsize=(10, 7.5))
    shown = next((r for r in results if r["corrective"]), results[0])
    t = np.arange(len(shown["truth"])) / 250.0
    ax_t.plot(t, np.linalg.norm(shown["truth"], axis=1), "k", lw=1.5, label="truth (plant)")
    for name in dict.fromkeys([f"{estimator}+cal", "momentum_observer+cal"]):
        ax_t.plot(t, np.linalg.norm(shown["estimates"][name], axis=1), lw=0.8, label=name)
    if shown["touch_tick"] is not None:
        ax_t.axvline(shown["touch_tick"] / 250.0, color="r", ls=":", lw=1.2, label="expert declares touch")
    ax_t.set_xlabel("time (s)")
    ax_t.set_ylabel("|F| (N)")
    ax_t.set_title(f"episode {shown['index']} (corrective): force norm, estimate vs truth")
    ax_t.legend(fontsize=8)
    ax_t.grid(alpha=0.3)
    x = np.arange(len(names))
    width = 0.27
    for k, (key, label) in enumerate((("free_air_median_n", "free air, median |F_est|"),
                                      ("free_air_p95_n", "free air, 95th pct"),
                                      ("contact_median_n", "contact, median |F_est|"))):
        ax_b.bar(x + (k - 1) * width, [figures[n][key] for n in names], width, label=label)
    truth_all = np.concatenate([r["truth"] for r in results])
    true_norm = np.linalg.norm(truth_all, axis=1)
    ax_b.axhline(float(np.median(true_norm[true_norm >= CONTACT_N])), color="k", ls="--", lw=1,
                 label="contact, median true |F|")
    ax_b.set_xticks(x, [n.replace("+", "\n+") + f"\nAUC {figures[n]['auc_contact_vs_free']:.2f}" for n in names],
                    fontsize=7)
    ax_b.set_ylabel("N")
    ax_b.set_title("all episodes, host ticks (AUC: contact vs free air by |F_est|)")
    ax_b.legend(fontsize=7)
    ax_b.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(out / "estimators.png", dpi=120)
    plt.close(fig)


def run_experiment(out: Path, episodes: int, seed: int, workers: int, command_noise_mm: float,
                   friction_compensation: float, estimator: str, profile: str = "default",
                   command_noise_tau_s: float = 0.0) -> dict[str, Any]:
    from filic.teleop.collect import corrective_attempt, pool_results

    t0 = time.perf_counter()
    jobs = [EpisodeJob(i, seed + i, corrective_attempt(i), command_noise_mm / 1000, friction_compensation, estimator,
                       profile, command_noise_tau_s) for i in range(episodes)]
    results = list(progress(pool_results(run_episode, jobs, workers), desc="episodes", total=len(jobs)))
    truth = np.concatenate([r["truth"] for r in results])
    figures = {name: force_figures(truth, np.concatenate([r["estimates"][name] for r in results]))
               for name in variant_names()}
    true_norm = np.linalg.norm(truth, axis=1)
    metrics = {
        "episodes": episodes, "seed": seed, "profile": profile, "command_noise_mm": command_noise_mm,
        "command_noise_tau_s": command_noise_tau_s,
        "friction_compensation": friction_compensation, "loop_estimator": estimator,
        "expert_successes": sum(r["success"] for r in results),
        "host_ticks": len(truth), "free_air_ticks": int(np.sum(true_norm < FREE_AIR_N)),
        "contact_ticks": int(np.sum(true_norm >= CONTACT_N)),
        "contact_true_median_n": float(np.median(true_norm[true_norm >= CONTACT_N])) if np.any(
            true_norm >= CONTACT_N) else float("nan"),
        "touch_threshold_n": TOUCH_THRESHOLD_N,
        "expert_touch": touch_figures(results),
        "variants": figures,
        "best_auc": max(figures, key=lambda n: figures[n]["auc_contact_vs_free"]),
        "seconds": time.perf_counter() - t0,
    }
    write_metrics(out, metrics)
    _plot(out, results, figures, estimator)
    return metrics


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="filic experiment estimators", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True)
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--command-noise-mm", type=float, default=1.5, metavar="MM",
                        help="DART noise on the executed command (filic collect --command-noise-mm; 0: none)")
    parser.add_argument("--command-noise-tau-s", type=float, default=0.0, metavar="S",
                        help="DART noise as a first-order process of this time constant (s), the same std: the "
                        "command wanders instead of jumping every tick (beyond DART; default 0: a new draw each tick)")
    parser.add_argument("--friction-compensation", type=float, default=1.0, metavar="C",
                        help="the inner loop's Coulomb feed-forward (filic collect --friction-compensation)")
    parser.add_argument("--estimator", default="inverse_dynamics", choices=METHODS,
                        help="the loop's own estimator, whose estimate the expert watches for touch")
    parser.add_argument("--profile", default="default", choices=sorted(PROFILES),
                        help="how the plant differs from the twin (filic.sim.profiles; ideal: it does not)")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.workers < 1:
        raise FilicError("--episodes and --workers must be at least 1")
    check_protocol_flags(args.command_noise_mm, args.command_noise_tau_s)
    check_ranges({"friction_compensation": args.friction_compensation})
    out = prepare_out(args.out)
    m = run_experiment(out, args.episodes, args.seed, args.workers, args.command_noise_mm, args.friction_compensation,
                       args.estimator, args.profile, args.command_noise_tau_s)
    best = m["variants"][m["best_auc"]]
    base = m["variants"][f"{args.estimator}+cal"]
    touch = m["expert_touch"]
    lead = "" if touch["lead_median_s"] is None else f", median {touch['lead_median_s']:+.2f} s before contact"
    summary(f"estimators: free-air median |F| {base['free_air_median_n']:.2f} N with {args.estimator}+cal "
            f"(AUC {base['auc_contact_vs_free']:.2f}); best {m['best_auc']}: {best['free_air_median_n']:.2f} N "
            f"(AUC {best['auc_contact_vs_free']:.2f}); expert touch in {touch['episodes_with_touch']} of "
            f"{m['episodes']} episodes{lead} -> {out}/metrics.json")
    return 0

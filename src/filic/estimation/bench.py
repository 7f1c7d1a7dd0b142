"""``filic bench estimator``: speed of one online estimate and of offline relabelling, timed in one run.

- ``single_us_median``: FILIC's online path (``InverseDynamicsEstimator.update_arrays``: twin sync by the
  kinematics/velocity stages only, mj_rne at qacc = 0, mj_jacSite, then the pseudo-inverse: exact Cholesky
  solve where no singular value needs damping, damped LAPACK SVD elsewhere) on random states over 80 % of the
  joint ranges (``svd_fallback_fraction`` of them near singular); ``single_us_median_near_home`` on states
  within 0.3 rad of home.
- ``naive_single_us_median``: the released code's path (set state, mj_forward, qacc = 0, mj_inverse,
  mj_jacSite, np.linalg.pinv every call), same readings.
- ``batch_estimates_per_s``: ``OfflineEstimator.relabel`` on a long trajectory.
Both online paths are checked to agree before anything is timed. Every call is timed on its own
(``perf_counter_ns``; the timer's own overhead is reported): medians and p90 are over single calls.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from filic.errors import FilicError
from filic.estimation.estimators import InverseDynamicsEstimator
from filic.estimation.offline import OfflineEstimator
from filic.estimation.pinv import SIGMA_MIN
from filic.estimation.twin import DigitalTwin
from filic.outputs import prepare_out, summary, write_metrics
from filic.robots.config import TOOL_BODY, RobotConfig


class NaiveEstimator:
    """The paper's released estimator, for comparison: mj_forward + mj_inverse + np.linalg.pinv per call."""

    def __init__(self, twin: DigitalTwin) -> None:
        self.m, self.d = twin.model, twin.data
        self.site = twin.tcp_site
        self.jacp = np.zeros((3, self.m.nv))
        self.jacr = np.zeros((3, self.m.nv))

    def update(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        m, d = self.m, self.d
        d.qpos[:] = q
        d.qvel[:] = v
        mujoco.mj_forward(m, d)
        d.qacc[:] = 0.0
        mujoco.mj_inverse(m, d)
        mujoco.mj_jacSite(m, d, self.jacp, self.jacr, self.site)
        jac = np.vstack([self.jacp, self.jacr])
        return np.linalg.pinv(jac.T) @ (tau - d.qfrc_inverse)


def _time_per_call(fn, samples: list, repeats: int) -> np.ndarray:
    """Wall time (us) of every single call, ``repeats`` passes over the samples (timer overhead included)."""
    clock = time.perf_counter_ns
    times = np.empty(repeats * len(samples))
    k = 0
    for _ in range(repeats):
        for s in samples:
            t0 = clock()
            fn(*s)
            times[k] = clock() - t0
            k += 1
    return times / 1e3


def run_bench(
    robot: RobotConfig, calls: int = 2000, repeats: int = 15, batch: int = 200_000, seed: int = 0
) -> dict:
    rng = np.random.default_rng(seed)
    n = robot.n_joints
    twin = DigitalTwin(robot)
    lo, hi = twin.model.jnt_range[:, 0], twin.model.jnt_range[:, 1]
    qs = rng.uniform(lo * 0.8, hi * 0.8, (calls, n))
    vs = rng.normal(0, 0.5, (calls, n))
    taus = rng.normal(0, 2.0, (calls, n))
    fast = InverseDynamicsEstimator(DigitalTwin(robot))
    naive = NaiveEstimator(DigitalTwin(robot))
    samples = list(zip(qs, vs, taus))
    # the naive path has no damping: compare where the Jacobian is well conditioned
    conditioned, sigma_min = [], []
    for s in samples:
        twin.sync(s[0], s[1])
        sigma_min.append(np.linalg.svd(twin.jacobian(), compute_uv=False)[-1])
        if sigma_min[-1] > 0.05:
            conditioned.append(s)
    agree = max(float(np.max(np.abs(fast.update_arrays(*s) - naive.update(*s)))) for s in conditioned[:50])
    fast_us = _time_per_call(fast.update_arrays, samples, repeats)
    naive_us = _time_per_call(naive.update, samples, repeats)
    near = [(robot.home_q_rad + rng.uniform(-0.3, 0.3, n), v, tau) for _, v, tau in samples]
    near_us = _time_per_call(fast.update_arrays, near, repeats)
    loaded = InverseDynamicsEstimator(DigitalTwin(robot))  # with a load tare (--tare-load): its gravity each call
    loaded.track_load(TOOL_BODY)
    loaded.load_kg = 0.5
    loaded_us = _time_per_call(loaded.update_arrays, samples, repeats)
    offline = OfflineEstimator(robot)
    qb = rng.uniform(lo * 0.8, hi * 0.8, (batch, n))
    vb = rng.normal(0, 0.5, (batch, n))
    tb = rng.normal(0, 2.0, (batch, n))
    check = offline.relabel(qb[:50], vb[:50], tb[:50])
    online = np.array([fast.update_arrays(qb[i], vb[i], tb[i]) for i in range(50)])
    offline_agree = float(np.max(np.abs(check - online)))
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        offline.relabel(qb, vb, tb)
        runs.append(time.perf_counter() - t0)
    return {
        "single_us_median": float(np.median(fast_us)),
        "naive_single_us_median": float(np.median(naive_us)),
        "speedup_vs_naive": float(np.median(naive_us) / np.median(fast_us)),
        "single_us_median_near_home": float(np.median(near_us)),
        "single_us_median_load_tare": float(np.median(loaded_us)),
        "svd_fallback_fraction": float(np.mean(np.array(sigma_min) < SIGMA_MIN)),
        "batch_estimates_per_s": float(batch / np.median(runs)),
        "batch_size": batch,
        "online_calls_per_repeat": calls,
        "repeats": repeats,
        "single_us_p90": float(np.percentile(fast_us, 90)),
        "naive_single_us_p90": float(np.percentile(naive_us, 90)),
        "timer_overhead_us": float(np.median(_time_per_call(lambda: None, [()] * 1000, 3))),
        "max_abs_diff_fast_vs_naive_n": agree,
        "max_abs_diff_offline_vs_online_n": offline_agree,
    }


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="filic bench estimator", description=__doc__)
    parser.add_argument("--out", required=True)
    parser.add_argument("--robot", default="airbot_play")
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--batch", type=int, default=200_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.calls < 10 or args.batch < 100:
        raise FilicError("--calls must be >= 10 and --batch >= 100")
    out = prepare_out(args.out)
    metrics = run_bench(RobotConfig.load(args.robot), calls=args.calls, batch=args.batch, seed=args.seed)
    write_metrics(out, metrics)
    summary(
        f"estimator: online {metrics['single_us_median']:.1f} us median ({metrics['single_us_median_load_tare']:.1f} "
        f"us with a load tare; naive "
        f"{metrics['naive_single_us_median']:.1f} us, {metrics['speedup_vs_naive']:.1f}x), offline "
        f"{metrics['batch_estimates_per_s']:,.0f} estimates/s -> {out}/metrics.json"
    )
    return 0

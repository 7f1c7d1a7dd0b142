"""``filic dagger``: the expert relabels a policy's own rollouts (DAgger, Ross et al. 2011), one round per call.

A policy trained on demonstrations drifts off them in closed loop (compounding error): it reaches states no
demonstration showed. Here the checkpoint's policy drives the simulated arm through the full dual loop, and at
every tick the scripted expert (``filic.teleop.expert``, in ``follow`` mode: it goes on from the command the
policy actually executed, except in the approach and the search, see ``ScriptedExpert.follow``) says what it
would command instead. Each rollout becomes an episode whose observations are the policy's and whose ``action``
is the expert's label, successful or not, appended to a copy of the demonstrations: train a new policy on the
result with ``filic train --dataset OUT``.

Rounds: ``--demos`` may itself be the result of a round (DAgger aggregates every round's data): the next
policy's rollouts are appended to all of it, and the earlier rounds' records are kept under ``dagger_previous``.

Rollout i of a round uses the environment seed ``seed + 200_000 + k + i``, k the rollouts of the earlier rounds:
never a demonstration's (``seed + i``), an evaluation trial's (100_000 + i) or an earlier round's. Deterministic
whatever the worker count. Each episode is committed atomically; run the same command again to resume an
interrupted round.
"""

from __future__ import annotations

import argparse
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from filic.data.collection import (
    ExpertProtocol,
    camera_supersample_of,
    collection_path,
    load_collection,
    wrist_fovy_of,
)
from filic.data.protocol import LoopProtocol
from filic.errors import FilicError
from filic.eval.rollout import DEFAULT_ACTION_STEPS
from filic.outputs import progress, summary, write_json

DAGGER_SEED = 200_000
COPIED = ("meta", "data", "videos")  # a LeRobotDataset's own files (not the decoded-frame cache)


@dataclass(frozen=True)
class RolloutJob:
    """One relabelled policy rollout (picklable, for worker processes)."""

    checkpoint: str
    rollout: int
    seed: int
    profile: str
    backend: str
    image_hw: tuple[int, int]
    estimator: str = "inverse_dynamics"
    friction_compensation: float = 0.0
    action_steps: int = DEFAULT_ACTION_STEPS  # targets of each chunk executed open loop, as `filic eval` does
    expert_search: str = "direct"  # the labelling expert searches as the demonstrations' expert did
    expert_overrides: dict[str, Any] | None = None  # and has the demonstrations' expert's settings


def run_relabelled_rollout(job: RolloutJob) -> dict[str, Any]:
    """The policy drives one seeded episode; every frame's ``action`` is the expert's label for that state."""
    from filic.eval.rollout import worker_setup
    from filic.teleop.collect import recorded_frame
    from filic.teleop.expert import ScriptedExpert, expert_config

    # executed as `filic eval` executes it (chunk execution, no ensembling), rendered as the demonstrations were
    policy, env = worker_setup(job.checkpoint, job.profile, job.backend, False, job.image_hw, job.estimator,
                               job.friction_compensation, job.action_steps)
    obs, info = env.reset(seed=job.seed)
    policy.reset()
    expert = ScriptedExpert(env.task, corrective=False, rng=np.random.default_rng(job.seed + 7_919),
                            config=expert_config(job.expert_search, job.expert_overrides))
    frames = []
    success = False
    label_gap = []
    for _ in range(env.cfg.task.max_steps):
        label = expert.act(obs["observation.state"], obs["observation.wrench"])
        command = np.asarray(policy.act(obs), dtype=float)
        frames.append(recorded_frame(obs, label))
        label_gap.append(float(np.linalg.norm(label - command)))
        obs, _, terminated, truncated, info = env.step(command)
        expert.follow(command)
        if terminated or truncated:
            success = bool(info["success"])
            break
    return {
        "rollout": job.rollout,
        "seed": job.seed,
        "policy_success": success,
        "frames": frames,
        "events": expert.events,
        "hole_xy": [float(x) for x in info["hole_xy"]],
        "block_top_m": float(env.task.block_top),
        "final_tcp_m": [float(x) for x in info.get("tcp_true", np.zeros(3))],
        "label_gap_mm_median": 1000 * float(np.median(label_gap)),
    }


def copy_demonstrations(demos: Path, out: Path) -> None:
    """Copy the dataset at ``demos`` to ``out`` (atomically: a partial copy is never left as ``out``).

    A round's result copied for the next round: its round's record moves to ``dagger_previous``."""
    if not (demos / "meta" / "info.json").is_file():
        raise FilicError(f"no LeRobotDataset at {demos} (meta/info.json missing)")
    partial = out.with_name(out.name + ".partial")
    if partial.exists():
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    for name in COPIED:
        if (demos / name).is_dir():
            shutil.copytree(demos / name, partial / name)
    record = load_collection(partial)
    if "dagger" in record:
        record["dagger_previous"] = [*record.get("dagger_previous", []), record.pop("dagger")]
        write_json(collection_path(partial), record)
    partial.rename(out)


def earlier_rollouts(record: dict[str, Any]) -> int:
    """Rollouts of the rounds before the current one (their seeds are not used again)."""
    return sum(len(r["rollouts"]) for r in record.get("dagger_previous", []))


def weights_sha256(checkpoint: Path) -> str:
    """Identity of a checkpoint's served weights (the same run copied or moved elsewhere has the same)."""
    import hashlib

    from filic.policy import checkpoint as ckpt

    return hashlib.sha256((ckpt.resolve(checkpoint) / ckpt.MODEL_FILE).read_bytes()).hexdigest()


def collect_dagger(out: Path, demos: Path, checkpoint: Path, episodes: int, seed: int, workers: int,
                   backend: str = "auto", action_steps: int = DEFAULT_ACTION_STEPS) -> dict[str, Any]:
    """Append ``episodes`` relabelled rollouts of ``checkpoint`` to a copy of ``demos`` at ``out`` (resumable).

    The rollouts run on the demonstrations' plant profile, estimator and inner loop, rendered as they were
    rendered; the policy executes ``action_steps`` targets of each chunk open loop, as ``filic eval`` does."""
    from filic.policy.inference import FilicPolicy
    from filic.teleop.collect import TASK_TEXT, open_writer, pool_results
    from filic.teleop.expert import EXPERT_VERSION

    # clear errors now (a bad checkpoint, action steps outside the chunk), and the ONNX export cached once
    policy = FilicPolicy.load(str(checkpoint), backend=backend, ensemble=False, action_steps=action_steps)
    if not (out / "meta" / "info.json").is_file():
        if not load_collection(demos).get("attempts"):
            raise FilicError(f"{demos} was not recorded by `filic collect` (no {collection_path(demos).name})")
        if out.exists() and any(out.iterdir()):
            raise FilicError(f"{out} exists and is not a dataset: choose another --out")
        if out.exists():
            out.rmdir()
        copy_demonstrations(demos, out)
    record = load_collection(out)
    if not record.get("attempts"):
        raise FilicError(f"{out} was not recorded by `filic collect` (no {collection_path(out).name})")
    profile, loop, expert = str(record.get("profile", "default")), LoopProtocol.of(record), ExpertProtocol.of(record)
    height, width = (int(x) for x in record["image_hw"])
    image_hw = (height, width)
    supersample = camera_supersample_of(policy.config.extra)
    if supersample != camera_supersample_of(record):
        raise FilicError(f"the checkpoint was trained on frames rendered with camera supersample {supersample}, "
                         f"{demos} with {camera_supersample_of(record)}")
    trained_fovy, fovy = wrist_fovy_of(policy.config.extra), wrist_fovy_of(record)
    if trained_fovy != fovy:
        raise FilicError(f"the checkpoint was trained on frames of a {trained_fovy:g} deg wrist camera, {demos} was "
                         f"recorded with {fovy:g} deg")
    if expert.version != EXPERT_VERSION:
        raise FilicError(f"{demos} was recorded by the scripted expert version {expert.version}, "
                         f"the rollouts would be labelled by version {EXPERT_VERSION} (it notices touch "
                         "differently): record the demonstrations again")
    differences = LoopProtocol.of(policy.config.extra).differences(loop)  # the rollouts run the recording's
    if differences:
        raise FilicError(f"the checkpoint was trained on a recording made {'; '.join(differences)} ({demos}'s): "
                         "the rollouts would run another loop than the demonstrations")
    writer = open_writer(out, image_hw, None)  # FilicError unless it holds `filic collect`'s features
    weights = weights_sha256(checkpoint)
    dagger = record.setdefault("dagger", {"checkpoint": str(checkpoint), "weights_sha256": weights,
                                          "demos": str(demos), "seed": seed, "action_steps": action_steps,
                                          "rollouts": []})
    if dagger.get("weights_sha256") != weights or int(dagger["seed"]) != seed:
        raise FilicError(f"{out} holds rollouts of {dagger['checkpoint']} (seed {dagger['seed']}), other weights "
                         "or another seed: choose another --out")
    had = int(dagger.get("action_steps", 1))  # rounds recorded before the setting executed every tick
    if had != action_steps:
        raise FilicError(f"{out} holds rollouts executed with --action-steps {had}: resume with the same value")
    dagger["rollouts"] = [r for r in dagger["rollouts"] if r["episode"] < writer.num_episodes]
    dagger["round"] = len(record.get("dagger_previous", [])) + 1
    done, first_seed = len(dagger["rollouts"]), seed + DAGGER_SEED + earlier_rollouts(record)
    t0 = time.perf_counter()
    previous = float(dagger.get("seconds") or 0.0)
    if done < episodes:
        jobs = [RolloutJob(str(checkpoint), i, first_seed + i, profile, backend, image_hw, loop.estimator,
                           loop.friction_compensation,
                           action_steps, expert.search, dict(expert.overrides) or None)
                for i in range(done, episodes)]
        bar = progress(pool_results(run_relabelled_rollout, jobs, workers), desc="dagger", total=len(jobs))
        try:
            for result in bar:
                for frame in result["frames"]:
                    writer.add_frame(frame)
                episode = writer.save_episode(task=TASK_TEXT, extra={
                    "corrective": None, "dagger_round": dagger["round"], "dagger_rollout": result["rollout"],
                    "policy_success": result["policy_success"], "hole_xy": result["hole_xy"],
                    "block_top_m": result["block_top_m"],
                    "events": [[name, int(step)] for name, step in result["events"]],
                })
                kept = {k: result[k] for k in ("rollout", "seed", "policy_success", "label_gap_mm_median")}
                dagger["rollouts"].append({**kept, "episode": episode, "steps": len(result["frames"])})
                dagger["seconds"] = previous + time.perf_counter() - t0
                _save(out, record)
        finally:
            writer.discard_episode()
            writer.finalize()
    else:
        writer.finalize()
    return record


def _save(out: Path, record: dict[str, Any]) -> None:
    """The record, its ``episodes`` still the demonstrations' count; rollouts are counted under ``dagger``."""
    rollouts = record["dagger"]["rollouts"]
    record["dagger"]["policy_success_rate"] = (sum(r["policy_success"] for r in rollouts) / len(rollouts)
                                               if rollouts else None)
    record["dagger"]["episodes"] = len(rollouts)
    write_json(collection_path(out), record)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="filic dagger", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, help="the policy to roll out (a run or checkpoint folder)")
    parser.add_argument("--demos", required=True, help="the data it was trained on: demonstrations, or an earlier "
                        "round's --out (copied to --out)")
    parser.add_argument("--out", required=True, help="new dataset: the demonstrations plus the relabelled rollouts")
    parser.add_argument("--episodes", type=int, default=50, help="relabelled rollouts to append")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=max(1, min(2, os.cpu_count() or 1)))
    parser.add_argument("--backend", default="auto", choices=["auto", "torch", "onnx"])
    parser.add_argument("--action-steps", type=int, default=DEFAULT_ACTION_STEPS, metavar="N",
                        help="the policy executes N targets of each chunk open loop, as filic eval --action-steps "
                             f"(default {DEFAULT_ACTION_STEPS})")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.workers < 1:
        raise FilicError("--episodes and --workers must be at least 1")
    for what, path in (("checkpoint", args.checkpoint), ("demonstrations", args.demos)):
        if not Path(path).exists():
            raise FilicError(f"{what} not found: {path}")
    out = Path(args.out)
    record = collect_dagger(out, Path(args.demos), Path(args.checkpoint), args.episodes, args.seed, args.workers,
                            args.backend, args.action_steps)
    d = record["dagger"]
    rate = d.get("policy_success_rate")
    earlier = f" and {earlier_rollouts(record)} earlier rollouts" if record.get("dagger_previous") else ""
    summary(f"dagger round {d['round']}: {d['episodes']} relabelled rollouts appended to {record['episodes']} "
            f"demonstrations{earlier} (policy "
            f"success in them {'n/a' if rate is None else f'{100 * rate:.0f}%'}, {d.get('seconds', 0):.0f} s) -> {out}")
    return 0

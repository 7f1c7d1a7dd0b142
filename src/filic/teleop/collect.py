"""``filic collect``: record peg-in-hole demonstrations as a LeRobotDataset v3.0.

Scripted (default): the force-guided expert of ``filic.teleop.expert``, the paper's mix of one third
single-shot insertions and two thirds with force-guided corrections (attempt i is single-shot when i % 3 == 0),
in parallel worker processes (deterministic: attempt i always uses seed + i, whatever the worker count).
Only successful attempts become episodes; ``meta/filic_collection.json`` keeps the count of every attempt.

Teleoperated (``--teleop keyboard|gamepad``): a person drives the TCP with vibro-haptic feedback; space starts and
stops an episode, backspace discards it (needs a display, and a gamepad for rumble).

Each episode is committed atomically. Interrupt at any time: completed episodes stay, and running the same
command again resumes where it stopped.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from filic.data.collection import (
    camera_supersample_of,
    check_protocol,
    check_protocol_flags,
    collection_path,
    load_collection,
    wrist_fovy_of,
)
from filic.data.protocol import LoopProtocol, add_loop_flags, loop_flags
from filic.errors import FilicError
from filic.outputs import progress, summary, write_json

if TYPE_CHECKING:
    from filic.data.lerobot import LeRobotDatasetWriter

TASK_TEXT = "insert the peg into the hole"
STATE_KEYS = {
    "observation.state": (3, ["x", "y", "z"]),
    "observation.effort": (6, [f"joint{i}" for i in range(1, 7)]),
    "observation.wrench": (6, ["fx", "fy", "fz", "tx", "ty", "tz"]),
    "observation.wrench_true": (6, ["fx", "fy", "fz", "tx", "ty", "tz"]),
    "observation.joint_pos": (6, [f"joint{i}" for i in range(1, 7)]),
    "observation.joint_vel": (6, [f"joint{i}" for i in range(1, 7)]),
    "action": (3, ["x", "y", "z"]),
}
CAMERA_KEYS = ("observation.images.eye_arm", "observation.images.eye_side")


def dataset_features(image_hw: tuple[int, int]) -> dict[str, dict[str, Any]]:
    """The dataset's feature spec: EE position, joint torque, estimated and true wrench, cameras, action."""
    feats: dict[str, dict[str, Any]] = {
        key: {"dtype": "float32", "shape": [dim], "names": names} for key, (dim, names) in STATE_KEYS.items()
    }
    for key in CAMERA_KEYS:
        feats[key] = {"dtype": "video", "shape": [image_hw[0], image_hw[1], 3],
                      "names": ["height", "width", "channels"]}
    return feats


def recorded_frame(obs: dict[str, Any], action: np.ndarray) -> dict[str, Any]:
    """One dataset frame: the observation's recorded keys and ``action`` (the commanded target, m, world)."""
    frame = {k: obs[k] for k in (*STATE_KEYS, *CAMERA_KEYS) if k != "action"}
    frame["action"] = np.asarray(action, dtype=np.float32)
    return frame


@dataclass(frozen=True)
class CollectJob:
    """One expert attempt (picklable, for worker processes)."""

    attempt: int
    seed: int
    corrective: bool
    image_hw: tuple[int, int]
    profile: str
    loop: LoopProtocol
    command_noise_m: float = 0.0
    expert_search: str = "direct"
    expert_overrides: dict[str, Any] | None = None  # filic collect --expert-set (ExpertConfig field: value)
    command_noise_tau_s: float = 0.0  # DART's time constant (play_expert_episode); 0: a new draw each tick


_ENV: Any = None


def _worker_env(job: CollectJob) -> Any:
    global _ENV
    from filic.sim.env import EnvConfig, PegInHoleEnv

    cfg = EnvConfig(profile=job.profile, image_hw=job.image_hw, **job.loop.env_settings())
    if _ENV is None or _ENV.cfg != cfg:
        _ENV = PegInHoleEnv(cfg)
    return _ENV


def corrective_attempt(attempt: int) -> bool:
    """Two attempts in three demonstrate force-guided corrections (the paper's mix), the rest go straight in."""
    return attempt % 3 != 0


def play_expert_episode(env: Any, obs: dict[str, Any], seed: int, corrective: bool, command_noise_m: float,
                        on_action: Callable[[dict[str, Any], np.ndarray], None] | None = None,
                        expert_search: str = "direct",
                        expert_overrides: dict[str, Any] | None = None,
                        command_noise_tau_s: float = 0.0) -> tuple[bool, dict[str, Any], Any]:
    """The scripted expert's episode as ``filic collect`` records it, from ``env`` just reset to ``seed`` (first
    observation ``obs``): DART noise of std ``command_noise_m`` (m, per axis) on the executed command, a new draw
    each policy tick, or with ``command_noise_tau_s`` > 0 a first-order (Ornstein-Uhlenbeck) process of that time
    constant (s) and the same std, so that the command wanders instead of jumping every tick;
    ``on_action(obs, action)`` sees each observation with the expert's command before it is executed;
    ``expert_search`` is ``ExpertConfig.search``, ``expert_overrides`` its other settings changed (``filic collect
    --expert-set``). Returns (success, the last step's info, the expert)."""
    from filic.teleop.expert import ScriptedExpert, expert_config

    expert = ScriptedExpert(env.task, corrective, np.random.default_rng(seed + 7_919),
                            expert_config(expert_search, expert_overrides))
    noise = np.random.default_rng(seed + 104_729)
    tick_s = 1.0 / env.loop.cfg.outer_hz  # one expert command per outer tick
    keep = float(np.exp(-tick_s / command_noise_tau_s)) if command_noise_tau_s > 0 else 0.0
    offset = noise.normal(0.0, command_noise_m, 3) if command_noise_m > 0 else np.zeros(3)
    info: dict[str, Any] = {"hole_xy": env.task.hole_xy.copy()}
    for tick in range(env.cfg.task.max_steps):
        action = expert.act(obs["observation.state"], obs["observation.wrench"])
        if on_action is not None:
            on_action(obs, action)
        if command_noise_m > 0 and tick > 0:  # the first tick's draw is the stationary one above
            offset = keep * offset + np.sqrt(1.0 - keep * keep) * noise.normal(0.0, command_noise_m, 3)
        executed = action + offset if command_noise_m > 0 else action
        obs, _, terminated, truncated, info = env.step(executed)
        if terminated or truncated:
            return bool(info["success"]), info, expert
    return False, info, expert


def run_expert_attempt(job: CollectJob) -> dict[str, Any]:
    """Run one expert episode; returns its frames and outcome."""
    env = _worker_env(job)
    obs, start = env.reset(seed=job.seed)
    frames: list[dict[str, Any]] = []
    success, info, expert = play_expert_episode(env, obs, job.seed, job.corrective, job.command_noise_m,
                                                lambda o, a: frames.append(recorded_frame(o, a)), job.expert_search,
                                                job.expert_overrides, job.command_noise_tau_s)
    return {
        "attempt": job.attempt,
        "success": success,
        "corrective": job.corrective,
        "frames": frames,
        "events": expert.events,
        "hole_xy": [float(x) for x in info["hole_xy"]],
        "block_top_m": float(env.task.block_top),
        "payload_kg": float(env.task.payload_kg),
        "tare_load_kg": float(start["tare_load_kg"]),
    }


def _check_camera_model(root: Path, record: dict[str, Any], supersample: int, wrist_fovy_deg: float) -> None:
    """FilicError when resuming a recording made with another camera model than ``supersample`` samples per
    pixel and a wrist camera of ``wrist_fovy_deg`` (deg, vertical)."""
    if record["attempts"] and camera_supersample_of(record) != supersample:
        raise FilicError(f"{root} was recorded with camera supersample {camera_supersample_of(record)}, "
                         f"this version renders with {supersample}: record into a new folder")
    if record["attempts"] and wrist_fovy_of(record) != wrist_fovy_deg:
        raise FilicError(f"{root} was recorded with a wrist camera of {wrist_fovy_of(record):g} deg field of view, "
                         f"the robot file's is {wrist_fovy_deg:g} deg: record into a new folder")


def _save_collection(root: Path, record: dict[str, Any], seconds: float) -> None:
    attempts = record["attempts"]
    saved = [a for a in attempts if a["saved"]]
    record.update(
        episodes=len(saved),
        attempts_total=len(attempts),
        expert_success_rate=(sum(a["success"] for a in attempts) / len(attempts)) if attempts else None,
        corrective_episodes=sum(a["corrective"] for a in saved),
        single_shot_episodes=sum(not a["corrective"] for a in saved),
        seconds=seconds,
    )
    write_json(collection_path(root), record)


def pool_results(fn: Callable[[Any], dict[str, Any]], jobs: Sequence[Any], workers: int) -> Iterator[dict[str, Any]]:
    """``fn(job)`` for every job, in order, in ``workers`` spawned processes (in this one when 1)."""
    if workers <= 1:
        for job in jobs:
            yield fn(job)
        return
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers) as pool:
        try:
            yield from pool.imap(fn, jobs, chunksize=1)
        except BaseException:
            pool.terminate()
            raise


def open_writer(root: Path, image_hw: tuple[int, int], video: str | None,
                robot_type: str = "airbot_play") -> LeRobotDatasetWriter:
    """Resume the dataset at ``root`` (same features, same video quality) or create it there.

    ``video``: ``compact`` (the default for a new dataset) or ``lossless`` (``filic.data.video``); None on a
    resumed dataset goes on as it was recorded."""
    from filic.data.lerobot import LeRobotDatasetWriter
    from filic.data.video import video_config

    if not (root / "meta" / "info.json").exists():
        return LeRobotDatasetWriter.create(root, fps=25, features=dataset_features(image_hw), robot_type=robot_type,
                                           use_videos=True, video=video_config(video or "compact"))
    writer = LeRobotDatasetWriter.resume(root)
    want = dataset_features(image_hw)
    have = {k: list(v["shape"]) for k, v in writer.features.items() if k in want}
    if have != {k: v["shape"] for k, v in want.items()}:
        raise FilicError(f"{root} holds a dataset with other features (image size?): {have}")
    if video is not None and video != writer.video_quality:
        raise FilicError(
            f"{root} was recorded with {writer.video_quality} video, not {video}: record into a new folder"
        )
    return writer


def collect_scripted(root: Path, episodes: int, seed: int, workers: int, image_hw: tuple[int, int],
                     profile: str, loop: LoopProtocol, max_attempt_factor: float = 1.5,
                     video: str | None = None, command_noise_m: float = 0.0, expert_search: str = "direct",
                     expert_overrides: dict[str, Any] | None = None,
                     command_noise_tau_s: float = 0.0) -> dict[str, Any]:
    """Record ``episodes`` successful expert demonstrations into ``root`` (resuming if it exists).

    ``loop``: the environment's inner loop, estimator and task draws (``filic.data.protocol.LoopProtocol``), kept in
    the record so that training and evaluation run them the same way. Each episode's payload (kg) and the load the
    estimator's tare identified (kg) go into its metadata when the protocol draws a payload or tares the load.
    ``command_noise_m`` > 0: DART (Laskey et al. 2017). The robot executes the expert's command plus Gaussian
    noise of this std (m, per axis, per tick, world frame); the recorded ``action`` stays the expert's command.
    The joint torque then shows the lead of a command that is not the label, so a policy cannot just copy it.
    ``command_noise_tau_s`` > 0: that noise a first-order process of this time constant (s), kept in the record.
    ``expert_search``: how the expert searches on the face (``filic.teleop.expert.EXPERT_SEARCHES``), kept in the
    record. ``expert_overrides``: scripted-expert settings changed from ``ExpertConfig``'s defaults (field: value,
    ``--expert-set``), kept in the record."""
    from filic.sim.env import EnvConfig, wrist_fovy_of_robot
    from filic.teleop.expert import EXPERT_VERSION, expert_config

    config = expert_config(expert_search, expert_overrides)  # unknown fields and bad values: one line, now
    overrides = {k: getattr(config, k) for k in (expert_overrides or {})}

    t0 = time.perf_counter()
    writer = open_writer(root, image_hw, video)
    record = load_collection(root)
    supersample, fovy = EnvConfig().camera_supersample, wrist_fovy_of_robot(EnvConfig().robot)
    _check_camera_model(root, record, supersample, fovy)
    record["attempts"] = [a for a in record["attempts"] if a["saved"] is False or a["episode"] < writer.num_episodes]
    previous_seconds = float(record.get("seconds") or 0.0)
    check_protocol(root, record, loop, command_noise_m, EXPERT_VERSION, expert_search, overrides, command_noise_tau_s)
    record.update(task="peg_in_hole", seed=seed, profile=profile, image_hw=list(image_hw),
                  camera_supersample=supersample, wrist_fovy_deg=fovy, video=writer.video_quality,
                  command_noise_m=command_noise_m, expert_version=EXPERT_VERSION, **loop.to_record())
    if command_noise_tau_s:  # absent: a new draw each tick (records from before the setting read the same)
        record["command_noise_tau_s"] = command_noise_tau_s
    if expert_search != "direct":  # absent: the direct search (records from before the setting read the same)
        record["expert_search"] = expert_search
    if overrides:  # absent: ExpertConfig's defaults (records from before the setting read the same)
        record["expert_overrides"] = {k: list(v) if isinstance(v, tuple) else v for k, v in overrides.items()}
    next_attempt = 1 + max((a["attempt"] for a in record["attempts"]), default=-1)
    max_attempts = int(np.ceil(episodes * max_attempt_factor)) + 3
    remaining = episodes - writer.num_episodes
    if remaining <= 0:
        writer.finalize()
        return record
    jobs = [CollectJob(a, seed + a, corrective_attempt(a), image_hw, profile, loop, command_noise_m, expert_search,
                       overrides or None, command_noise_tau_s)
            for a in range(next_attempt, max_attempts)]
    bar = progress(range(remaining), desc="collect", total=remaining)
    bar_iter = iter(bar)
    try:
        for result in pool_results(run_expert_attempt, jobs, workers):
            saved = False
            episode = None
            if result["success"]:
                for frame in result["frames"]:
                    writer.add_frame(frame)
                episode = writer.save_episode(task=TASK_TEXT, extra={
                    "corrective": result["corrective"], "attempt": result["attempt"],
                    "events": [[name, int(step)] for name, step in result["events"]],
                    "hole_xy": result["hole_xy"], "block_top_m": result["block_top_m"],
                    **({"payload_kg": result["payload_kg"]} if loop.payload_kg else {}),
                    **({"tare_load_kg": result["tare_load_kg"]} if loop.tare_load else {}),
                })
                saved = True
                next(bar_iter, None)
            record["attempts"].append({"attempt": result["attempt"], "success": result["success"],
                                       "corrective": result["corrective"], "saved": saved, "episode": episode,
                                       "steps": len(result["frames"])})
            _save_collection(root, record, previous_seconds + time.perf_counter() - t0)
            if writer.num_episodes >= episodes:
                break
    finally:
        writer.discard_episode()
        writer.finalize()
    if writer.num_episodes < episodes:
        raise FilicError(f"the expert succeeded only {writer.num_episodes} times in {max_attempts} attempts")
    return record


def collect_teleop(root: Path, episodes: int, device_name: str, image_hw: tuple[int, int], profile: str,
                   estimator: str, seed: int, video: str | None = None,
                   friction_compensation: float = 0.0) -> dict[str, Any]:
    """Record demonstrations driven by a person (keyboard or gamepad) with vibro-haptic feedback."""
    from filic.sim.env import EnvConfig, PegInHoleEnv
    from filic.teleop.devices import make_device
    from filic.teleop.haptics import FakeHapticDevice, HapticMap, PygameRumble
    from filic.teleop.teleop_source import TeleopSource

    device = make_device(device_name)  # FilicError without a display / joystick
    haptic: Any = FakeHapticDevice()
    if device_name == "gamepad":
        try:
            haptic = PygameRumble(getattr(device, "joystick", None))
        except FilicError as exc:  # a pad without rumble still drives the arm
            print(f"filic: no rumble ({exc}); haptic feedback off", flush=True)
    env = PegInHoleEnv(EnvConfig(profile=profile, estimator=estimator, image_hw=image_hw,
                                 friction_compensation=friction_compensation))
    viewer = _contact_viewer(env)
    writer = open_writer(root, image_hw, video)
    record = load_collection(root)
    _check_camera_model(root, record, env.cfg.camera_supersample, env.wrist_fovy_deg)
    loop = LoopProtocol(estimator=estimator, friction_compensation=friction_compensation)
    check_protocol(root, record, loop, expert_search="direct", expert_overrides={})
    record["camera_supersample"] = env.cfg.camera_supersample
    record["wrist_fovy_deg"] = env.wrist_fovy_deg
    record.update(loop.to_record())
    record["video"] = writer.video_quality
    t0 = time.perf_counter()
    try:
        while writer.num_episodes < episodes:
            obs, info = env.reset(seed=seed + writer.num_episodes)
            source = TeleopSource(device, HapticMap(), haptic)
            for _ in range(env.cfg.task.max_steps):
                target = source.next_target(env.last_obs)
                if source.quit_requested:
                    return record
                action = np.asarray(env.last_obs.target if target is None else target.position, dtype=float)
                if source.recording:
                    writer.add_frame(recorded_frame(obs, action))
                obs, _, terminated, truncated, info = env.step(action)
                if viewer is not None and viewer.is_running():
                    viewer.sync()
                if terminated or truncated or source.discard_requested:
                    break
            success = bool(info.get("success"))
            saved = False
            if success and writer.buffered_frames and not source.discard_requested:
                writer.save_episode(task=TASK_TEXT, extra={"corrective": None, "teleop": device_name})
                saved = True
            else:
                writer.discard_episode()
            record["attempts"].append({"attempt": len(record["attempts"]), "success": success, "corrective": False,
                                       "saved": saved, "episode": writer.num_episodes - 1 if saved else None})
            _save_collection(root, record, time.perf_counter() - t0)
    finally:
        writer.discard_episode()
        writer.finalize()
        env.close()
        if viewer is not None:
            viewer.close()
    return record


def _contact_viewer(env: Any) -> Any:
    """MuJoCo's passive viewer with contact-force arrows (paper Fig. 6), where a display exists."""
    import os

    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        return None
    try:
        import mujoco.viewer

        from filic.teleop.overlay import show_contact_forces

        viewer = mujoco.viewer.launch_passive(env.plant.model, env.plant.data)
        show_contact_forces(viewer)
        return viewer
    except Exception as exc:  # the recording works without the 3-D view
        print(f"filic: no MuJoCo viewer ({exc}); recording without the contact-force view", flush=True)
        return None


def main(argv: list[str]) -> int:
    from filic.data.video import VIDEO_QUALITIES
    from filic.teleop.expert import EXPERT_SEARCHES

    parser = argparse.ArgumentParser(prog="filic collect", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="peg_in_hole", choices=["peg_in_hole"])
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--out", required=True, help="dataset folder (resumed if it exists)")
    parser.add_argument("--teleop", choices=["keyboard", "gamepad"], default=None)
    parser.add_argument("--workers", type=int, default=max(1, min(2, mp.cpu_count())))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--image-size", default="96x128", help="camera HxW (the paper preset uses 240x320)")
    parser.add_argument("--profile", default="default")
    parser.add_argument("--video", choices=list(VIDEO_QUALITIES), default=None,
                        help="camera streams: compact (default for a new dataset; H.264 crf 20, 4:2:0) or lossless "
                        "(crf 0, 4:4:4, about 4x larger); a resumed dataset keeps its own")
    parser.add_argument("--command-noise-mm", type=float, default=0.0,
                        help="DART: execute the expert's command plus Gaussian noise of this std (mm, per axis and "
                        "tick); the recorded action stays the expert's command (scripted expert only)")
    parser.add_argument("--command-noise-tau-s", type=float, default=0.0, metavar="S",
                        help="DART's noise as a first-order process of this time constant (s), the same std: the "
                        "executed command wanders off the expert's instead of jumping every tick, and the quasi-static "
                        "estimate reads less of the arm's inertia as force (beyond DART; default 0: a new draw each "
                        "tick; scripted expert only)")
    parser.add_argument("--expert-search", choices=list(EXPERT_SEARCHES), default="direct",
                        help="how the scripted expert searches once the peg lands on the face: 'direct' slides "
                        "towards the hole it sees (the paper's correction), 'spiral' searches blind around where it "
                        "touched, its first step towards +x, 'spiral_random' the same from a random direction each "
                        "search; both beyond the paper (scripted expert only)")
    add_loop_flags(parser)
    parser.add_argument("--expert-set", action="append", default=[], metavar="FIELD=JSON",
                        help="a scripted-expert setting (filic.teleop.expert.ExpertConfig, repeatable), e.g. "
                        "landing_speed=0.005 to land the peg at 5 mm/s instead of descending at 2 cm/s onto the "
                        "face (beyond the paper); kept in the record (scripted expert only)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        raise FilicError("--episodes must be at least 1")
    check_protocol_flags(args.command_noise_mm, args.command_noise_tau_s)
    loop = LoopProtocol(**loop_flags(args))
    scripted_only = [flag for flag, given in (("--command-noise-mm", args.command_noise_mm),
                                              ("--command-noise-tau-s", args.command_noise_tau_s),
                                              ("--expert-search", args.expert_search != "direct"),
                                              ("--expert-set", args.expert_set))
                     if given] + loop.scripted_only_flags()
    if scripted_only and args.teleop:
        raise FilicError(f"teleoperation records the paper's task and loop: {scripted_only[0]} is for the scripted "
                         "expert only")
    from filic.settings import parse_set, parse_size
    from filic.teleop.expert import expert_config

    expert_overrides = parse_set(args.expert_set, "--expert-set")
    expert_config(args.expert_search, expert_overrides)  # unknown fields and bad values: one line, before anything
    if args.workers < 1:
        raise FilicError("--workers must be at least 1")
    from filic.sim.profiles import get_profile

    get_profile(args.profile)
    image_hw = parse_size(args.image_size, "--image-size", even=True)
    root = Path(args.out)
    root.mkdir(parents=True, exist_ok=True)
    if args.teleop:
        record = collect_teleop(root, args.episodes, args.teleop, image_hw, args.profile, loop.estimator, args.seed,
                                args.video, loop.friction_compensation)
    else:
        record = collect_scripted(root, args.episodes, args.seed, args.workers, image_hw, args.profile, loop,
                                  video=args.video, command_noise_m=args.command_noise_mm / 1000,
                                  expert_search=args.expert_search, expert_overrides=expert_overrides,
                                  command_noise_tau_s=args.command_noise_tau_s)
    size_mb = sum(p.stat().st_size for p in root.rglob("*") if p.is_file() and ".cache" not in p.parts) / 1e6
    record["dataset_size_mb"] = size_mb
    write_json(collection_path(root), record)
    rate = record.get("expert_success_rate")
    summary(f"collect: {record.get('episodes')} episodes ({record.get('corrective_episodes')} corrective, "
            f"{record.get('single_shot_episodes')} single-shot), expert success "
            f"{'n/a' if rate is None else f'{100 * rate:.1f}%'}, {record.get('seconds', 0):.0f} s, "
            f"{size_mb:.1f} MB -> {root}")
    return 0




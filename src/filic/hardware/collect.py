"""``filic hardware collect``: record teleoperated demonstrations on an arm as a LeRobotDataset v3.0.

The recording side of ``filic hardware run``: the same cameras, the same inner loop in its own thread, the same
start move, and a person at a teleoperation device (keyboard, gamepad, 3D mouse) with vibro-haptic feedback of the
estimated force (``filic.teleop.teleop_source.TeleopSource``). Each 40 ms the device's velocity becomes the TCP
target, and while recording, the tick's observation, frames and target become one dataset frame in the layout of
``filic collect``. ``filic train`` then trains on it, and ``filic hardware run`` runs what it trained.

The device's buttons run the session:
- **record** starts an episode; pressed again it ends and saves it;
- **discard** drops the episode being recorded;
- **quit** ends the session (an episode being recorded is dropped; the saved ones stay).

An episode also ends and is saved at ``--max-seconds``. A camera whose frames go stale while recording drops the
episode (a frame held over would be garbage in the data); the operator drives on, seeing the arm. Nothing saved is
lost: every saved episode is complete on disk, an interrupted session (Ctrl-C, an error) keeps them, and the same
``--out`` resumes the dataset (it must have been recorded with the same loop, image size, source and arm).

The inner loop is the paper's unless the loop flags say otherwise (``filic collect``'s: estimator, friction
feed-forward, compliance decoupling, load tare and feed-forward); the friction feed-forward needs the arm's
``--calibration`` (``filic hardware calibrate``). Each episode starts as in ``filic collect``: the arm holds still
while the estimator tares again, then recording begins (``--no-tare-each-episode``: at once). The record
(``meta/filic_collection.json``) keeps the loop, so that training and ``hardware run`` use it.

``--sim`` records on the simulated peg-in-hole behind a virtual CAN bus, cameras rendered from the plant; the
true wrench is recorded beside the estimate, and each episode notes whether the peg went in.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np

from filic.errors import FilicError
from filic.outputs import progress_bar, summary

DEVICES = ("keyboard", "gamepad", "spacemouse")
SOURCE_HARDWARE, SOURCE_SIM = "hardware", "hardware_sim"  # the record's ``source``: never mixed in one dataset


def _make_device(name: str) -> Any:
    """The teleoperation device (a module attribute, so that a test can put a scripted one in)."""
    from filic.teleop.devices import make_device

    return make_device(name)


def build_parser() -> argparse.ArgumentParser:
    from filic.data.protocol import add_loop_flags
    from filic.hardware.bringup import add_arm_arguments
    from filic.hardware.cameras import add_camera_arguments

    parser = argparse.ArgumentParser(prog="filic hardware collect", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="the dataset folder (created, or resumed when it exists)")
    add_arm_arguments(parser)
    add_camera_arguments(parser, "a camera to record, eye_arm and eye_side: a V4L2 device (/dev/videoN) or a video "
                         "file (required on hardware; with --sim they replace the rendered frames)",
                         "the episode being recorded is dropped")
    parser.add_argument("--device", default="gamepad", choices=DEVICES,
                        help="the teleoperation device (default gamepad, with rumble where it has it)")
    parser.add_argument("--episodes", type=int, default=10, help="episodes to save in this session (default 10)")
    parser.add_argument("--max-seconds", type=float, default=30.0,
                        help="an episode ends and is saved after this long (s, default 30)")
    parser.add_argument("--image-size", default="96x128",
                        help="the recorded frames' HxW (default 96x128, the cpu preset's; the paper's is 240x320)")
    parser.add_argument("--video", default=None, choices=["compact", "lossless"],
                        help="video quality of a new dataset (default compact); a resumed dataset keeps its own")
    parser.add_argument("--calibration", default=None, metavar="FILE",
                        help="the arm's estimator calibration (filic hardware calibrate); needed for "
                             "--friction-compensation")
    parser.add_argument("--speed-mm-s", type=float, default=30.0,
                        help="the teleoperated TCP's full speed (mm/s, default 30; slow mode a quarter)")
    parser.add_argument("--start-tcp", default=None, metavar="X,Y,Z",
                        help="the pose (m, base frame) to move to when the session starts (default the task's)")
    parser.add_argument("--start-speed-mm-s", type=float, default=30.0, help="how fast (mm/s, default 30)")
    parser.add_argument("--no-tare-each-episode", action="store_true",
                        help="record at once when record is pressed; by default the arm first holds still while the "
                             "estimator tares (the load tare's 1 s hold, or a few ticks), as every episode of filic "
                             "collect starts")
    parser.add_argument("--seed", type=int, default=0, help="--sim only: the task's draws (hole, block, payload)")
    add_loop_flags(parser)
    return parser


def _check(args: argparse.Namespace) -> Any:
    """One-line errors for the arguments; returns the loop protocol."""
    from filic.data.protocol import LoopProtocol, loop_flags
    from filic.hardware.bringup import check_arm_arguments, check_seconds
    from filic.hardware.cameras import parse_camera
    from filic.hardware.run_policy import parse_tcp
    from filic.settings import parse_size

    check_seconds(args.max_seconds, "--max-seconds")
    check_arm_arguments(args)
    if not 1 <= args.episodes <= 10_000:
        raise FilicError(f"--episodes must be 1..10000, got {args.episodes}")
    if not args.sim and args.seed != 0:
        raise FilicError("--seed is for the simulated arm: add --sim")
    if not args.sim and not args.camera:
        raise FilicError("recording on hardware needs the cameras: --camera eye_arm=/dev/videoN --camera "
                         "eye_side=/dev/videoM")
    names = sorted(parse_camera(c)[0] for c in args.camera)
    if args.camera and names != ["eye_arm", "eye_side"]:
        raise FilicError(f"the dataset records the cameras eye_arm and eye_side; --camera gave {', '.join(names)}")
    for name, lo, hi in (("max_frame_age_ms", 1.0, 10_000.0), ("camera_fps", 1.0, 240.0), ("speed_mm_s", 1.0, 200.0),
                         ("start_speed_mm_s", 1.0, 200.0)):
        value = getattr(args, name)
        if not (np.isfinite(value) and lo <= value <= hi):
            raise FilicError(f"--{name.replace('_', '-')} must be in {lo:g}..{hi:g}, got {value:g}")
    args.camera_size = parse_size(args.camera_size, "--camera-size", layout="WxH")
    args.image_hw = parse_size(args.image_size, "--image-size", even=True)
    args.start_tcp = None if args.start_tcp is None else parse_tcp(args.start_tcp)
    loop = LoopProtocol(**loop_flags(args))
    task_only = loop.scripted_only_flags()
    if task_only:
        raise FilicError(f"{task_only[0]} draws the simulated task per episode: not for a teleoperated recording")
    if loop.friction_compensation > 0 and args.calibration is None:
        raise FilicError("--friction-compensation needs the arm's friction model: add --calibration FILE "
                         "(filic hardware calibrate)")
    return loop


def _resized(frames: dict[str, np.ndarray], image_hw: tuple[int, int]) -> dict[str, np.ndarray]:
    """Camera frames at the dataset's size, resized as the policy resizes what it reads (bilinear, antialiased)."""
    import torch

    from filic.policy.preprocess import resize_chw

    out = {}
    for key, frame in frames.items():
        chw = torch.from_numpy(np.ascontiguousarray(frame)).permute(2, 0, 1)
        out[key] = resize_chw(chw, image_hw).permute(1, 2, 0).contiguous().numpy()
    return out


def _open_recording(root: Path, args: argparse.Namespace, loop: Any, source: str,
                    robot_type: str) -> tuple[Any, dict[str, Any]]:
    """The dataset writer (new or resumed) and its record, refusing a dataset recorded another way."""
    from filic.data.collection import check_protocol, load_collection
    from filic.teleop.collect import open_writer

    record = load_collection(root)
    if record["attempts"] and record.get("source") != source:
        raise FilicError(f"{root} was recorded by {record.get('source') or 'filic collect'}, not {source}: record "
                         "into a new folder")
    if record["attempts"] and record.get("robot", robot_type) != robot_type:
        raise FilicError(f"{root} was recorded on {record['robot']}, not {robot_type}: record into a new folder")
    check_protocol(root, record, loop)
    writer = open_writer(root, args.image_hw, args.video, robot_type)
    record.update(source=source, robot=robot_type, image_hw=list(args.image_hw), video=writer.video_quality,
                  **loop.to_record())
    return writer, record


def collect(args: argparse.Namespace, loop: Any) -> dict[str, Any]:
    """Run the session (the module's docstring); returns the record (also written after every episode)."""
    from filic.control.loop_thread import LoopThread
    from filic.control.runtime import ControlLoop
    from filic.control.safety import SafetyConfig
    from filic.data.collection import collection_path
    from filic.estimation.calibration import EstimatorCalibration
    from filic.hardware.bringup import loop_figures, open_arm, track_hold
    from filic.hardware.cameras import CameraSet, StaleFrame, parse_camera
    from filic.hardware.run_policy import move_to
    from filic.hardware.sim_scene import SimScene
    from filic.outputs import write_json
    from filic.robots.config import RobotConfig
    from filic.sim.env import EnvConfig, loop_config_of, loop_observation, start_joints
    from filic.sim.tasks.peg_in_hole import PegInHoleConfig
    from filic.teleop.collect import TASK_TEXT, recorded_frame
    from filic.teleop.haptics import FakeHapticDevice, HapticMap, PygameRumble
    from filic.teleop.teleop_source import TeleopSource

    root = Path(args.out)
    config = RobotConfig.load(args.robot)
    calibration = (None if args.calibration is None
                   else EstimatorCalibration.from_json(args.calibration, config.n_joints))
    device = _make_device(args.device)  # FilicError without a display / joystick: before anything is written
    root.mkdir(parents=True, exist_ok=True)
    writer, record = _open_recording(root, args, loop, SOURCE_SIM if args.sim else SOURCE_HARDWARE, config.name)
    record["cameras"] = dict(parse_camera(c) for c in args.camera) or "rendered"
    haptic: Any = FakeHapticDevice()
    if args.device == "gamepad":
        try:
            haptic = PygameRumble(getattr(device, "joystick", None))
        except FilicError as exc:  # a pad without rumble still drives the arm
            print(f"filic: no rumble ({exc}); haptic feedback off", flush=True)
    teleop = TeleopSource(device, HapticMap(), haptic, speed_m_s=args.speed_mm_s / 1e3)
    fps = 25
    period = 1.0 / fps
    saved_now = 0
    seconds_before = float(record.get("seconds") or 0.0)  # the recording time of earlier sessions
    t_session = time.perf_counter()
    with ExitStack() as stack:
        stack.callback(writer.finalize)
        stack.callback(writer.discard_episode)  # an episode not saved yet is not complete: it goes first
        stack.callback(teleop.close)
        cameras = None
        if args.camera:
            cameras = stack.enter_context(CameraSet(args.camera, args.camera_size, args.camera_fps,
                                                    args.max_frame_age_ms / 1e3))
        scene = None
        if args.sim:
            env_config = EnvConfig(profile=args.profile, image_hw=args.image_hw, render=not args.camera,
                                   **loop.env_settings())
            scene = SimScene(env_config, args.seed, stack)
        robot = open_arm(config, args, stack, scene.bank if scene is not None else None)
        if scene is not None and calibration is None:
            base = scene.loop_config  # the plant's own calibration, as filic collect records with
        else:
            base = loop_config_of(EnvConfig(**loop.env_settings(), render=False), calibration)
        cfg = dataclasses.replace(base, clock="wall", ground_truth=False,
                                  safety=SafetyConfig(force_limit_n=args.force_limit_n))
        thread = stack.enter_context(LoopThread(ControlLoop(config, robot, cfg)))
        start = args.start_tcp if args.start_tcp is not None else np.array(PegInHoleConfig().start_tcp_m)
        _, start_rot = thread.loop.ik.forward(start_joints(config, start))
        thread.start()
        record["start_move_s"] = move_to(thread, start, start_rot, args.start_speed_mm_s / 1e3, period)
        holds: list[tuple[float, str]] = []
        bar = progress_bar(args.episodes, "episodes")
        stack.callback(bar.close)
        # idle -> (settle -> tare ->) record -> idle: before each episode the arm holds still and the estimator tares,
        # as every episode of filic collect starts
        phase, inserted, settle_left, tared = "idle", False, 0, False
        hold_at: Any = None
        settle_outer = max(1, -(-thread.loop.cfg.settle() // thread.loop.ticks_per_outer))
        deadline = time.perf_counter()
        print("filic: press record to start an episode, record again to save it, discard to drop it, quit to end",
              flush=True)
        work_ms: list[float] = []
        late = 0
        t_loop = time.perf_counter()
        while saved_now < args.episodes:
            t_tick = time.perf_counter()
            obs = thread.observe()
            target = teleop.next_target(obs)
            # the operator drives whatever the cameras do (they see the arm themselves); still while it tares
            thread.submit(hold_at if phase in ("settle", "tare") else target)
            recording = phase == "record"
            end = ""
            for event in teleop.pop_events():
                if event == "start" and phase == "idle":
                    inserted, tared = False, False
                    if args.no_tare_each_episode:
                        phase, recording = "record", True  # this tick is the episode's first
                    else:
                        phase, settle_left, hold_at = "settle", settle_outer, target
                elif event in ("stop", "discard", "quit") and phase in ("settle", "tare"):
                    phase = "idle"  # given up before anything was recorded
                elif event == "stop" and recording:
                    end = "saved"
                elif event in ("discard", "quit") and recording:
                    end = "discarded"
                if event == "quit":
                    end = end or "quit"
            if phase == "settle":
                settle_left -= 1
                if settle_left <= 0:
                    thread.request_tare()
                    phase = "tare"
            elif phase == "tare" and not thread.tare_pending:
                phase, tared = "record", thread.loop.tare_error is None
                if not tared:
                    print(f"filic: the tare was refused, the previous one stays ({thread.loop.tare_error})", flush=True)
                teleop.reset()  # the target starts again from the measured TCP: no jump for a stick moved meanwhile
            if recording and not end:  # the frames only while recording: rendering a sim scene takes most of a tick
                frames: dict[str, np.ndarray] = {}
                truth = np.zeros(6)
                try:
                    if scene is not None:
                        frames, now_in, truth = scene.observe(render=cameras is None)
                        inserted = inserted or now_in
                    if cameras is not None:
                        frames = _resized(cameras.frames(), args.image_hw)
                except StaleFrame as exc:
                    end = "camera stale"
                    print(f"filic: episode dropped: {exc}", flush=True)
                else:
                    observation = {**loop_observation(obs), **frames}
                    if scene is not None:
                        observation["observation.wrench_true"] = truth.astype(np.float32)
                    writer.add_frame(recorded_frame(observation, target.position))
                    if writer.buffered_frames >= round(args.max_seconds * fps):
                        end = "saved"
            if recording and end:
                length = writer.buffered_frames
                keep = end == "saved" and length > 0
                if keep:
                    extra = {"teleop": args.device, "source": record["source"]}
                    if scene is not None:
                        extra["inserted"] = bool(inserted)
                    writer.save_episode(task=TASK_TEXT, extra=extra)
                    saved_now += 1
                    bar.update()
                else:
                    writer.discard_episode()
                record["attempts"].append({"attempt": len(record["attempts"]), "saved": keep, "frames": length,
                                           "ended": end, "tared": tared,
                                           "episode": writer.num_episodes - 1 if keep else None,
                                           **({"inserted": bool(inserted)} if scene is not None else {})})
                record.update(episodes=writer.num_episodes, seconds=seconds_before + time.perf_counter() - t_session)
                write_json(collection_path(root), record)
                phase = "idle"
                teleop.recording = False  # an episode ended here (time, camera): the next press starts one
            if end == "quit" or teleop.quit_requested:
                break
            state = {"idle": "idle", "settle": "hold still", "tare": "taring", "record": "recording"}[phase]
            bar.set_postfix_str(f"{state} {writer.buffered_frames / fps:.1f} s, {track_hold(holds, obs)}",
                                refresh=False)
            work_ms.append((time.perf_counter() - t_tick) * 1e3)
            deadline += period
            wait = deadline - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            else:  # over the 40 ms: the next tick starts now, the dataset's frames stay one tick apart
                late += 1
                deadline = time.perf_counter()
        thread.close()
        if thread.error is not None:
            raise FilicError(f"the control loop stopped: {thread.error}")
        session = {"saved": saved_now, "ticks": len(work_ms), "late_ticks": late, "tares": thread.loop.retares,
                   "tick_work_ms_median": float(np.median(work_ms)) if work_ms else None,
                   "tick_work_ms_p95": float(np.percentile(work_ms, 95)) if work_ms else None,
                   **loop_figures(thread.loop, robot, holds, time.perf_counter() - t_loop)}
        record.setdefault("sessions", []).append(session)
    record["episodes"] = writer.num_episodes
    write_json(collection_path(root), record)
    record["saved_this_session"] = saved_now
    return record


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    loop = _check(args)
    record = collect(args, loop)
    session = record["sessions"][-1]
    summary(f"hardware collect: {record['saved_this_session']} episodes saved this session, {record['episodes']} in "
            f"the dataset; {session['late_ticks']} of {session['ticks']} ticks late (work p95 "
            f"{session['tick_work_ms_p95'] or 0:.1f} ms) -> {args.out} (filic train --dataset {args.out})")
    return 0

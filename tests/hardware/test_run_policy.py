"""``filic hardware run``: a policy on the simulated arm over the CAN path, with the inner loop in its own thread
(``filic.control.loop_thread``) and the cameras read as on hardware (``filic.hardware.cameras``)."""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

import av
import numpy as np
import pytest
import torch
from hardware_fixtures import interrupt_after

from filic.cli import main
from filic.control.loop_thread import LoopThread
from filic.control.runtime import ControlLoop, LoopConfig
from filic.errors import FilicError
from filic.hardware.cameras import CameraSet, StaleFrame
from filic.policy import checkpoint as ckpt
from filic.policy.configuration_filic import make_config
from filic.policy.inference import FilicPolicy
from filic.policy.modeling_filic import FilicModel
from filic.robots.config import RobotConfig
from filic.sim import motor_bus
from filic.sim.plant import Plant

TINY = {"image_size": (32, 40), "backbone_width": 16, "backbone_last_stage": 3, "hidden_dim": 32, "n_heads": 2,
        "fusion_heads": 2, "dim_feedforward": 64, "n_encoder_layers": 1, "n_decoder_layers": 1,
        "n_vae_encoder_layers": 1}
START = [0.30, 0.0, 0.10]  # the peg-in-hole's start pose (m): an untrained policy's targets stay within mm of it


@pytest.fixture(scope="module")
def policy_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained tiny pos_ef policy whose normalisers put its targets at the task's start pose."""
    torch.manual_seed(0)
    model = FilicModel(make_config("cpu", "pos_ef", **TINY))
    stats = {"mean": START, "std": [0.001] * 3}
    model.state_norm.set_stats(stats, 1e-3)
    model.action_norm.set_stats(stats, 1e-3)
    assert model.cue_norm is not None
    model.cue_norm.set_stats({"mean": [0.0] * 6, "std": [1.0] * 6}, 1e-2)
    run = tmp_path_factory.mktemp("policy") / "run"
    ckpt.save_checkpoint(run, 1, model, None, {"seed": 0})
    return run


def _trace(out: Path) -> list[dict[str, float]]:
    with (out / "trace.csv").open() as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def _video(path: Path, colour: tuple[int, int, int], frames: int = 10) -> Path:
    with av.open(str(path), "w") as container:
        stream = container.add_stream("mpeg4", rate=25)
        stream.width, stream.height, stream.pix_fmt = 64, 48, "yuv420p"
        for _ in range(frames):
            image = np.zeros((48, 64, 3), np.uint8) + np.array(colour, np.uint8)
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def test_a_policy_runs_on_the_simulated_arm_over_the_can_path(policy_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["hardware", "run", "--sim", "--checkpoint", str(policy_run), "--seconds", "1", "--backend", "torch",
                 "--threads", "1", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["policy_ticks"] == 25 or m["late_policy_ticks"] > 0  # a second of 25 Hz ticks, fewer if some were late
    assert m["success"] is False and m["cameras"] == "rendered"
    # a chunk of 5 per forward pass: the frames rendered on those ticks (and every 15th, for frames.png) only
    assert sum(1 for k in range(m["policy_ticks"]) if k % 5 == 0 or k % 15 == 0) == m["rendered_ticks"]
    # no hold but the watchdog's, which a tick late beyond 0.2 s on a loaded machine rightly causes
    assert {h["reason"] for h in m["holds"]} <= {"watchdog"} and m["variant"] == "pos_ef"
    assert m["policy_tick_ms_max"] > 0 and m["threads"] == 1 and (m["execution"], m["action_steps"]) == ("chunk", 5)
    # the host ticks ran through the policy's ticks and the start move: 250 Hz of wall time, give or take a load
    assert m["host_ticks"] >= 0.5 * 250 * (m["seconds_run"] + m["start_move_s"])
    rows = _trace(out)
    assert len(rows) == m["policy_ticks"] and all(r["frames_stale"] == 0 for r in rows)
    ee = np.array([[r["x_m"], r["y_m"], r["z_m"]] for r in rows])
    target = np.array([[r["target_x_m"], r["target_y_m"], r["target_z_m"]] for r in rows])
    assert np.abs(target - START).max() < 0.01 and np.abs(ee - START).max() < 0.01  # the arm held the start
    assert "true_fz_n" in rows[0] and (out / "run.png").stat().st_size > 0 and (out / "frames.png").stat().st_size > 0


def test_the_cameras_can_be_video_files_and_a_force_stop_holds(policy_run: Path, tmp_path: Path) -> None:
    arm, side = _video(tmp_path / "arm.mp4", (200, 30, 30)), _video(tmp_path / "side.mp4", (30, 30, 200))
    out = tmp_path / "files"
    assert main(["hardware", "run", "--sim", "--checkpoint", str(policy_run), "--seconds", "0.8", "--backend",
                 "torch", "--threads", "1", "--camera", f"eye_arm={arm}", "--camera", f"eye_side={side}",
                 "--force-limit-n", "0.05", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["cameras"] == {"eye_arm": str(arm), "eye_side": str(side)} and m["stale_frame_ticks"] == 0
    # a limit below the estimate's free-air noise: the loop stops and holds the measured pose
    assert "force_limit" in [h["reason"] for h in m["holds"]]
    assert any(r["holding"] == 1 for r in _trace(out))


def test_an_interrupt_disables_the_motors_and_keeps_the_trace(
        policy_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, plant_banks: list[Any]) -> None:
    banks = plant_banks
    interrupt_after(monkeypatch, FilicPolicy, "act", 4)
    out = tmp_path / "int"
    assert main(["hardware", "run", "--sim", "--checkpoint", str(policy_run), "--backend", "torch",
                 "--threads", "1", "--out", str(out)]) == 130
    assert len(_trace(out)) == 4 and json.loads((out / "metrics.json").read_text())["policy_ticks"] == 4
    assert len(banks) == 1 and not banks[0].enabled.any()  # every motor out of motor mode


@pytest.mark.parametrize(("argv", "message"), [
    ([], "needs its cameras: --camera eye_arm="),
    (["--sim", "--camera", "eye_arm"], "a camera is NAME=SOURCE"),
    (["--sim", "--camera", "eye_arm=/nonexistent.mp4", "--camera", "eye_side=/nonexistent.mp4"],
     "no such device or file"),
    (["--sim", "--camera", "wrist=/dev/null"], "reads the cameras eye_arm, eye_side; --camera gave wrist"),
    (["--camera", "eye_arm=x", "--seed", "3"], "add --sim"),
    (["--sim", "--camera-size", "640"], "--camera-size takes WxH in pixels"),
    (["--sim", "--start-tcp", "0.3,0"], "--start-tcp is three finite numbers"),
    (["--sim", "--seconds", "-1"], "--seconds must be in"),
    (["--sim", "--device", "tpu"], "the policy's device must be one of cpu, cuda"),
])
def test_bad_input_is_a_one_line_error(policy_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       argv: list[str], message: str) -> None:
    assert main(["hardware", "run", "--checkpoint", str(policy_run), "--out", str(tmp_path / "x"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("filic: error:") and message in err and "Traceback" not in err


# -- the loop thread --------------------------------------------------------------------------------------------
@pytest.fixture
def arm_over_can(tmp_path: Path):  # type: ignore[no-untyped-def]
    from filic.hardware.robot import HardwareRobot

    config = RobotConfig.load("airbot_play")
    plant = Plant(config, scene=config.mjcf.parent / "scene.xml")
    channel = f"filic-thread-{tmp_path.name}-{time.monotonic_ns()}"
    with motor_bus.PlantMotorBank(plant, channel) as bank:
        robot = HardwareRobot.open(config, channel, "virtual", reply_timeout_s=0.05, enable_timeout_s=0.1)
        yield config, robot, bank
        robot.bus.close()


def test_the_ticks_go_on_while_the_caller_is_busy_and_close_disables(arm_over_can) -> None:  # type: ignore[no-untyped-def]
    config, robot, bank = arm_over_can
    interval = sys.getswitchinterval()
    with LoopThread(ControlLoop(config, robot, LoopConfig(clock="wall", ground_truth=False))) as thread:
        obs = thread.start()
        assert sys.getswitchinterval() == 5e-4  # Python work in this thread yields to a tick within 0.5 ms
        assert thread.submit(obs.ee_pos + np.array([0.0, 0.0, 0.01]))
        before = thread.loop.tick
        time.sleep(0.4)  # a caller busy elsewhere (a forward pass, a camera read): the loop ticks on
        assert thread.loop.tick - before >= 40
        assert thread.observe().target[2] == pytest.approx(obs.ee_pos[2] + 0.01, abs=1e-3)
        assert not thread.submit([np.nan, 0.0, 0.0])  # the safety layer's screen, through the thread
    assert not thread.running and not robot.enabled and not bank.enabled.any()
    assert sys.getswitchinterval() == interval
    thread.close()  # twice is fine


def test_a_fault_inside_a_tick_disables_the_motors_and_reaches_the_caller(arm_over_can) -> None:  # type: ignore[no-untyped-def]
    config, robot, bank = arm_over_can
    loop = ControlLoop(config, robot, LoopConfig(clock="wall", ground_truth=False))
    with LoopThread(loop) as thread:
        thread.start()
        real_read, calls = robot.read, []

        def failing():  # type: ignore[no-untyped-def]
            calls.append(1)
            if len(calls) > 10:
                raise RuntimeError("motor 3 vanished")
            return real_read()

        robot.read = failing
        deadline = time.monotonic() + 5.0
        while thread.running and time.monotonic() < deadline:
            time.sleep(0.01)
        with pytest.raises(FilicError, match="the control loop stopped: RuntimeError: motor 3 vanished"):
            thread.observe()
        assert not robot.enabled and not bank.enabled.any()


def test_a_start_that_fails_after_enabling_leaves_the_motors_disabled(arm_over_can) -> None:  # type: ignore[no-untyped-def]
    from filic.control.safety import StaleReading

    config, robot, bank = arm_over_can

    def no_reading():  # type: ignore[no-untyped-def]
        raise StaleReading((0,), "no reply")

    robot.read = no_reading
    with pytest.raises(FilicError, match="no reading from the robot at start"):
        with LoopThread(ControlLoop(config, robot, LoopConfig(clock="wall", ground_truth=False))) as thread:
            thread.start()
    assert not robot.enabled and not bank.enabled.any()


def test_a_loop_thread_needs_the_wall_clock() -> None:
    config = RobotConfig.load("airbot_play")
    plant = Plant(config)
    with pytest.raises(FilicError, match="needs the wall clock"):
        LoopThread(ControlLoop(config, plant))


# -- the cameras ------------------------------------------------------------------------------------------------
def test_a_camera_set_serves_the_newest_frames_and_flags_stale_ones(tmp_path: Path) -> None:
    video = _video(tmp_path / "v.mp4", (10, 200, 10))
    with CameraSet([f"eye_arm={video}", f"eye_side={video}"], max_age_s=0.2) as cameras:
        frames = cameras.frames()
        assert set(frames) == {"observation.images.eye_arm", "observation.images.eye_side"}
        image = frames["observation.images.eye_arm"]
        assert image.dtype == np.uint8 and image.shape == (48, 64, 3) and 150 < image[..., 1].mean() < 250
        time.sleep(0.6)  # a 0.4 s file, looped: frames keep coming
        cameras.frames()
        cameras.cameras[0].close()  # the camera stops delivering
        time.sleep(0.3)
        with pytest.raises(StaleFrame, match="camera eye_arm's newest frame is"):
            cameras.frames()
    with pytest.raises(FilicError, match="named twice"):
        CameraSet([f"eye_arm={video}", f"eye_arm={video}"])


def test_slerp_turns_the_shorter_way_at_a_constant_rate() -> None:
    from filic.control.ik import quat_to_mat, rotation_angle, slerp

    a = np.array([1.0, 0.0, 0.0, 0.0])
    b = np.array([np.cos(0.5), 0.0, 0.0, np.sin(0.5)])  # 1 rad about z
    for s in (0.0, 0.25, 0.5, 1.0):
        assert rotation_angle(quat_to_mat(a), quat_to_mat(slerp(a, b, s))) == pytest.approx(s, abs=1e-9)
    assert rotation_angle(quat_to_mat(slerp(a, -b, 0.5)), quat_to_mat(slerp(a, b, 0.5))) == pytest.approx(0, abs=1e-9)


def test_the_start_move_brings_the_tool_to_the_demonstrations_pose(arm_over_can) -> None:  # type: ignore[no-untyped-def]
    from filic.control.ik import quat_to_mat, rotation_angle
    from filic.hardware.run_policy import move_to
    from filic.sim.env import start_joints

    config, robot, _ = arm_over_can
    with LoopThread(ControlLoop(config, robot, LoopConfig(clock="wall", ground_truth=False))) as thread:
        goal = np.array([0.30, 0.02, 0.12])
        _, goal_rot = thread.loop.ik.forward(start_joints(config, goal))
        first = thread.start()
        turn = rotation_angle(quat_to_mat(first.ee_quat), goal_rot)
        assert np.linalg.norm(first.ee_pos - goal) > 0.03 or turn > 0.2  # a real move, not a hold
        move_to(thread, goal, goal_rot, speed_m_s=0.1, period=0.04)
        obs = thread.observe()
        assert np.linalg.norm(obs.ee_pos - goal) < 0.005
        assert rotation_angle(quat_to_mat(obs.ee_quat), goal_rot) < 0.05

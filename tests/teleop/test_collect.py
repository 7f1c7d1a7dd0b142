import json

import numpy as np

from filic.cli import main
from filic.data.collection import recorded_camera_supersample
from filic.data.lerobot import LeRobotDataset


def test_collect_small_dataset_and_resume(tmp_path, capsys):
    root = tmp_path / "ds"
    args = ["collect", "--episodes", "2", "--out", str(root), "--workers", "1", "--image-size", "32x48"]
    assert main(args) == 0
    ds = LeRobotDataset.open(root)
    assert ds.num_episodes == 2
    record = json.loads((root / "meta" / "filic_collection.json").read_text())
    assert record["single_shot_episodes"] == 1 and record["corrective_episodes"] == 1
    assert record["expert_success_rate"] == 1.0
    assert record["camera_supersample"] == 2
    ep = ds.episode(1)
    # action = the commanded target, not the measured pose
    assert not np.allclose(ep["action"], ep["observation.state"], atol=1e-4)
    assert ds.episode_meta(1)["corrective"] is True
    # resume: ask for one more; the first two stay as they were
    first = ds.episode(0)["observation.wrench"].copy()
    assert main([*args[:2], "3", *args[3:]]) == 0
    ds = LeRobotDataset.open(root)
    assert ds.num_episodes == 3
    np.testing.assert_array_equal(ds.episode(0)["observation.wrench"], first)
    assert main(["dataset", "check", str(root)]) == 0
    assert recorded_camera_supersample(root) == 2
    # a recording made with point-sampled cameras (before the setting) is not continued with other pictures
    record = json.loads((root / "meta" / "filic_collection.json").read_text())
    del record["camera_supersample"]
    (root / "meta" / "filic_collection.json").write_text(json.dumps(record))
    assert recorded_camera_supersample(root) == 1
    assert main([*args[:2], "4", *args[3:]]) == 2
    assert "camera supersample 1" in capsys.readouterr().err
    assert LeRobotDataset.open(root).num_episodes == 3
    # nor one whose demonstrations an earlier expert made (it noticed touch from the force estimate alone)
    assert record["expert_version"] == 2
    record["camera_supersample"] = 2
    del record["expert_version"]
    (root / "meta" / "filic_collection.json").write_text(json.dumps(record))
    assert main([*args[:2], "4", *args[3:]]) == 2
    assert "recorded by the scripted expert version 1, this version's is 2" in capsys.readouterr().err
    assert LeRobotDataset.open(root).num_episodes == 3
    # nor one whose wrist camera had another field of view (recordings from before the setting: 75 deg)
    from filic.sim.env import wrist_fovy_of_robot

    record["expert_version"] = 2
    assert record["wrist_fovy_deg"] == wrist_fovy_of_robot()
    record["wrist_fovy_deg"] = wrist_fovy_of_robot() + 10
    (root / "meta" / "filic_collection.json").write_text(json.dumps(record))
    assert main([*args[:2], "4", *args[3:]]) == 2
    assert "deg field of view" in capsys.readouterr().err
    assert LeRobotDataset.open(root).num_episodes == 3


def test_dart_executes_noisy_commands_and_records_the_experts(tmp_path, capsys):
    """--command-noise-mm: the robot executes the expert's command plus noise; the action stays the expert's."""
    clean, noisy = tmp_path / "clean", tmp_path / "noisy"
    args = ["collect", "--episodes", "1", "--workers", "1", "--image-size", "32x48", "--out"]
    assert main([*args, str(clean)]) == 0
    assert main([*args, str(noisy), "--command-noise-mm", "1.5"]) == 0
    record = json.loads((noisy / "meta" / "filic_collection.json").read_text())
    assert record["command_noise_m"] == 0.0015 and record["expert_success_rate"] == 1.0
    a, b = LeRobotDataset.open(clean).episode(0), LeRobotDataset.open(noisy).episode(0)
    np.testing.assert_array_equal(a["action"][0], b["action"][0])  # same start, same first command
    assert not np.allclose(a["observation.state"][1:10], b["observation.state"][1:10], atol=2e-4)  # noise executed
    # ... but not recorded: in the approach the expert's own target advances exactly 2.4 mm a tick
    steps = np.linalg.norm(np.diff(b["action"][:15], axis=0), axis=1)
    np.testing.assert_allclose(steps, 0.06 / 25, atol=1e-6)
    capsys.readouterr()
    assert main([*args, str(noisy), "--episodes", "2"]) == 2  # resumed without the same noise: refused
    assert "--command-noise-mm 1.5" in capsys.readouterr().err
    assert main([*args, str(tmp_path / "x"), "--command-noise-mm", "-1"]) == 2


def test_friction_compensation_is_recorded_and_kept_on_resume(tmp_path, capsys):
    """--friction-compensation runs the inner loop with the Coulomb feed-forward; the record keeps it for training
    and evaluation, and a resume must pass the same."""
    from filic.data.collection import recorded_loop_friction_compensation

    root = tmp_path / "fc"
    args = ["collect", "--episodes", "1", "--workers", "1", "--image-size", "32x48", "--out", str(root)]
    assert main([*args, "--friction-compensation", "0.8"]) == 0
    assert recorded_loop_friction_compensation(root) == 0.8
    assert recorded_loop_friction_compensation(tmp_path) == 0.0  # not a FILIC recording: the paper's loop
    assert LeRobotDataset.open(root).episode(0)["observation.state"].shape[1] == 3
    capsys.readouterr()
    assert main([*args[:2], "2", *args[3:]]) == 2
    assert "--friction-compensation 0.8" in capsys.readouterr().err
    assert main([*args[:-1], str(tmp_path / "x"), "--friction-compensation", "1.5"]) == 2
    capsys.readouterr()
    assert main([*args[:2], "2", *args[3:], "--friction-compensation", "0.8", "--estimator", "momentum_observer"]) == 2
    assert "recorded with --estimator inverse_dynamics, not momentum_observer" in capsys.readouterr().err


def test_block_height_perturbation_is_recorded_per_episode_and_kept_on_resume(tmp_path, capsys):
    """--block-height-mm: each episode's block top is recorded, within +- the setting; a resume must pass the same."""
    from filic.data.collection import load_collection
    from filic.data.protocol import LoopProtocol
    from filic.sim.tasks.peg_in_hole import BLOCK_TOP_M

    root = tmp_path / "bh"
    args = ["collect", "--episodes", "3", "--workers", "1", "--image-size", "32x48", "--out", str(root)]
    assert main([*args, "--block-height-mm", "3"]) == 0
    assert LoopProtocol.of(load_collection(root)).block_height_m == 0.003
    ds = LeRobotDataset.open(root)
    tops = [ds.episode_meta(e)["block_top_m"] for e in range(ds.num_episodes)]
    assert len(set(tops)) == 3 and all(abs(t - BLOCK_TOP_M) <= 0.003 for t in tops)
    capsys.readouterr()
    assert main([*args[:2], "4", *args[3:]]) == 2  # resumed with the fixed block: refused
    assert "--block-height-mm 3, not 0" in capsys.readouterr().err
    assert main([*args[:-1], str(tmp_path / "x"), "--block-height-mm", "11"]) == 2
    assert "--block-height-mm must be between 0 and 10 mm" in capsys.readouterr().err
    assert main(["collect", "--out", str(tmp_path / "y"), "--teleop", "keyboard", "--block-height-mm", "1"]) == 2
    assert "for the scripted expert only" in capsys.readouterr().err


def test_the_payload_is_recorded_per_episode_and_kept_on_resume(tmp_path, capsys):
    """--payload-g: each episode's extra tool mass is recorded, within 0..the setting; a resume must pass the same."""
    from filic.data.collection import load_collection
    from filic.data.protocol import LoopProtocol

    root = tmp_path / "pl"
    args = ["collect", "--episodes", "2", "--workers", "1", "--image-size", "32x48", "--out", str(root)]
    assert main([*args, "--payload-g", "300"]) == 0
    assert LoopProtocol.of(load_collection(root)).payload_kg == 0.3
    ds = LeRobotDataset.open(root)
    loads = [ds.episode_meta(e)["payload_kg"] for e in range(ds.num_episodes)]
    assert len(set(loads)) == 2 and all(0.0 <= m <= 0.3 for m in loads)
    capsys.readouterr()
    assert main([*args[:2], "3", *args[3:]]) == 2  # resumed with the bare peg: refused
    assert "--payload-g 300, not 0" in capsys.readouterr().err
    assert main([*args[:-1], str(tmp_path / "x"), "--payload-g", "1200"]) == 2
    assert "--payload-g must be between 0 and 1000 g" in capsys.readouterr().err
    assert main(["collect", "--out", str(tmp_path / "y"), "--teleop", "keyboard", "--payload-g", "100"]) == 2
    assert "for the scripted expert only" in capsys.readouterr().err


def test_the_load_tare_is_recorded_with_each_episodes_identified_load_and_kept_on_resume(tmp_path, capsys):
    """--tare-load: kept in the record, each episode's identified load (kg) in its metadata near its payload; a
    resume without it is refused, as teleop with it."""
    from filic.data.collection import load_collection
    from filic.data.protocol import LoopProtocol

    root = tmp_path / "tl"
    args = ["collect", "--episodes", "2", "--workers", "1", "--image-size", "32x48", "--out", str(root),
            "--payload-g", "600"]
    assert main([*args, "--tare-load"]) == 0
    assert LoopProtocol.of(load_collection(root)).tare_load is True
    ds = LeRobotDataset.open(root)
    for e in range(ds.num_episodes):
        meta = ds.episode_meta(e)
        assert abs(meta["tare_load_kg"] - meta["payload_kg"]) < 0.1 + 0.2 * meta["payload_kg"]
    capsys.readouterr()
    assert main([*args[:2], "3", *args[3:]]) == 2  # resumed with the joint tare: refused
    assert "recorded with --tare-load" in capsys.readouterr().err
    assert main(["collect", "--out", str(tmp_path / "y"), "--teleop", "keyboard", "--tare-load"]) == 2
    assert "for the scripted expert only" in capsys.readouterr().err


def test_dart_as_a_first_order_process_is_recorded_and_kept_on_resume(tmp_path, capsys):
    """--command-noise-tau-s: kept in the record (absent for white DART); a resume without it is refused, out of range
    or with teleop: one line."""
    from filic.data.collection import ExpertProtocol, load_collection

    root = tmp_path / "ou"
    args = ["collect", "--episodes", "1", "--workers", "1", "--image-size", "32x48", "--out", str(root),
            "--command-noise-mm", "1.5"]
    assert main([*args, "--command-noise-tau-s", "0.5"]) == 0
    assert ExpertProtocol.of(load_collection(root)).command_noise_tau_s == 0.5
    capsys.readouterr()
    assert main([*args[:2], "2", *args[3:]]) == 2
    assert "recorded with --command-noise-tau-s 0.5, not 0" in capsys.readouterr().err
    assert main([*args[:-3], str(tmp_path / "x"), "--command-noise-tau-s", "11"]) == 2
    assert "--command-noise-tau-s must be between 0 and 10 s" in capsys.readouterr().err
    assert main(["collect", "--out", str(tmp_path / "y"), "--teleop", "keyboard", "--command-noise-tau-s", "1"]) == 2
    assert "for the scripted expert only" in capsys.readouterr().err


def _dart_offsets(env, tau: float):
    """The executed command minus the expert's (m, world), per tick of one DART episode (seed 3, 1.5 mm)."""
    import numpy as np

    from filic.teleop.collect import play_expert_episode

    commanded: list = []
    executed: list = []
    step = env.step

    def spy(action):
        executed.append(np.asarray(action, dtype=float).copy())
        return step(action)

    env.step = spy
    try:
        obs, _ = env.reset(seed=3)
        play_expert_episode(env, obs, 3, True, 0.0015, lambda o, a: commanded.append(np.asarray(a).copy()),
                            command_noise_tau_s=tau)
    finally:
        env.step = step
    return np.asarray(executed) - np.asarray(commanded)


def test_dart_with_a_time_constant_wanders_and_without_one_draws_anew_each_tick() -> None:
    """play_expert_episode's executed command minus the expert's: lag-1 correlation about exp(-0.04 / tau) with a
    time constant, about 0 without; the same std either way (1.5 mm per axis)."""
    import numpy as np

    from filic.sim.env import EnvConfig, PegInHoleEnv

    env = PegInHoleEnv(EnvConfig(render=False))
    for tau in (0.0, 0.5):
        d = _dart_offsets(env, tau)
        lag1 = np.mean([np.corrcoef(d[:-1, k], d[1:, k])[0, 1] for k in range(3)])
        expected = np.exp(-0.04 / tau) if tau else 0.0
        assert abs(lag1 - expected) < 0.2 and 0.0008 < d.std() < 0.0025, (tau, lag1, d.std())
    env.close()


def test_the_load_feed_forward_and_the_hold_before_the_tare_are_recorded_and_kept_on_resume(tmp_path, capsys):
    """--load-feedforward (with --tare-load) and --tare-settle-s: kept in the record, which the next stages read
    (LoopProtocol); a resume without them is refused; out of range or without the load tare: one line."""
    from filic.data.collection import load_collection
    from filic.data.protocol import LoopProtocol
    from filic.sim.env import EnvConfig

    root = tmp_path / "ff"
    args = ["collect", "--episodes", "1", "--workers", "1", "--image-size", "32x48", "--out", str(root),
            "--payload-g", "600", "--tare-load"]
    assert main([*args, "--load-feedforward", "--tare-settle-s", "0.5"]) == 0
    loop = LoopProtocol.of(load_collection(root))
    assert (loop.tare_load, loop.load_feedforward, loop.tare_settle_s) == (True, True, 0.5)
    assert EnvConfig(**loop.env_settings()).tare_settle_s == 0.5
    capsys.readouterr()
    assert main([*args[:2], "2", *args[3:], "--tare-settle-s", "0.5"]) == 2  # resumed without the feed-forward
    assert "recorded with --load-feedforward" in capsys.readouterr().err
    assert main([*args[:2], "2", *args[3:], "--load-feedforward"]) == 2  # resumed with the default hold
    assert "recorded with --tare-settle-s 0.5, not the default" in capsys.readouterr().err
    assert main([*args[:-4], str(tmp_path / "x"), "--load-feedforward"]) == 2
    assert "--load-feedforward needs --tare-load" in capsys.readouterr().err
    assert main([*args[:-4], str(tmp_path / "x"), "--tare-settle-s", "12"]) == 2
    assert "--tare-settle-s must be between 0 and 10 s" in capsys.readouterr().err
    assert main(["collect", "--out", str(tmp_path / "y"), "--teleop", "keyboard", "--tare-settle-s", "1"]) == 2
    assert "for the scripted expert only" in capsys.readouterr().err


def test_the_expert_search_is_recorded_and_kept_on_resume(tmp_path, capsys):
    """--expert-search spiral: kept in the record; a resume with another search is refused, as teleop with it."""
    from filic.data.collection import ExpertProtocol, load_collection

    root = tmp_path / "sp"
    args = ["collect", "--episodes", "2", "--workers", "1", "--image-size", "32x48", "--out", str(root)]
    assert main([*args, "--expert-search", "spiral"]) == 0
    assert ExpertProtocol.of(load_collection(root)).search == "spiral"
    capsys.readouterr()
    assert main([*args[:2], "3", *args[3:]]) == 2
    assert "recorded with --expert-search spiral, not direct" in capsys.readouterr().err
    assert LeRobotDataset.open(root).num_episodes == 2
    assert main(["collect", "--out", str(tmp_path / "y"), "--teleop", "keyboard", "--expert-search", "spiral"]) == 2
    assert "for the scripted expert only" in capsys.readouterr().err


def test_compliance_decoupling_is_recorded_and_kept_on_resume(tmp_path, capsys):
    """--decouple-compliance: kept in the record; a resume without it is refused, as teleop with it."""
    from filic.data.collection import load_collection
    from filic.data.protocol import LoopProtocol

    root = tmp_path / "cd"
    args = ["collect", "--episodes", "2", "--workers", "1", "--image-size", "32x48", "--out", str(root)]
    assert main([*args, "--decouple-compliance"]) == 0
    record = load_collection(root)
    assert LoopProtocol.of(record).compliance_decoupling and record["expert_success_rate"] == 1.0
    capsys.readouterr()
    assert main([*args[:2], "3", *args[3:]]) == 2
    assert "recorded with --decouple-compliance" in capsys.readouterr().err
    assert LeRobotDataset.open(root).num_episodes == 2
    assert main(["collect", "--out", str(tmp_path / "y"), "--teleop", "keyboard", "--decouple-compliance"]) == 2
    assert "for the scripted expert only" in capsys.readouterr().err


def test_expert_settings_are_recorded_and_kept_on_resume(tmp_path, capsys):
    """--expert-set landing_speed=0.005: kept in the record; a resume without it is refused, as a bad setting."""
    from filic.data.collection import ExpertProtocol, load_collection

    root = tmp_path / "es"
    args = ["collect", "--episodes", "2", "--workers", "1", "--image-size", "32x48", "--out", str(root)]
    assert main([*args, "--expert-set", "landing_speed=0.005"]) == 0
    assert ExpertProtocol.of(load_collection(root)).overrides == {"landing_speed": 0.005}
    capsys.readouterr()
    assert main([*args[:2], "3", *args[3:]]) == 2
    assert "recorded with --expert-set landing_speed=0.005, not no --expert-set" in capsys.readouterr().err
    assert main([*args[:2], "3", *args[3:], "--expert-set", "landing_speed=5e-3"]) == 0  # the same value resumes
    assert LeRobotDataset.open(root).num_episodes == 3
    capsys.readouterr()
    assert main([*args[:-1], str(tmp_path / "bad"), "--expert-set", "landing_sped=0.005"]) == 2
    err = capsys.readouterr().err
    assert "no setting 'landing_sped'" in err and "Traceback" not in err and not (tmp_path / "bad").exists()
    assert main(["collect", "--out", str(tmp_path / "y"), "--teleop", "keyboard", "--expert-set", "hover_m=0.01"]) == 2
    assert "for the scripted expert only" in capsys.readouterr().err

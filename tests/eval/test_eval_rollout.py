"""End to end: collect -> train (tiny) -> eval through the dual loop, deterministic whatever the worker count."""

import json

import pytest
import torch

from filic.cli import main
from filic.eval.rollout import TRACE_COLUMNS

TINY = ["--set", "image_size=[32,48]", "--set", "backbone_width=16", "--set", "backbone_last_stage=3",
        "--set", "hidden_dim=32", "--set", "n_heads=2", "--set", "fusion_heads=2", "--set", "dim_feedforward=64",
        "--set", "n_encoder_layers=1", "--set", "n_decoder_layers=1", "--set", "n_vae_encoder_layers=1",
        "--set", "batch_size=8"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e")
    ds, run = root / "ds", root / "run"
    assert main(["collect", "--episodes", "3", "--out", str(ds), "--workers", "1", "--image-size", "32x48"]) == 0
    assert main(["train", "--dataset", str(ds), "--variant", "pos_ef", "--preset", "cpu", "--out", str(run),
                 "--steps", "20", "--val-every", "0", "--val-fraction", "0.34", *TINY]) == 0
    return run


def test_eval_metrics_and_determinism_across_workers(tiny_run, tmp_path):
    runs = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        trace = ["--trace", "1"] if workers == 2 else []  # tracing a trial does not change it
        assert main(["eval", "--checkpoint", str(tiny_run), "--trials", "2", "--out", str(out), "--workers",
                     str(workers), "--backend", "torch", *trace]) == 0
        runs[workers] = json.loads((out / "metrics.json").read_text())
    m = runs[1]
    assert (m["device"], m["backend"]) == ("cpu", "torch")
    assert m["execution"] == "chunk" and m["action_steps"] == 5  # the default: 5 targets per forward pass
    for key in ("success_rate", "ci95", "trials", "successes", "mean_time_s", "peak_force_n_median", "failures"):
        assert key in m
    assert m["trials"] == 2 and 0.0 <= m["ci95"][0] <= m["success_rate"] <= m["ci95"][1] <= 1.0
    for t in m["per_trial"]:  # the peak of any 0.5 ms step is at least that of any 40 ms mean
        assert t["peak_force_n"] >= t["peak_force_frame_n"] >= 0.0
        if t["landing_speed_mm_s"] is not None:  # the landing's impact is one of the trial's forces
            assert 0.0 < t["landing_time_s"] <= t["steps"] / 25.0 and t["landing_peak_n"] <= t["peak_force_n"]
    assert m["landed"] == sum(t["landing_speed_mm_s"] is not None for t in m["per_trial"])
    strip = lambda r: [{k: v for k, v in t.items()} for t in r["per_trial"]]  # noqa: E731
    assert strip(runs[1]) == strip(runs[2])
    failures = m["trials"] - m["successes"]
    assert sum(m["failures"]["counts"].values()) == failures and runs[2]["failures"] == m["failures"]
    assert len(list((tmp_path / "w1" / "failures").glob("*.png")) if failures else []) == failures
    # the traced trial: one row per tick, the columns named, the plot beside it; no other trial traced
    traces = tmp_path / "w2" / "traces"
    assert sorted(p.name for p in traces.iterdir()) == ["trace_001.csv", "trace_001.png"]
    lines = (traces / "trace_001.csv").read_text().splitlines()
    assert lines[0].split(",") == list(TRACE_COLUMNS) and len(lines) - 1 == runs[2]["per_trial"][1]["steps"]
    first = [float(v) for v in lines[1].split(",")]
    assert first[0] == 0.0 and abs(first[3] - runs[2]["per_trial"][1]["start_tcp_m"][2]) < 0.01
    assert main(["eval", "--checkpoint", str(tiny_run), "--trials", "2", "--out", str(tmp_path / "t"),
                 "--trace", "2"]) == 2  # no trial 2
    assert main(["eval", "--checkpoint", str(tiny_run), "--trials", "2", "--out", str(tmp_path / "t"),
                 "--trace", "one"]) == 2


def test_the_paper_preset_trains_exports_and_runs_a_trial(tiny_run, tmp_path):
    """The paper's network as it is (Table I, about 98 M parameters) with only its input made small: a training
    step, its checkpoint, the ONNX export and a trial through the dual loop, so that a GPU run meets no path
    that is untested here."""
    run, out = tmp_path / "paper", tmp_path / "eval"
    assert main(["train", "--dataset", str(tiny_run.parent / "ds"), "--variant", "pos_ef", "--preset", "paper",
                 "--out", str(run), "--steps", "1", "--val-every", "0", "--val-fraction", "0.34",
                 "--set", "image_size=[32,48]"]) == 0
    trained = json.loads((run / "metrics.json").read_text())
    assert trained["preset"] == "paper" and 84e6 <= trained["params"] <= 100e6
    assert main(["eval", "--checkpoint", str(run), "--trials", "1", "--workers", "1", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["trials"] == 1 and len(m["per_trial"]) == 1 and m["per_trial"][0]["steps"] > 0


def test_eval_wrong_variant_inputs_and_missing_checkpoint(tiny_run, tmp_path):
    assert main(["eval", "--checkpoint", str(tmp_path / "nope"), "--trials", "1", "--out", str(tmp_path / "o")]) == 2
    # a clock limit for a policy that reads no clock is refused, not silently ignored
    assert main(["eval", "--checkpoint", str(tiny_run), "--trials", "1", "--out", str(tmp_path / "o"),
                 "--clock-limit-s", "7"]) == 2
    # the GPU is asked for, not assumed: without one a clear refusal; with one, ONNX (the CPU build) is refused
    if not torch.cuda.is_available():
        assert main(["eval", "--checkpoint", str(tiny_run), "--trials", "1", "--out", str(tmp_path / "o"),
                     "--device", "cuda"]) == 2
    assert main(["eval", "--checkpoint", str(tiny_run), "--trials", "1", "--out", str(tmp_path / "o"),
                 "--device", "cuda", "--backend", "onnx"]) == 2


def test_eval_with_temporal_ensembling(tiny_run, tmp_path):
    out = tmp_path / "ens"
    assert main(["eval", "--checkpoint", str(tiny_run), "--trials", "1", "--out", str(out), "--workers", "1",
                 "--execution", "ensemble", "--backend", "torch"]) == 0
    assert json.loads((out / "metrics.json").read_text())["execution"] == "ensemble"


def test_eval_action_steps(tiny_run, tmp_path):
    out = tmp_path / "steps"
    assert main(["eval", "--checkpoint", str(tiny_run), "--trials", "1", "--out", str(out), "--workers", "1",
                 "--action-steps", "5", "--backend", "torch"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["execution"] == "chunk" and metrics["action_steps"] == 5
    for bad in (["--action-steps", "0"], ["--action-steps", "26"], ["--action-steps", "2", "--execution", "ensemble"]):
        assert main(["eval", "--checkpoint", str(tiny_run), "--trials", "1", "--out", str(tmp_path / "b"),
                     *bad]) == 2


def test_eval_with_the_contact_search(tiny_run, tmp_path):
    """--contact-search-mm is recorded, with each trial's ticks of search (the search itself: tests/control)."""
    out = tmp_path / "cs"
    assert main(["eval", "--checkpoint", str(tiny_run), "--trials", "1", "--out", str(out), "--workers", "1",
                 "--contact-search-mm", "1.5", "--backend", "torch", "--trace", "0"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["contact_search_mm"] == 1.5 and isinstance(metrics["per_trial"][0]["search_ticks"], int)
    for bad in ("-1", "20"):
        assert main(["eval", "--checkpoint", str(tiny_run), "--trials", "1", "--out", str(tmp_path / "b"),
                     "--contact-search-mm", bad]) == 2


def test_eval_renders_the_cameras_as_the_training_data_was_rendered(tiny_run, tmp_path):
    """The checkpoint remembers the recording's camera model; one from before the setting gets point sampling."""
    import shutil

    from filic.eval import rollout
    from filic.policy import checkpoint as ckpt

    step = ckpt.resolve(tiny_run)
    from filic.sim.env import wrist_fovy_of_robot

    extra = json.loads((step / ckpt.CONFIG_FILE).read_text())["extra"]
    assert extra["camera_supersample"] == 2 and extra["wrist_fovy_deg"] == wrist_fovy_of_robot()
    _, env = rollout.worker_setup(str(tiny_run), "default", "torch", False)
    assert env.cameras.supersample == 2 and env.wrist_fovy_deg == wrist_fovy_of_robot()
    old = tmp_path / "old"
    shutil.copytree(step, old)
    config = json.loads((old / ckpt.CONFIG_FILE).read_text())
    del config["extra"]["camera_supersample"], config["extra"]["wrist_fovy_deg"]
    (old / ckpt.CONFIG_FILE).write_text(json.dumps(config))
    _, env = rollout.worker_setup(str(old), "default", "torch", False)
    assert env.cameras.supersample == 1 and env.wrist_fovy_deg == 75.0  # the wrist camera before the setting
    rollout._CACHE.clear()


def test_eval_runs_the_inner_loop_as_the_demonstrations_were_recorded(tiny_run, tmp_path):
    """A checkpoint trained on a recording made with the friction feed-forward (and another estimator) is evaluated
    with it, unless --friction-compensation (--estimator) says otherwise; one without the settings runs the
    paper's loop."""
    import shutil

    from filic.eval import rollout
    from filic.policy import checkpoint as ckpt

    _, env = rollout.worker_setup(str(tiny_run), "default", "torch", False)
    assert env.cfg.friction_compensation == 0.0 and env.cfg.estimator == "inverse_dynamics"
    step = tmp_path / "fc"
    shutil.copytree(ckpt.resolve(tiny_run), step)
    config = json.loads((step / ckpt.CONFIG_FILE).read_text())
    config["extra"].update(friction_compensation=0.8, estimator="momentum_observer", tare_load=True,
                           load_feedforward=True, tare_settle_s=0.3)
    (step / ckpt.CONFIG_FILE).write_text(json.dumps(config))
    _, env = rollout.worker_setup(str(step), "default", "torch", False)
    env.reset(seed=0)
    assert env.cfg.friction_compensation == 0.8 and env.loop.friction_ff is not None
    assert env.cfg.tare_load and env.cfg.load_feedforward and env.cfg.tare_settle_s == 0.3
    assert env.loop.estimator.method == "momentum_observer"
    assert env.cfg.estimator == "momentum_observer"
    _, env = rollout.worker_setup(str(step), "default", "torch", False, friction_compensation=0.0)
    env.reset(seed=0)
    assert env.loop.friction_ff is None
    rollout._CACHE.clear()
    out = tmp_path / "e"
    assert main(["eval", "--checkpoint", str(step), "--trials", "1", "--out", str(out), "--workers", "1",
                 "--backend", "torch"]) == 0
    done = json.loads((out / "metrics.json").read_text())
    assert done["friction_compensation"] == 0.8 and done["estimator"] == "momentum_observer"
    assert done["load_feedforward"] is True and done["tare_settle_s"] == 0.3
    assert main(["eval", "--checkpoint", str(step), "--trials", "1", "--out", str(tmp_path / "id"), "--workers", "1",
                 "--backend", "torch", "--estimator", "inverse_dynamics"]) == 0
    assert json.loads((tmp_path / "id" / "metrics.json").read_text())["estimator"] == "inverse_dynamics"
    assert main(["eval", "--checkpoint", str(step), "--trials", "1", "--out", str(tmp_path / "bad"),
                 "--friction-compensation", "1.5"]) == 2


def test_eval_takes_the_estimators_calibration_from_a_file_or_runs_without_one(tiny_run, tmp_path, capsys):
    """``--calibration FILE`` replaces the plant's calibration (``filic hardware calibrate``'s output); ``none`` runs
    the loop of an uncalibrated arm: no torque scale, no friction model, the recorded friction feed-forward off."""
    import shutil

    import numpy as np

    from filic.estimation.calibration import EstimatorCalibration
    from filic.estimation.friction import FrictionModel
    from filic.eval import rollout
    from filic.policy import checkpoint as ckpt

    step = tmp_path / "fc"
    shutil.copytree(ckpt.resolve(tiny_run), step)
    config = json.loads((step / ckpt.CONFIG_FILE).read_text())
    config["extra"].update(friction_compensation=1.0)
    (step / ckpt.CONFIG_FILE).write_text(json.dumps(config))
    made = EstimatorCalibration(np.array([1.0, 1.1, 0.9, 1.0, 1.0, 1.0]),
                                FrictionModel(np.full(6, 0.3), np.full(6, 0.1)))
    made.to_json(tmp_path / "cal.json")
    _, env = rollout.worker_setup(str(step), "default", "torch", False, calibration=str(tmp_path / "cal.json"))
    env.reset(seed=0)
    assert env.loop.estimator.torque_scale.tolist() == [1.0, 1.1, 0.9, 1.0, 1.0, 1.0]
    assert env.loop.friction_ff is not None
    rollout._CACHE.clear()
    out = tmp_path / "none"
    assert main(["eval", "--checkpoint", str(step), "--trials", "1", "--out", str(out), "--workers", "1",
                 "--backend", "torch", "--calibration", "none"]) == 0
    done = json.loads((out / "metrics.json").read_text())
    assert (done["calibration"], done["friction_compensation"]) == ("none", 0.0)
    _, env = rollout.worker_setup(str(step), "default", "torch", False, friction_compensation=0.0, calibration="none")
    assert env.calibration is None and env.loop.friction_ff is None
    assert env.loop.estimator.torque_scale.tolist() == [1.0] * 6
    rollout._CACHE.clear()
    capsys.readouterr()
    assert main(["eval", "--checkpoint", str(step), "--trials", "1", "--out", str(tmp_path / "b1"),
                 "--calibration", "none", "--friction-compensation", "0.5"]) == 2
    assert "drop --friction-compensation" in capsys.readouterr().err
    assert main(["eval", "--checkpoint", str(step), "--trials", "1", "--out", str(tmp_path / "b2"),
                 "--calibration", str(tmp_path / "nowhere.json")]) == 2
    assert "unreadable calibration file" in capsys.readouterr().err


def test_dagger_refuses_a_policy_trained_on_another_estimate(tiny_run, tmp_path, capsys):
    """The rollouts run with the demonstrations' estimator: a policy trained on another one's wrench is refused."""
    import shutil

    from filic.policy import checkpoint as ckpt

    step = tmp_path / "mo"
    shutil.copytree(ckpt.resolve(tiny_run), step)
    config = json.loads((step / ckpt.CONFIG_FILE).read_text())
    config["extra"]["estimator"] = "momentum_observer"
    (step / ckpt.CONFIG_FILE).write_text(json.dumps(config))
    assert main(["dagger", "--checkpoint", str(step), "--demos", str(tiny_run.parent / "ds"), "--out",
                 str(tmp_path / "d"), "--episodes", "1", "--workers", "1", "--backend", "torch"]) == 2
    assert "made with --estimator momentum_observer, not inverse_dynamics" in capsys.readouterr().err
    # nor one trained on the frames of another wrist camera
    config["extra"].update(estimator="inverse_dynamics", wrist_fovy_deg=config["extra"]["wrist_fovy_deg"] + 10)
    (step / ckpt.CONFIG_FILE).write_text(json.dumps(config))
    assert main(["dagger", "--checkpoint", str(step), "--demos", str(tiny_run.parent / "ds"), "--out",
                 str(tmp_path / "d2"), "--episodes", "1", "--workers", "1", "--backend", "torch"]) == 2
    assert "deg wrist camera" in capsys.readouterr().err
    # demonstrations of an earlier scripted expert are not extended with the labels of this one
    from filic.data.collection import COLLECTION_PATH

    old = tmp_path / "old_demos"
    shutil.copytree(tiny_run.parent / "ds", old)
    record = json.loads((old / COLLECTION_PATH).read_text())
    del record["expert_version"]
    (old / COLLECTION_PATH).write_text(json.dumps(record))
    assert main(["dagger", "--checkpoint", str(tiny_run), "--demos", str(old), "--out", str(tmp_path / "d1"),
                 "--episodes", "1", "--workers", "1", "--backend", "torch"]) == 2
    assert "recorded by the scripted expert version 1, the rollouts would be labelled by version 2" in (
        capsys.readouterr().err)


def test_dagger_appends_relabelled_policy_rollouts_and_resumes(tiny_run, tmp_path, capsys):
    """`filic dagger`: the policy drives, the expert labels; the demonstrations stay as they were."""
    import numpy as np

    from filic.data.lerobot import LeRobotDataset

    demos, out = tiny_run.parent / "ds", tmp_path / "dagger"
    args = ["dagger", "--checkpoint", str(tiny_run), "--demos", str(demos), "--out", str(out), "--workers", "1",
            "--backend", "torch", "--episodes"]
    assert main([*args, "1"]) == 0
    ds, before = LeRobotDataset.open(out), LeRobotDataset.open(demos)
    assert ds.num_episodes == before.num_episodes + 1
    np.testing.assert_array_equal(ds.episode(0)["action"], before.episode(0)["action"])
    meta = ds.episode_meta(before.num_episodes)
    assert meta["dagger_rollout"] == 0 and isinstance(meta["policy_success"], bool)
    record = json.loads((out / "meta" / "filic_collection.json").read_text())
    assert record["episodes"] == before.num_episodes and record["dagger"]["episodes"] == 1
    assert record["dagger"]["rollouts"][0]["seed"] == 200_000
    rollout = ds.episode(before.num_episodes)
    # the labels are the expert's, not the executed commands: a 20-step policy does not command like the expert
    assert record["dagger"]["rollouts"][0]["label_gap_mm_median"] > 0.0
    assert len(rollout["action"]) == record["dagger"]["rollouts"][0]["steps"]
    # resume: one more rollout; the first stays as it was
    assert main([*args, "2"]) == 0
    ds = LeRobotDataset.open(out)
    assert ds.num_episodes == before.num_episodes + 2
    np.testing.assert_array_equal(ds.episode(before.num_episodes)["action"], rollout["action"])
    assert main(["dataset", "check", str(out)]) == 0
    assert json.loads((out / "meta" / "filic_collection.json").read_text())["dagger"]["action_steps"] == 5
    capsys.readouterr()
    assert main([*args, "3", "--action-steps", "2"]) == 2  # a round's rollouts are all executed alike
    assert "resume with the same value" in capsys.readouterr().err
    # the result trains like any recording
    assert main(["train", "--dataset", str(out), "--variant", "pos_ef", "--preset", "cpu", "--out",
                 str(tmp_path / "run"), "--steps", "2", "--val-every", "0", "--val-fraction", "0.2", *TINY]) == 0
    # another checkpoint's rollouts do not go into the same folder; missing inputs are one-line errors
    capsys.readouterr()
    other = tmp_path / "run"
    assert main(["dagger", "--checkpoint", str(other), "--demos", str(demos), "--out", str(out), "--episodes", "3",
                 "--workers", "1", "--backend", "torch"]) == 2
    assert "holds rollouts of" in capsys.readouterr().err
    # a second round: the next policy's rollouts go onto all of the first round's data, with fresh seeds
    out2 = tmp_path / "round2"
    assert main(["dagger", "--checkpoint", str(other), "--demos", str(out), "--out", str(out2), "--episodes", "1",
                 "--workers", "1", "--backend", "torch"]) == 0
    assert "dagger round 2" in capsys.readouterr().out
    second = json.loads((out2 / "meta" / "filic_collection.json").read_text())
    first = json.loads((out / "meta" / "filic_collection.json").read_text())["dagger"]
    assert second["dagger_previous"] == [first] and second["dagger"]["round"] == 2
    assert second["dagger"]["rollouts"][0]["seed"] == 200_002 and second["dagger"]["episodes"] == 1
    ds2 = LeRobotDataset.open(out2)
    assert ds2.num_episodes == before.num_episodes + 3
    assert ds2.episode_meta(before.num_episodes + 2)["dagger_round"] == 2
    np.testing.assert_array_equal(ds2.episode(before.num_episodes)["action"], rollout["action"])
    assert main(["dagger", "--checkpoint", str(tiny_run), "--demos", str(tmp_path / "nope"), "--out",
                 str(tmp_path / "x"), "--episodes", "1"]) == 2
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "notes.txt").write_text("mine")
    assert main([*args[:6], str(tmp_path / "x"), *args[7:], "1"]) == 2  # a folder that is not a dataset
    assert (tmp_path / "x" / "notes.txt").read_text() == "mine"
    assert main(["dagger", "--checkpoint", str(tiny_run), "--demos", str(tmp_path), "--out", str(tmp_path / "y"),
                 "--episodes", "1"]) == 2


def test_a_dagger_rollout_executes_the_policy_as_eval_does(tiny_run):
    """Same seed, same checkpoint: the relabelled rollout's trajectory is the evaluation trial's."""
    from filic.eval.rollout import TrialJob, run_trial
    from filic.teleop.dagger import RolloutJob, run_relabelled_rollout

    for steps in (1, 5):
        trial = run_trial(TrialJob(str(tiny_run), 0, 12_345, "default", "torch", keep_frames=False,
                                   action_steps=steps))
        rolled = run_relabelled_rollout(RolloutJob(str(tiny_run), 0, 12_345, "default", "torch", (32, 48),
                                                   action_steps=steps))
        assert rolled["final_tcp_m"] == trial["final_tcp_m"] and len(rolled["frames"]) == trial["steps"]
    assert RolloutJob(str(tiny_run), 0, 1, "default", "torch", (32, 48)).action_steps == TrialJob(
        str(tiny_run), 0, 1, "default", "torch").action_steps


def test_open_loop_chunk_targets_break_the_friction_fixed_point(tiny_run):
    """Why the default executes 5 targets per forward pass. A stand-in for a policy that sees only the arm: every
    chunk descends from the present TCP at 0.3 mm per tick. Run every tick (a receding horizon), the arm never
    gets a lead beyond the first target's 0.3 mm, which the joint friction holds (the breakaway is 0.7-1 mm
    without the feed-forward, `filic bench control`): the arm stays. With 5 targets per pass the lead grows to
    1.5 mm before the next pass, and the arm descends (measured: 0.4 mm against 3.4 mm in 2 s)."""
    import numpy as np

    from filic.policy.inference import FilicPolicy
    from filic.sim.env import EnvConfig, PegInHoleEnv

    env = PegInHoleEnv(EnvConfig(render=False))
    ramp = np.array([0.0, 0.0, -0.0003]) * np.arange(1, 26)[:, None]
    sunk = {}
    for steps in (1, 5):
        policy = FilicPolicy.load(tiny_run, backend="torch", ensemble=False, action_steps=steps)
        policy.predict_chunk = lambda obs: np.asarray(obs["observation.state"][:3]) + ramp  # type: ignore[method-assign]
        obs, _ = env.reset(seed=3)
        start = float(obs["observation.state"][2])
        for _ in range(50):
            obs, *_ = env.step(policy.act(obs))
        sunk[steps] = 1000.0 * (start - float(obs["observation.state"][2]))
    assert sunk[1] < 1.0 and sunk[5] > 2.0 and sunk[5] > 5 * sunk[1], sunk

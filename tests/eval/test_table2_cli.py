"""``filic experiment table2`` end to end at toy size: two training seeds per variant, pooled trials."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from filic.cli import main as cli_main
from filic.errors import FilicError
from filic.eval.table2 import _check_trained_with, _payload_lines, successes_by_payload
from filic.policy import checkpoint as ckpt
from filic.policy.side_by_side import threads_per_job
from filic.sim.tasks.peg_in_hole import BLOCK_TOP_M

TWO_SEEDS = ["experiment", "table2", "--demos", "3", "--trials", "1", "--steps", "2", "--seeds", "2", "--workers", "1",
             "--no-ensemble-eval", "--image-size", "32x48"]


@pytest.fixture(scope="module")
def two_seeds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished two-seed table2 OUT at toy size; the tests that run it again copy it first."""
    out = tmp_path_factory.mktemp("table2") / "t2"
    assert cli_main([*TWO_SEEDS, "--out", str(out)]) == 0
    return out


def _copy(out: Path, to: Path) -> tuple[Path, list[str]]:
    """A copy of a table2 OUT (its recording's path inside it rewritten) and the argv that runs it again."""
    shutil.copytree(out, to)
    metrics = json.loads((to / "metrics.json").read_text())
    metrics["dataset"] = str(to / "dataset")
    (to / "metrics.json").write_text(json.dumps(metrics))
    return to, [*TWO_SEEDS, "--out", str(to)]


def test_table2_with_two_seeds_trains_each_variant_twice_and_pools(two_seeds: Path) -> None:
    out = two_seeds
    m = json.loads((out / "metrics.json").read_text())
    assert m["seeds"] == 2 and m["dataset"] == str(out / "dataset")  # what the analysis scripts read
    assert (m["train_jobs"], m["train_threads"]) == (3, threads_per_job(3))  # no CUDA here: side by side
    for v in ("pos", "pos_jt", "pos_ef"):
        assert m[v]["trials"] == 2 and len(m[v]["per_seed"]) == 2
        assert sum(m[v]["failures"]["counts"].values()) == m[v]["trials"] - m[v]["successes"]
        for name, seed in ((v, 0), (f"{v}_seed1", 1)):
            state = json.loads((out / "runs" / name / "checkpoints" / "step_000002" / "train_state.json").read_text())
            assert state["seed"] == seed
            trained = json.loads((out / "runs" / name / "metrics.json").read_text())
            assert trained["torch_threads"] == m["train_threads"] and trained["cpu_capability"]
    report = (out / "report.md").read_text()
    assert "per seed" in report and "What each cue reveals" in report and "| weight EMA decay |" in report
    assert any(x.startswith("| pos_ef vs pos | ") and "(per seed " in x for x in report.splitlines())
    assert len(m["comparisons"]["pos_ef vs pos"]["per_seed_difference"]) == 2
    assert set(m["comparisons"]["pos_ef vs pos"]["stratified"]) == {"difference", "ci95_low", "ci95_high", "cmh_p"}
    assert "stratified by training seed" in report and "t 95% CI (2 seeds)" in report
    assert "trainings of this invocation 3 side by side" in report
    within = m["within_demonstration_time"]  # the toy demonstrations' longest time against the trials'
    assert within["chunk"]["variants"]["pos"]["trials"] == 2 and "## Within the demonstrations' time" in report
    assert f"| {m['train_threads']} |" in report  # each run's thread count in the training table
    assert any(m[v]["successes"] < 2 for v in ("pos", "pos_jt", "pos_ef")) == ("How the failures ended" in report)
    assert len(m["invocations"]) == 1 and m["with_contact_search"] is None and "contact search" not in report
    assert m["with_clock_held"] is None and not (out / "eval_clock_held").exists()  # no clock to hold


def test_table2_again_with_the_contact_search_reuses_the_trainings(two_seeds: Path, tmp_path: Path) -> None:
    out, argv = _copy(two_seeds, tmp_path / "t2")
    # again with the contact search: the finished runs and evaluations are reused, each checkpoint evaluated again
    assert cli_main([*argv, "--contact-search-mm", "1.5"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["invocations"][1]["stages"]) >= {"eval pos (contact search)", "eval pos_ef_seed1 (contact search)"}
    assert m["invocations"][1]["stages"]["train"] < 60  # nothing trained again
    searched = m["with_contact_search"]
    assert searched["amplitude_mm"] == 1.5 and searched["results"]["pos_jt"]["trials"] == 2
    assert json.loads((out / "eval_search" / "pos_jt_seed1" / "metrics.json").read_text())["contact_search_mm"] == 1.5
    report = (out / "report.md").read_text()
    assert "with the contact search (1.5 mm, beyond the paper)" in report and "comparison, with the search" in report
    assert "The same comparisons with the search stratified by training seed" in report


def test_table2_again_with_a_drawn_latent_keeps_the_zero_latent_evaluations(two_seeds: Path, tmp_path: Path) -> None:
    out, argv = _copy(two_seeds, tmp_path / "t2")
    # again with a drawn latent: evaluated apart (OUT/eval_latent_episode), the z = 0 evaluations kept
    zero = (out / "eval" / "pos" / "metrics.json").read_text()
    assert cli_main([*argv, "--latent", "episode"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["latent"] == "episode" and m["invocations"][1]["stages"]["train"] < 60
    drawn = json.loads((out / "eval_latent_episode" / "pos_ef_seed1" / "metrics.json").read_text())
    assert drawn["latent"] == "episode"
    assert (out / "eval" / "pos" / "metrics.json").read_text() == zero
    assert "the CVAE latent drawn once per trial from the prior" in (out / "report.md").read_text()


def test_table2_rejects_zero_seeds(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["experiment", "table2", "--out", str(tmp_path / "x"), "--seeds", "0"]) == 2
    assert "--seeds" in capsys.readouterr().err
    assert cli_main(["experiment", "table2", "--out", str(tmp_path / "x"), "--action-steps", "26"]) == 2
    assert "--action-steps must be in 1..25" in capsys.readouterr().err
    assert cli_main(["experiment", "table2", "--out", str(tmp_path / "x"), "--train-jobs", "0"]) == 2
    assert "--train-jobs and --train-threads must be at least 1" in capsys.readouterr().err
    assert cli_main(["experiment", "table2", "--out", str(tmp_path / "x"), "--set", "nope=1"]) == 2
    assert "unknown policy config fields: nope" in capsys.readouterr().err


def test_table2_with_a_dagger_round_reports_both_tables(tmp_path: Path) -> None:
    out = tmp_path / "t2"
    argv = ["experiment", "table2", "--out", str(out), "--demos", "3", "--trials", "1", "--steps", "2",
            "--workers", "1", "--no-ensemble-eval", "--dagger-episodes", "1", "--image-size", "32x48",
            "--action-steps", "3", "--train-jobs", "1", "--train-threads", "1", "--block-height-mm", "2",
            "--payload-g", "200", "--tare-load", "--load-feedforward", "--expert-search", "spiral",
            "--decouple-compliance",
            "--set", "episode_time=true",
            "--set", "motion_ticks=2"]
    assert cli_main(argv) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["action_steps"] == 3
    # policies with the episode clock: evaluated again with it held at the longest demonstration's time
    held = m["with_clock_held"]
    assert held["clock_limit_s"] == m["within_demonstration_time"]["longest_demonstration_s"]
    for v in ("pos", "pos_jt", "pos_ef"):
        done = json.loads((out / "eval_clock_held" / v / "metrics.json").read_text())
        assert done["clock_limit_s"] == held["clock_limit_s"] and done["action_steps"] == 3
        assert held["results"][v]["trials"] == 1 and 0 <= held["results"][v]["same_outcomes"] <= 1
    assert f"## With the clock held at {held['clock_limit_s']:.2f} s" in (out / "report.md").read_text()
    assert (m["train_jobs"], m["train_threads"]) == (1, 1)
    assert "trainings of this invocation one after another, with 1 torch thread" in (out / "report.md").read_text()
    assert "the block raised or lowered within +-2 mm per episode" in (out / "report.md").read_text()
    assert "the expert's correction a blind spiral around where it touched" in (out / "report.md").read_text()
    assert "inner loop with compliance decoupling" in (out / "report.md").read_text()
    assert "the tool loaded with 0..200 g per episode" in (out / "report.md").read_text()
    assert "the estimator's tare identifies a load at the tool" in (out / "report.md").read_text()
    assert "the inner loop also holds the identified load" in (out / "report.md").read_text()
    by_payload = m["by_payload"]  # each trial in one payload range, from its own recorded payload
    assert by_payload["edges_kg"] == pytest.approx([0.0, 0.2 / 3, 0.4 / 3, 0.2])
    for v in ("pos", "pos_jt", "pos_ef"):
        cells = by_payload["results"][v]
        assert sum(c["trials"] for c in cells) == 1 and sum(c["successes"] for c in cells) == m[v]["successes"]
    assert "## By the tool's payload" in (out / "report.md").read_text()
    # the perturbed block and the payload go from the recording into every checkpoint, the trials draw them alike
    for name in ("pos", "pos_ef_dagger"):
        extra = ckpt.load_config(ckpt.resolve(out / "runs" / name)).extra
        assert extra["block_height_m"] == 0.002 and extra["payload_kg"] == 0.2 and extra["tare_load"] is True
        assert extra["load_feedforward"] is True
        trials = json.loads((out / "eval" / name / "metrics.json").read_text())
        assert trials["compliance_decoupling"] is True  # the recording's inner loop, in the trials too
        assert trials["payload_kg"] == 0.2 and 0.0 < trials["per_trial"][0]["payload_kg"] <= 0.2
        assert trials["tare_load"] is True and trials["per_trial"][0]["tare_load_kg"] != 0.0  # the trial's own tare
        assert trials["load_feedforward"] is True
        top = trials["per_trial"][0]["block_top_m"]
        assert top != BLOCK_TOP_M and abs(top - BLOCK_TOP_M) <= 0.002
    for name in ("pos", "pos_ef_dagger"):  # the trials, before and after DAgger, execute 3 targets per pass
        assert json.loads((out / "eval" / name / "metrics.json").read_text())["action_steps"] == 3
    for v in ("pos", "pos_jt", "pos_ef"):
        assert m["dagger"]["results"][v]["trials"] == 1
        record = json.loads((out / "dagger" / v / "meta" / "filic_collection.json").read_text())
        assert record["episodes"] == 3 and record["dagger"]["episodes"] == 1
        assert record["dagger"]["action_steps"] == 3  # the rollouts execute the policy as the trials do
        assert record["dagger"]["checkpoint"] == str(out / "runs" / v)
        assert json.loads((out / "runs" / f"{v}_dagger" / "metrics.json").read_text())["torch_threads"] == 1
    assert set(m["dagger"]["comparisons"]) == {"pos_jt vs pos", "pos_ef vs pos", "pos_ef vs pos_jt"}
    report = (out / "report.md").read_text()
    assert "After one DAgger round" in report and "gain over demonstrations only" in report
    assert "first 3 actions are executed open loop" in report
    for name in ("pos", "pos_jt_dagger"):  # --set reaches every training, DAgger's too, and the report says so
        assert ckpt.load_config(ckpt.resolve(out / "runs" / name)).motion_ticks == 2
    assert "every training with `episode_time=true`, `motion_ticks=2`" in report
    assert m["policy_set"] == ["episode_time=true", "motion_ticks=2"]
    assert cli_main(argv) == 0  # everything reused
    assert len(json.loads((out / "metrics.json").read_text())["invocations"]) == 2
    assert cli_main(argv[:-2]) == 2  # the same OUT without the --set it was trained with: refused, nothing reused
    with pytest.raises(FilicError, match="was trained with motion_ticks=2, not 3"):
        _check_trained_with(out / "runs" / "pos", ("motion_ticks=3",))


def test_bar_chart_takes_no_successes(tmp_path: Path) -> None:
    """0 of 50: Wilson's lower bound is 0 up to rounding (7e-18 here), which matplotlib refuses as a negative error."""
    from filic.eval.stats import wilson_interval
    from filic.eval.table2 import _bar_chart

    def rate(k: int) -> dict[str, object]:
        return {"success_rate": k / 50, "ci95": list(wilson_interval(k, 50))}

    results = {"pos": rate(4), "pos_jt": rate(0), "pos_ef": rate(50)}
    _bar_chart(tmp_path / "t.png", results, "t", (("after", {"pos": rate(0), "pos_jt": rate(50), "pos_ef": rate(45)}),
                                                   ("skipped", None)))
    assert (tmp_path / "t.png").stat().st_size > 0
    pooled = {v: {**r, "per_seed": [{"successes": 40, "trials": 50}, {"successes": 0, "trials": 50}]}
              for v, r in results.items()}  # two trainings: a dot each on the pooled bar
    _bar_chart(tmp_path / "pooled.png", pooled, "t")
    assert (tmp_path / "pooled.png").read_bytes()[:4] == b"\x89PNG"


def test_ensembled_section_tests_the_variants_against_each_other() -> None:
    """The ensembled evaluation gets its own pairwise tests (29th session: 38 / 50 / 47 of 50)."""
    from filic.eval.stats import wilson_interval
    from filic.eval.table2 import _comparisons, _ensemble_lines

    def rate(k: int) -> dict[str, object]:
        return {"successes": k, "trials": 50, "success_rate": k / 50, "ci95": list(wilson_interval(k, 50))}

    ensembled = {"pos": rate(38), "pos_jt": rate(50), "pos_ef": rate(47)}
    lines = _ensemble_lines(ensembled, _comparisons(ensembled), 5)
    assert "| EE position + joint torque | 100.0% (92.9-100.0) | 50/50 | 80.0% |" in lines
    assert "| pos_ef vs pos_jt | -6.0 | -16.2 to +2.1 | 0.242 |" in lines
    assert "| pos_jt vs pos | +24.0 | +12.0 to +37.4 | < 0.001 |" in lines  # never "0.000"
    assert not any("comparison" in line for line in _ensemble_lines(ensembled, None, 5))  # no tests given: none shown


def test_report_header_says_when_the_demonstrations_were_recorded_with_dart():
    from filic.eval.table2 import recording_note

    dart = {"command_noise_m": 0.0015, "expert_version": 2}
    assert recording_note(dart) == "; DART: executed with 1.5 mm command noise"
    assert recording_note({**dart, "command_noise_tau_s": 0.5}) == (
        "; DART: executed with 1.5 mm command noise (a first-order process of time constant 0.5 s, beyond DART)")
    assert recording_note({"tare_load": True, "load_feedforward": True, "tare_settle_s": 0.5}).endswith(
        "; the inner loop also holds the identified load (its gravity fed forward; beyond the paper); the start pose "
        "held 0.5 s before the tare")
    assert recording_note({"command_noise_m": 0.0015}).endswith("; scripted expert version 1 (its force-only touch "
                                                               "cue fired in the air under DART)")
    assert recording_note({"episodes": 150}) == "" and recording_note({"command_noise_m": 0.0}) == ""
    assert recording_note({"friction_compensation": 0.8}) == (
        "; inner loop with 0.8 x the identified Coulomb friction fed forward")
    assert recording_note({"estimator": "inverse_dynamics"}) == ""
    assert recording_note({"estimator": "momentum_observer"}) == "; wrench estimator momentum_observer"
    assert recording_note({"expert_search": "direct"}) == ""
    assert recording_note({"hole_range_m": 0.03}) == (
        "; the hole drawn within +-30 mm in x and y per episode (the paper's fixed hole: +-1 mm)")
    assert "random start direction" in recording_note({"expert_search": "spiral_random"})
    assert recording_note({"expert_overrides": {"landing_speed": 0.005}}) == (
        "; the expert's landing_speed = 0.005 (beyond the paper)")


def test_table2_refuses_a_recording_made_with_another_protocol(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """A finished (or partial) recording in OUT is reused only with the DART noise, friction feed-forward and
    estimator asked for: never extended or trained on under another protocol's name."""
    from filic.data.collection import collection_path

    out = tmp_path / "t2"
    record = {"attempts": [{"attempt": 0}], "episodes": 150, "command_noise_m": 0.0015, "friction_compensation": 1.0}
    path = collection_path(out / "dataset")
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(record))
    assert cli_main(["experiment", "table2", "--out", str(out), "--command-noise-mm", "0"]) == 2
    assert "recorded with --command-noise-mm 1.5, not 0" in capsys.readouterr().err
    assert cli_main(["experiment", "table2", "--out", str(out), "--friction-compensation", "0.5"]) == 2
    assert "recorded with --friction-compensation 1, not 0.5" in capsys.readouterr().err
    assert cli_main(["experiment", "table2", "--out", str(out), "--friction-compensation", "2"]) == 2
    assert "--friction-compensation must be between 0 and 1" in capsys.readouterr().err
    assert cli_main(["experiment", "table2", "--out", str(out), "--estimator", "momentum_observer"]) == 2
    assert "recorded with --estimator inverse_dynamics, not momentum_observer" in capsys.readouterr().err


def test_table2_records_with_the_protocol_asked_for(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No flags: a new recording gets the defaults; flags: ``filic collect`` gets them."""
    import filic.teleop.collect as collect
    from filic.eval import table2

    calls: list[list[str]] = []
    monkeypatch.setattr(collect, "main", lambda argv: calls.append(argv) or 0)
    table2.ensure_dataset(tmp_path / "a", 3, 0, 1, "32x48")
    table2.ensure_dataset(tmp_path / "b", 3, 0, 1, "32x48", command_noise_mm=0.7,
                          loop={"friction_compensation": 0.5, "estimator": "momentum_observer"})

    def flag(argv: list[str], name: str) -> float:
        return float(argv[argv.index(name) + 1])

    assert flag(calls[0], "--command-noise-mm") == table2.DEFAULT_COMMAND_NOISE_MM
    assert flag(calls[0], "--friction-compensation") == table2.DEFAULT_FRICTION_COMPENSATION
    assert (flag(calls[1], "--command-noise-mm"), flag(calls[1], "--friction-compensation")) == (0.7, 0.5)
    assert [argv[argv.index("--estimator") + 1] for argv in calls] == [table2.DEFAULT_ESTIMATOR, "momentum_observer"]
    assert "--tare-settle-s" not in calls[0] and "--load-feedforward" not in calls[0]
    table2.ensure_dataset(tmp_path / "c", 3, 0, 1, "32x48",
                          loop={"tare_load": True, "load_feedforward": True, "tare_settle_s": 0.5, "payload_kg": 0.4})
    assert {"--tare-load", "--load-feedforward"} <= set(calls[2]) and flag(calls[2], "--tare-settle-s") == 0.5
    assert flag(calls[2], "--payload-g") == 400
    assert flag(calls[0], "--command-noise-tau-s") == 0.0
    table2.ensure_dataset(tmp_path / "d", 3, 0, 1, "32x48", command_noise_tau_s=0.5)
    assert flag(calls[3], "--command-noise-tau-s") == 0.5


def test_table2_record_only_records_with_the_flags_and_trains_nothing(tmp_path: Path,
                                                                      monkeypatch: pytest.MonkeyPatch,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    import filic.teleop.collect as collect
    from filic.eval import table2

    calls: list[list[str]] = []
    monkeypatch.setattr(collect, "main", lambda argv: calls.append(argv) or 0)
    monkeypatch.setattr(table2, "run_table2", lambda *a, **k: pytest.fail("--record-only trained or evaluated"))
    out = tmp_path / "t2"
    assert cli_main(["experiment", "table2", "--out", str(out), "--record-only", "--demos", "4", "--seed", "3",
                     "--payload-g", "500", "--command-noise-tau-s", "0.5"]) == 0
    argv = calls[0]
    assert argv[argv.index("--out") + 1] == str(out / "dataset") and argv[argv.index("--seed") + 1] == "3"
    assert (argv[argv.index("--payload-g") + 1], argv[argv.index("--command-noise-tau-s") + 1]) == ("500", "0.5")
    assert f"--dataset {out / 'dataset'} --seed K" in capsys.readouterr().out
    assert not (out / "report.md").exists()


def test_a_named_protocol_records_with_its_flags_and_later_flags_override_them(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import filic.teleop.collect as collect
    from filic.eval import table2

    calls: list[list[str]] = []
    monkeypatch.setattr(collect, "main", lambda argv: calls.append(argv) or 0)
    base = ["experiment", "table2", "--record-only", "--demos", "4"]
    assert cli_main([*base, "--out", str(tmp_path / "a"), "--protocol", "payload"]) == 0
    assert cli_main([*base, "--out", str(tmp_path / "b"), "--protocol=payload", "--payload-g", "400"]) == 0

    def flag(argv: list[str], name: str) -> str:
        return argv[argv.index(name) + 1]

    assert {"--tare-load", "--load-feedforward", "--decouple-compliance"} <= set(calls[0])
    assert [flag(calls[0], f) for f in ("--payload-g", "--block-height-mm", "--command-noise-tau-s",
                                        "--expert-search")] == ["1000", "5", "0.5", "spiral"]
    assert flag(calls[1], "--payload-g") == "400"
    assert cli_main([*base, "--out", str(tmp_path / "c"), "--protocol", "nope"]) == 2
    assert "unknown --protocol 'nope'; named protocols: spiral-clock, block-clock, payload" in capsys.readouterr().err
    assert cli_main([*base, "--out", str(tmp_path / "c"), "--protocol", "payload", "--protocol", "block-clock"]) == 2
    assert "give one --protocol" in capsys.readouterr().err
    assert table2.expand_protocol(["--out", "X", "--protocol", "block-clock", "--set", "kl_weight=1"]) == [
        *table2.PROTOCOLS["block-clock"][1], "--out", "X", "--set", "kl_weight=1"]
    for name in table2.PROTOCOLS:  # every named protocol parses and passes the checks before any work
        assert cli_main([*base, "--out", str(tmp_path / name), "--protocol", name]) == 0


def test_table2_resumes_a_recording_with_its_expert_settings(tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """A partial recording made with ``filic collect --expert-set`` goes on with the same settings."""
    import filic.teleop.collect as collect
    from filic.data.collection import collection_path
    from filic.eval import table2

    root = tmp_path / "d"
    collection_path(root).parent.mkdir(parents=True)
    collection_path(root).write_text(json.dumps({"attempts": [{"attempt": 0}], "episodes": 1,
                                                 "expert_overrides": {"landing_speed": 0.005}}))
    calls: list[list[str]] = []
    monkeypatch.setattr(collect, "main", lambda argv: calls.append(argv) or 0)
    table2.ensure_dataset(root, 3, 0, 1, "32x48")
    assert "--expert-set=landing_speed=0.005" in calls[0]


def test_table2_uses_a_dataset_filic_did_not_record_as_it_is(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``--dataset D`` without FILIC's record (recorded elsewhere): never appended to, whatever ``--demos`` says."""
    import filic.teleop.collect as collect
    from filic.data.collection import collection_path
    from filic.eval import table2

    ds = tmp_path / "elsewhere"
    assert cli_main(["collect", "--episodes", "1", "--out", str(ds), "--workers", "1", "--image-size", "16x16"]) == 0
    collection_path(ds).unlink()

    def refuse(argv: list[str]) -> int:
        raise AssertionError("recorded into a dataset it did not make")

    monkeypatch.setattr(collect, "main", refuse)
    got = table2.ensure_dataset(ds, 150, 0, 1, "16x16", command_noise_mm=1.5)
    assert got == {"episodes": 1, "recorded_elsewhere": True}
    assert table2.recording_words(got) == "a dataset FILIC did not record, used as it is"


def test_successes_by_payload_put_each_trial_in_one_range() -> None:
    """Equal thirds of 0..0.3 kg, [a, b) and the last closed: a trial on an edge counts once, in the range above it;
    the heaviest possible load in the last; no payload or a trial without its own gives None (no report section)."""
    def trials(*rows):
        return [{"per_trial": [{"payload_kg": kg, "success": ok} for kg, ok in rows]}]

    evals = {"pos": trials((0.0, True), (0.1, False), (0.15, True), (0.3, False)),
             "pos_ef": trials((0.05, True), (0.2, True))}
    got = successes_by_payload(evals, 0.3)
    assert got["results"]["pos"] == [{"successes": 1, "trials": 1}, {"successes": 1, "trials": 2},
                                     {"successes": 0, "trials": 1}]
    assert got["results"]["pos_ef"] == [{"successes": 1, "trials": 1}, {"successes": 0, "trials": 0},
                                        {"successes": 1, "trials": 1}]
    lines = "\n".join(_payload_lines(got))
    assert "| 0-100 g | 100-200 g | 200-300 g |" in lines
    assert "| EE position | 1/1 (100%) | 1/2 (50%) | 0/1 (0%) |" in lines
    assert "| 0/0 |" in lines
    assert successes_by_payload(evals, 0.0) is None and _payload_lines(None) == []
    assert successes_by_payload({"pos": [{"per_trial": [{"success": True}]}]}, 0.3) is None

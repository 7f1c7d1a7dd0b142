"""``filic experiment estimators``: estimator variants against plant truth during expert episodes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from filic.cli import main as cli_main
from filic.eval.estimator_task import force_figures, separation_auc, touch_lead_s


def test_separation_auc_is_the_rank_probability() -> None:
    free = np.array([1.0, 2.0, 3.0])
    assert separation_auc(free, np.array([4.0, 5.0])) == 1.0
    assert separation_auc(free, np.array([0.5])) == 0.0
    assert separation_auc(free, np.array([2.0])) == pytest.approx(0.5)  # one below, one tie (half), one above
    rng = np.random.default_rng(0)
    same = separation_auc(rng.normal(size=4000), rng.normal(size=4000))
    assert abs(same - 0.5) < 0.03
    assert np.isnan(separation_auc(np.array([]), free))


def test_force_figures_split_free_air_from_contact() -> None:
    truth = np.zeros((6, 3))
    truth[3:, 2] = [2.0, 4.0, 6.0]  # three contact ticks
    estimate = truth.copy()
    estimate[:3, 0] = [0.5, 5.0, 1.0]  # free air reads 0.5, 5 and 1 N
    f = force_figures(truth, estimate)
    assert f["free_air_median_n"] == pytest.approx(1.0)
    assert f["free_air_above_touch_threshold"] == pytest.approx(1 / 3)
    assert f["contact_median_n"] == pytest.approx(4.0) and f["contact_error_median_n"] == 0.0
    assert f["auc_contact_vs_free"] == pytest.approx((2 / 3 + 2 / 3 + 1) / 3)  # 2 and 4 N lie above 2 of 3


def test_touch_lead_counts_host_ticks_from_the_observation_the_expert_saw_to_the_first_true_contact() -> None:
    truth = np.zeros((40, 3))
    truth[25:, 2] = 3.0  # the peg touches at host tick 25
    action_ticks = [0, 10, 20, 30]  # the expert's 1st..4th actions saw host ticks 0, 10, 20, 30
    assert touch_lead_s(truth, action_ticks, 2, 250.0) == pytest.approx(15 / 250)  # declared 15 ticks early
    assert touch_lead_s(truth, action_ticks, 4, 250.0) == pytest.approx(-5 / 250)  # 5 ticks late
    assert touch_lead_s(truth, action_ticks, None, 250.0) is None
    assert touch_lead_s(np.zeros((40, 3)), action_ticks, 2, 250.0) is None  # no contact at all


def test_estimators_experiment_runs_and_the_observer_removes_the_dart_phantom(tmp_path: Path) -> None:
    """Under DART noise the quasi-static estimate (qacc = 0) reads the arm's accelerations as force in free air;
    the momentum observer does not. Measured against the plant's truth in one single-shot expert episode."""
    out = tmp_path / "est"
    assert cli_main(["experiment", "estimators", "--out", str(out), "--episodes", "1", "--workers", "1"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["expert_successes"] == 1 and m["host_ticks"] % 10 == 0 and m["free_air_ticks"] > 0
    v = m["variants"]
    assert set(v) == {f"{a}+cal{b}" for a in ("inverse_dynamics", "inverse_dynamics_accel", "momentum_observer")
                      for b in ("", "+stiction")} | {"inverse_dynamics+cal+mean", "inverse_dynamics_accel+cal+mean"}
    assert v["momentum_observer+cal"]["free_air_median_n"] < 0.6 * v["inverse_dynamics+cal"]["free_air_median_n"]
    assert (out / "estimators.png").stat().st_size > 10_000
    # the phantom does not fool the expert's touch cue: it declares touch when the peg lands, not in the air
    touch = m["expert_touch"]
    assert touch["episodes_with_touch"] == 1 and abs(touch["lead_median_s"]) < 0.1


def test_on_the_ideal_plant_without_dart_the_paper_estimate_is_right_in_contact_too(tmp_path: Path) -> None:
    """--profile ideal: the plant is the twin. Without DART what the quasi-static estimate gets wrong in contact is
    then small (docs/experiments.md: 0.23 N over 60 episodes, 1.7 N on the default plant); with DART it is not (the
    arm's inertia, 4.7 N), whatever the plant."""
    figures = {}
    for noise in ("0", "1.5"):
        out = tmp_path / noise
        assert cli_main(["experiment", "estimators", "--out", str(out), "--episodes", "2", "--workers", "1",
                         "--profile", "ideal", "--command-noise-mm", noise]) == 0
        m = json.loads((out / "metrics.json").read_text())
        assert m["profile"] == "ideal" and m["contact_ticks"] > 0
        figures[noise] = m["variants"]["inverse_dynamics+cal"]["contact_error_median_n"]
    assert figures["0"] < 0.6 and figures["1.5"] > 4 * figures["0"]


def test_estimators_experiment_rejects_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["experiment", "estimators", "--out", "/tmp/x", "--episodes", "0"]) == 2
    assert "--episodes and --workers must be at least 1" in capsys.readouterr().err
    assert cli_main(["experiment", "estimators", "--out", "/tmp/x", "--command-noise-mm", "20"]) == 2
    assert "--command-noise-mm must be between 0 and 10 mm" in capsys.readouterr().err
    assert cli_main(["experiment", "estimators", "--out", "/tmp/x", "--command-noise-tau-s", "11"]) == 2
    assert "--command-noise-tau-s must be between 0 and 10 s" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse's one line and usage
        cli_main(["experiment", "estimators", "--out", "/tmp/x", "--profile", "nope"])
    assert "invalid choice: 'nope'" in capsys.readouterr().err

import json
import subprocess
import sys

from filic.cli import main


def test_static_load_cli_small_ideal(tmp_path):
    """The Fig. 4 protocol end to end (1 pose, 3 samples): ideal plant, errors within 0.05 N."""
    out = tmp_path / "sl"
    assert main(["estimator", "static-load", "--out", str(out), "--profile", "ideal", "--poses", "1",
                 "--samples", "3"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("method", "profile", "loads_kg", "mean_error_n", "std_error_n", "poses", "samples_per_pose"):
        assert key in metrics
    assert metrics["loads_kg"] == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert max(abs(e) for e in metrics["mean_error_n"]) < 0.05
    assert (out / "static_load.png").stat().st_size > 1000


def test_bench_estimator_cli_runs(tmp_path):
    out = tmp_path / "bench"
    assert main(["bench", "estimator", "--out", str(out), "--calls", "50", "--batch", "2000"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["max_abs_diff_fast_vs_naive_n"] < 1e-6
    assert metrics["max_abs_diff_offline_vs_online_n"] < 1e-6
    for key in ("single_us_median", "naive_single_us_median", "batch_estimates_per_s", "single_us_median_load_tare"):
        assert metrics[key] > 0


def test_bad_method_is_one_line_error(tmp_path):
    res = subprocess.run([sys.executable, "-m", "filic", "estimator", "static-load", "--out", str(tmp_path),
                          "--method", "voodoo"], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "unknown method 'voodoo'" in res.stderr


def test_dynamic_cli_reports_every_method(tmp_path):
    """Free motion, pressing and sliding on the desk against plant truth; the press phase is estimated well."""
    out = tmp_path / "dyn"
    assert main(["estimator", "dynamic", "--out", str(out), "--profile", "default"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["duration_s"] == 16.0
    methods = metrics["methods"]
    assert {"inverse_dynamics", "momentum_observer", "inverse_dynamics+cal", "inverse_dynamics+cal+stiction"} <= set(
        methods)
    # still in the air after the lift, friction holds the springs: the stiction band removes most of what that
    # reads as force, and pays for it in the static press (a contact at rest loses up to F_c per joint)
    cal, band = methods["inverse_dynamics+cal"], methods["inverse_dynamics+cal+stiction"]
    assert band["force_rmse_free_rest_n"] < 0.5 * cal["force_rmse_free_rest_n"]
    assert band["force_rmse_press_n"] > cal["force_rmse_press_n"]
    for m in metrics["methods"].values():
        assert {"force_rmse_n", "torque_rmse_nm", "force_rmse_contact_n"} <= set(m)
    # holding a steady press on the desk, the paper's estimator is within 1.5 N of the truth
    assert metrics["methods"]["inverse_dynamics"]["force_rmse_press_n"] < 1.5
    assert metrics["contact_fraction"] > 0.1
    assert (out / "dynamic.png").exists()

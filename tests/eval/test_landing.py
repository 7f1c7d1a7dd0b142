"""The landing measure: speed before first contact and the impact, on synthetic episodes and a report."""

import numpy as np
import pytest

from filic.eval.landing import TICK_S, LandingTracker, landing, landing_summary
from filic.eval.table2 import _landing_lines


def _fall(speed_m_s: float, surface_m: float, ticks: int = 40, start_m: float = 0.05):
    """A tip falling at a constant speed onto a surface, resting there: heights and 40 ms mean forces."""
    z = np.maximum(start_m - speed_m_s * TICK_S * np.arange(ticks + 1), surface_m)
    force = np.where(z <= surface_m, 5.0, 0.0)
    return z, force


def test_speed_is_the_free_fall_before_the_touch():
    z, force = _fall(0.025, 0.02)
    peaks = force * 2.0
    peaks[int(np.argmax(force > 1.0))] = 30.0  # the impact, in the touch tick
    peaks[-1] = 40.0  # a larger force later: not the landing's
    out = landing(z, force, peaks)
    assert out["touch_tick"] == int(np.argmax(force > 1.0))
    assert out["speed_mm_s"] == pytest.approx(25.0)
    assert out["peak_n"] == 30.0
    assert landing(z, force)["peak_n"] is None  # demonstrations: no 0.5 ms peaks


def test_tracker_keeps_the_frames_an_episode_steps_through():
    z, force = _fall(0.025, 0.02)
    peaks = force * 2.0
    peaks[int(np.argmax(force > 1.0))] = 30.0

    def obs(i: int) -> dict[str, np.ndarray]:  # the force along -z, the tip at (0, 0, z)
        return {"observation.state": np.array([0.0, 0.0, z[i]]),
                "observation.wrench_true": np.array([0.0, 0.0, -force[i], 0.1, 0.0, 0.0])}

    tracker = LandingTracker(obs(0))
    for i in range(1, len(z)):
        tracker.step(obs(i), {"true_force_peak_n": peaks[i]})
    assert tracker.ticks == len(z) - 1 and tracker.peak_n == 30.0 and tracker.peak_frame_n == 5.0
    peaks[0] = 0.0  # no physics step before the first tick
    assert tracker.landing() == landing(z, force, peaks)
    assert LandingTracker(obs(0)).landing()["touch_tick"] is None


def test_no_contact_and_too_early_contact_give_no_speed():
    z = np.linspace(0.05, 0.04, 10)
    assert landing(z, np.zeros(10)) == {"touch_tick": None, "speed_mm_s": None, "peak_n": None}
    force = np.zeros(10)
    force[1] = 2.0
    assert landing(z, force)["speed_mm_s"] is None and landing(z, force)["touch_tick"] == 1
    with pytest.raises(ValueError, match="heights"):
        landing(z, np.zeros(9))


def test_summary_and_report_lines():
    trials = [{"landing_speed_mm_s": 20.0, "landing_peak_n": 30.0, "peak_force_n": 30.0},
              {"landing_speed_mm_s": 10.0, "landing_peak_n": 10.0, "peak_force_n": 25.0},
              {"landing_speed_mm_s": None, "landing_peak_n": None, "peak_force_n": 0.0},
              {"peak_force_n": 1.0}]  # recorded before the landing existed
    s = landing_summary(trials)
    assert s["landed"] == 2 and s["landing_speed_mm_s_median"] == 15.0 and s["landing_peak_n_median"] == 20.0
    assert s["landing_peak_share"] == 0.5
    assert landing_summary(trials[2:])["landing_speed_mm_s_median"] is None
    lines = _landing_lines({"pos": {**s, "trials": 4}}, [20.0, 22.0, 24.0])
    text = "\n".join(lines)
    assert "## How the peg lands" in text and "| demonstrations (the expert) | 3 | 22.0" in text
    assert "| 2/4 | 15.0 | 20.0 | 50 % |" in text
    assert _landing_lines({"pos": {"landed": 0, "trials": 4}}, [20.0]) == []

"""The cue-leakage diagnostic of the Table II report: held-out R^2 of a linear fit."""

from __future__ import annotations

import numpy as np

from filic.eval.table2 import _leakage_lines, heldout_r2


def test_heldout_r2_is_one_for_a_linear_map_and_near_zero_for_noise() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2000, 4))
    y_lin = x @ rng.normal(size=(4, 3)) + 0.5
    assert min(heldout_r2(x, y_lin)) > 0.999
    y_noise = rng.normal(size=(2000, 3))
    assert max(abs(v) for v in heldout_r2(x, y_noise)) < 0.02
    # half signal, half noise of equal variance: R^2 about 0.5
    y_half = x[:, :1] + rng.normal(size=(2000, 1))
    assert abs(heldout_r2(x, y_half)[0] - 0.5) < 0.08


def test_leakage_section_lists_every_variant() -> None:
    lines = _leakage_lines({"pos": [0.6, 0.0, 0.2], "pos_jt": [0.9, 0.9, 0.7], "pos_ef": [0.7, 0.8, 0.4]})
    table = [line for line in lines if line.startswith("| EE position")]
    assert len(table) == 3 and "0.90" in table[1]

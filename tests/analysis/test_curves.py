"""analysis.curves: the Fig. 3 plots are drawn from what there is, and refuse nothing to draw."""

from __future__ import annotations

import numpy as np
import pytest

from analysis import curves
from analysis.load import NoData, load


def test_curves_steps_and_kstep(experiment, tmp_path):
    m = load(experiment).metrics
    for path in (
        curves.plot_curves(m, tmp_path / "a.png", smooth=3),
        curves.plot_steps(m, tmp_path / "s.png"),
        curves.plot_kstep(m, "complete", tmp_path / "k.png"),
        curves.plot_kstep(m, "complete", tmp_path / "k95.png", gamma=0.95),
    ):
        assert path.stat().st_size > 5000


def test_nothing_to_draw_is_no_data(experiment, tmp_path):
    m = load(experiment).metrics
    early = m[m["iteration"] < 5]  # before the first validation
    with pytest.raises(NoData):
        curves.plot_curves(early, tmp_path / "a.png")
    with pytest.raises(NoData):
        curves.plot_kstep(
            m.assign(**{c: np.nan for c in curves.KSTEP_COLUMNS}), "complete", tmp_path / "k.png"
        )
    with pytest.raises(NoData):
        curves.plot_kstep(m, "one-step", tmp_path / "k.png")
    assert not (tmp_path / "a.png").exists()

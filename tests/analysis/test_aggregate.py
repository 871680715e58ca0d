"""analysis.aggregate: means, SDs, seed counts and smoothing against numpy."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from analysis_fakes import metric_value

from analysis.aggregate import label, over_seeds, seeds, split_title
from analysis.load import load


def test_mean_and_sample_sd_over_seeds_vs_numpy(experiment):
    m = load(experiment).metrics
    agg = over_seeds(m, "val_acc")
    # val_acc only every 5 iterations: 8 points x 3 (setting, gamma)
    assert len(agg) == 8 * 3 and (agg["iteration"] % 5 == 0).all()
    row = agg[
        (agg["setting"] == "complete") & (agg["gamma"] == 0.95) & (agg["iteration"] == 25)
    ].iloc[0]
    vals = np.array([metric_value("complete", s, 0.95, 25) for s in (0, 1, 2)])
    assert row["mean"] == pytest.approx(vals.mean())
    assert row["sd"] == pytest.approx(np.std(vals, ddof=1))
    assert row["n_seeds"] == 3


def test_a_missing_seed_shows_in_n_seeds(experiment):
    m = load(experiment).metrics
    keep = ~(
        (m["trial"] != "max-step_s0_g0.85") & (m["setting"] == "max-step") & (m["iteration"] > 30)
    )
    agg = over_seeds(m[keep], "val_acc")
    ms = agg[agg["setting"] == "max-step"].set_index("iteration")
    assert ms.loc[30, "n_seeds"] == 3 and ms.loc[35, "n_seeds"] == 1
    assert np.isnan(ms.loc[35, "sd"])
    assert ms.loc[35, "mean"] == pytest.approx(metric_value("max-step", 0, 0.85, 35))


def test_smoothing_is_a_trailing_mean_per_seed_before_aggregating(experiment):
    m = load(experiment).metrics
    agg = over_seeds(m, "val_acc", smooth=3)
    row = agg[(agg["setting"] == "complete") & (agg["gamma"] == 0.85)].set_index("iteration")
    per_seed = [
        np.mean([metric_value("complete", s, 0.85, i) for i in (15, 20, 25)]) for s in (0, 1, 2)
    ]
    assert row.loc[25, "mean"] == pytest.approx(np.mean(per_seed))
    assert row.loc[25, "sd"] == pytest.approx(np.std(per_seed, ddof=1))
    # the first point: a mean of what there is
    assert row.loc[5, "mean"] == pytest.approx(
        np.mean([metric_value("complete", s, 0.85, 5) for s in (0, 1, 2)])
    )


def test_smoothing_ignores_the_nan_rows_of_the_column():
    df = pd.DataFrame(
        {
            "trial": "t",
            "setting": "complete",
            "seed": 0,
            "gamma": 0.85,
            "iteration": [1, 2, 3, 4],
            "v": [1.0, np.nan, 3.0, 5.0],
        }
    )
    out = over_seeds(df, "v", smooth=2)
    assert out["iteration"].tolist() == [1, 3, 4]
    assert out["mean"].tolist() == [1.0, 2.0, 4.0]
    assert out["n_seeds"].tolist() == [1, 1, 1]


def test_labels():
    assert label("complete", 0.85) == "complete"
    assert label("complete", 0.95) == "complete (γ=0.95)"
    assert label("images", float("nan")) == "images"


def test_seeds_and_split_names_in_words():
    assert [seeds(n) for n in (0, 1, 2, 3)] == ["0 seeds", "1 seed", "2 seeds", "3 seeds"]
    assert [split_title(s) for s in ("seen", "unseen_instance", "unseen_class", "a_b")] == [
        "seen",
        "unseen instance",
        "unseen class",
        "a b",
    ]

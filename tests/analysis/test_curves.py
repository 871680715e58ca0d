"""analysis.curves: the Fig. 3 plots are drawn from what there is, and refuse nothing to draw."""

from __future__ import annotations

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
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
            m.assign(**{c: np.nan for c in curves.kstep_columns()}), "complete", tmp_path / "k.png"
        )
    with pytest.raises(NoData):
        curves.plot_kstep(m, "one-step", tmp_path / "k.png")
    assert not (tmp_path / "a.png").exists()


def legend(fig) -> list[str]:
    return [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def bands(fig) -> int:
    """SD bands drawn: fill_between's collections (the lines and the grid are Line2D)."""
    return len(fig.axes[0].collections)


def test_seed_counts_in_title_or_legend(experiment):
    m = load(experiment).metrics
    fig = curves.curves_figure(m)
    assert fig.axes[0].get_title() == "validation accuracy (mean ± SD over 3 seeds)"
    assert legend(fig) == ["complete", "complete (γ=0.95)", "max-step"] and bands(fig) == 3
    plt.close(fig)

    one = m[(m["setting"] != "max-step") | (m["seed"] == 0)]  # max-step: seed 0 only
    fig = curves.curves_figure(one, value="val_steps")
    assert legend(fig) == ["complete (3 seeds)", "complete (γ=0.95) (3 seeds)", "max-step (1 seed)"]
    assert fig.axes[0].get_title() == "average steps (mean ± SD over the seeds in the legend)"
    assert bands(fig) == 2  # none for max-step's one seed
    colours = {tuple(c.get_facecolor()[0][:3]) for c in fig.axes[0].collections}
    step = next(ln for ln in fig.axes[0].get_lines() if ln.get_label() == "max-step (1 seed)")
    assert matplotlib.colors.to_rgb(step.get_color()) not in colours
    plt.close(fig)

    fig = curves.curves_figure(m[m["seed"] == 1])
    assert fig.axes[0].get_title() == "validation accuracy (1 seed)" and bands(fig) == 0
    assert legend(fig) == ["complete", "complete (γ=0.95)", "max-step"]
    plt.close(fig)


def test_seed_count_of_trials_that_stop_early(experiment):
    m = load(experiment).metrics
    running = m[(m["seed"] != 2) | (m["iteration"] <= 20)]  # seed 2 stopped at 20
    fig = curves.curves_figure(running)
    assert fig.axes[0].get_title() == (
        "validation accuracy (mean ± SD over 3 seeds to iteration 20, 2 at 40)"
    )
    plt.close(fig)
    agg = pd.DataFrame({"iteration": [5, 10, 15], "n_seeds": [2, 1, 2]})
    assert curves.seed_count(agg) == "1–2 seeds"
    assert curves.seed_count(agg.assign(n_seeds=1)) == "1 seed"


def test_kstep_names_its_probe(experiment, tmp_path):
    m = load(experiment).metrics
    ref = m.assign(**{f"val_ref_acc_{k}": np.where(m["val_acc"].notna(), k / 10, np.nan)
                      for k in (1, 3, 5, 7)})  # fmt: skip
    fig = curves.kstep_figure(ref, "complete")
    title = fig.axes[0].get_title()
    assert title.startswith("k-step prediction accuracy, complete (mean ± SD over 3 seeds)\n")
    assert "val_acc_k (ours): the receiver's argmax among the images" in title
    assert legend(fig) == ["1-step", "3-step", "5-step", "7-step"]
    # val_acc_1 at iteration 5: 0.5 + 0.01 * seed + 5 / 1000, averaged over seeds 0, 1, 2
    assert fig.axes[0].get_lines()[0].get_ydata()[0] == pytest.approx(0.515)
    plt.close(fig)

    fig = curves.kstep_figure(ref[ref["seed"] == 0], "complete", probe="val_ref_acc")
    title = fig.axes[0].get_title()
    assert "val_ref_acc_k (the reference's): argmax over all actions, a wait a failure" in title
    assert "(1 seed)" in title and bands(fig) == 0
    assert [ln.get_ydata()[0] for ln in fig.axes[0].get_lines()] == pytest.approx(
        [0.1, 0.3, 0.5, 0.7]
    )
    plt.close(fig)
    assert curves.plot_kstep(ref, "complete", tmp_path / "r.png", probe="val_ref_acc").exists()
    with pytest.raises(ValueError, match="val_ref_acc"):
        curves.kstep_figure(m, "complete", probe="val_bogus")
    with pytest.raises(NoData, match="val_ref_acc"):
        curves.kstep_figure(
            m.assign(**{c: np.nan for c in curves.kstep_columns("val_ref_acc")}),
            "complete",
            probe="val_ref_acc",
        )


def test_an_accuracy_band_stays_within_0_and_1(experiment):
    """Mean ± SD of 0.0 and 0.9 (sample SD 0.64) reaches -0.19 and 1.09: the band is cut at 0
    and 1, as no accuracy lies beyond them; the steps' band (0 and 9) only at 0."""
    m = load(experiment).metrics
    m = m[m["setting"] == "complete"]
    two = m[m["seed"] < 2].assign(val_acc=lambda d: np.where(d["seed"] == 0, 0.0, 0.9))
    for value, top in (("val_acc", 1.0), ("val_steps", None)):
        d = two.assign(val_steps=two["val_acc"] * 10) if value == "val_steps" else two
        fig = curves.curves_figure(d, value=value)
        ys = np.concatenate(
            [p.vertices[:, 1] for c in fig.axes[0].collections for p in c.get_paths()]
        )
        assert ys.min() == pytest.approx(0.0) and ys.max() == pytest.approx(top or 4.5 + 4.5 * 2**0.5), value
        plt.close(fig)


def test_steps_figure_draws_the_training_games_smoothed(experiment):
    """Fig. 3b is the training games' steps at every iteration, a trailing mean over the
    window per trial then the mean over seeds, so the early rise shows (validation comes only
    every val_every iterations)."""
    import numpy as np

    m = load(experiment).metrics
    fig = curves.curves_figure(m, "train_steps", smooth=curves.STEPS_WINDOW)
    ys = [np.asarray(ln.get_ydata()) for ln in fig.axes[0].get_lines()]
    for _, g in m.groupby(["setting", "gamma"]):
        per_trial = g.sort_values("iteration").groupby("trial")["train_steps"].transform(
            lambda s: s.rolling(curves.STEPS_WINDOW, min_periods=1).mean())
        want = per_trial.groupby(g["iteration"]).mean().sort_index().to_numpy()
        assert any(len(y) == len(want) and np.allclose(y, want) for y in ys)
        assert len(want) == g["iteration"].nunique() > g["val_steps"].notna().sum()
    assert "training steps" in fig.axes[0].get_title()

"""analysis.convention_plots: the symbolicity bars say their seeds and draw no SD of one seed."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import pandas as pd
import pytest
from matplotlib.container import ErrorbarContainer

from analysis.convention_plots import plot_symbolicity, symbolicity_figure
from analysis.load import NoData


def sym(rows) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=["setting", "gamma", "label", "mean", "sd", "n_seeds"])


def errorbars(fig) -> list[ErrorbarContainer]:
    return [c for c in fig.axes[0].containers if isinstance(c, ErrorbarContainer)]


def test_sd_bars_only_over_several_seeds(tmp_path):
    df = sym([
        ("images", math.nan, "images", 0.9, math.nan, 1),
        ("complete", 0.85, "complete", 0.6, 0.05, 3),
        ("max-step", 0.85, "max-step", 0.4, math.nan, 1),
        ("one-step", 0.85, "one-step", 0.5, 0.02, 2),
    ])  # fmt: skip
    fig = symbolicity_figure(df, chance=1 / 6)
    ticks = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert ticks == ["images", "complete\n3 seeds", "max-step\n1 seed", "one-step\n2 seeds"]
    (bars,) = errorbars(fig)
    segments = bars.lines[2][0].get_segments()  # one vertical bar per point: mean ± SD
    assert [s[0][0] for s in segments] == [1, 3]  # complete and one-step only
    ends = [y for s in segments for y in (s[0][1], s[1][1])]
    assert ends == pytest.approx([0.55, 0.65, 0.48, 0.52])
    assert fig.axes[0].get_title() == "symbolicity (mean ± SD over seeds)"
    plt.close(fig)

    fig = symbolicity_figure(df[df["n_seeds"] == 1])
    assert errorbars(fig) == [] and fig.axes[0].get_title() == "symbolicity"
    plt.close(fig)
    assert plot_symbolicity(df, tmp_path / "s.png").stat().st_size > 1000
    with pytest.raises(NoData):
        symbolicity_figure(df.iloc[:0])

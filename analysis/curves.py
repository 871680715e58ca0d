"""Fig. 3: validation accuracy, average steps and k-step prediction accuracy over iterations."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from analysis.aggregate import DEFAULT_GAMMA, label, over_seeds, setting_rank  # noqa: E402
from analysis.load import NoData  # noqa: E402
from trainables import columns  # noqa: E402

YLABELS = {
    "val_acc": "validation accuracy",
    "val_steps": "average steps",
    "train_acc": "training accuracy",
    "train_steps": "training steps",
    "val_wait_first": "pi_R(wait) at step 1",
}
KSTEP_COLUMNS = tuple(f"val_acc_{k}" for k in columns.KSTEPS)


def _band(ax, agg: pd.DataFrame, name: str) -> None:
    """A mean line with a ±1 SD band (no band where one seed)."""
    x, m, sd = agg["iteration"], agg["mean"], agg["sd"].fillna(0.0)
    (line,) = ax.plot(x, m, label=name, lw=1.5)
    ax.fill_between(x, m - sd, m + sd, color=line.get_color(), alpha=0.2, lw=0)


def save_figure(fig, out_png: str | Path) -> Path:
    """Write ``fig`` to ``out_png`` (its folder made) at 120 dpi and close it."""
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out_png


def plot_curves(
    metrics: pd.DataFrame,
    out_png: str | Path,
    value: str = "val_acc",
    smooth: int = 1,
    ylabel: str | None = None,
) -> Path:
    """A line per (setting, gamma) of ``value`` over iterations, mean ± SD over seeds (Fig. 3a)."""
    agg = over_seeds(metrics, value, smooth=smooth)
    if agg.empty:
        raise NoData(f"no {value} measured yet")
    fig, ax = plt.subplots(figsize=(6, 4))
    keys = sorted(
        agg[["setting", "gamma"]].drop_duplicates().itertuples(index=False),
        key=lambda k: (setting_rank(k[0]), k[1]),
    )
    for setting, gamma in keys:
        d = agg[(agg["setting"] == setting) & (agg["gamma"] == gamma)]
        _band(ax, d, label(setting, gamma))
    n = int(agg["n_seeds"].max())
    ax.set(
        xlabel="iteration",
        ylabel=ylabel or YLABELS.get(value, value),
        title=f"{YLABELS.get(value, value)} (mean ± SD, up to {n} seeds)",
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, out_png)


def plot_steps(metrics: pd.DataFrame, out_png: str | Path, smooth: int = 1) -> Path:
    """Average sender steps of the validation games over iterations (Fig. 3b)."""
    return plot_curves(metrics, out_png, value="val_steps", smooth=smooth)


def plot_kstep(
    metrics: pd.DataFrame,
    setting: str,
    out_png: str | Path,
    gamma: float | None = None,
    smooth: int = 1,
) -> Path:
    """val_acc_1/3/5/7 of one setting (the receiver choosing after k steps, early decision off;
    Fig. 3c). ``gamma`` defaults to 0.85 if that setting ran at it, else its lowest gamma."""
    d = metrics[metrics["setting"] == setting]
    if d.empty:
        raise NoData(f"no metrics of setting {setting!r}")
    gammas = sorted(d["gamma"].unique())
    if gamma is None:
        gamma = next((g for g in gammas if math.isclose(g, DEFAULT_GAMMA)), gammas[0])
    d = d[d["gamma"] == gamma]
    fig, ax = plt.subplots(figsize=(6, 4))
    drawn = 0
    for col in KSTEP_COLUMNS:
        agg = over_seeds(d, col, smooth=smooth)
        if not agg.empty:
            _band(ax, agg, f"{col.rsplit('_', 1)[1]}-step")
            drawn += 1
    if not drawn:
        plt.close(fig)
        raise NoData(f"no k-step accuracies of {label(setting, gamma)} yet")
    ax.set(
        xlabel="iteration",
        ylabel="prediction accuracy",
        title=f"k-step prediction accuracy, {label(setting, gamma)}",
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, out_png)

"""Fig. 3: validation accuracy, average steps and k-step prediction accuracy over iterations."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analysis.aggregate import DEFAULT_GAMMA, label, over_seeds, seeds, setting_rank  # noqa: E402
from analysis.load import NoData  # noqa: E402
from trainables.results import columns  # noqa: E402

YLABELS = {
    "val_acc": "validation accuracy",
    "val_steps": "average steps",
    "train_acc": "training accuracy",
    "train_steps": "training steps",
    "val_wait_first": "pi_R(wait) at step 1",
}
KSTEP_PROBES = {
    "val_acc": "val_acc_k (ours): the receiver's argmax among the images after k steps",
    "val_ref_acc": "val_ref_acc_k (the reference's): argmax over all actions, a wait a failure",
}
"""The two k-step probes (docs/layout.md), by the prefix of their columns."""


def kstep_columns(probe: str = "val_acc") -> tuple[str, ...]:
    """``val_acc_1`` ... ``val_acc_7`` (or ``val_ref_acc_*``): the columns of one probe."""
    if probe not in KSTEP_PROBES:
        raise ValueError(f"probe {probe!r}: use one of {', '.join(KSTEP_PROBES)}")
    return tuple(f"{probe}_{k}" for k in columns.KSTEPS)


def seed_count(agg: pd.DataFrame) -> str:
    """How many seeds one line of ``over_seeds`` rows averages: ``3 seeds``; where trials stop
    at different points (fewer seeds towards the end), ``3 seeds to iteration 200, 1 at 300``;
    any other mix ``1–3 seeds``."""
    d = agg.sort_values("iteration")
    n, its = d["n_seeds"].to_numpy(), d["iteration"].to_numpy()
    if len(n) == 0:
        return seeds(0)
    lo, hi = int(n.min()), int(n.max())
    if lo == hi:
        return seeds(hi)
    if (np.diff(n) <= 0).all():
        return f"{seeds(hi)} to iteration {int(its[n == hi][-1])}, {int(n[-1])} at {int(its[-1])}"
    return f"{lo}–{hi} seeds"


def _top(value: str) -> float | None:
    """The largest value ``value`` can take: 1 for an accuracy or a probability, else none."""
    return 1.0 if "acc" in value or "wait" in value else None


def _band(ax, agg: pd.DataFrame, name: str, top: float | None = None) -> None:
    """A mean line with a ±1 SD band where it averages more than one seed (none at all for a
    line of one seed), the band cut at 0 and at ``top``: no accuracy below 0 or above 1."""
    x, m, sd = agg["iteration"], agg["mean"], agg["sd"].fillna(0.0)
    (line,) = ax.plot(x, m, label=name, lw=1.5)
    many = ((agg["n_seeds"] > 1) & agg["sd"].notna()).to_numpy()
    if many.any():
        lo, hi = (m - sd).clip(lower=0.0), (m + sd).clip(upper=top)
        ax.fill_between(x, lo, hi, where=many, color=line.get_color(), alpha=0.2, lw=0)


def _lines(groups: list[tuple[str, pd.DataFrame]]) -> tuple[list[tuple[str, pd.DataFrame]], str]:
    """(legend name, rows) per line and what the title says of the seeds: their count when
    every line averages the same, else each line's count in its legend entry."""
    counts = [seed_count(d) for _, d in groups]
    if len(set(counts)) == 1:
        many = counts[0] != seeds(1)
        return groups, (f"mean ± SD over {counts[0]}" if many else counts[0])
    named = [(f"{name} ({c})", d) for (name, d), c in zip(groups, counts)]
    return named, "mean ± SD over the seeds in the legend"


def save_figure(fig, out_png: str | Path) -> Path:
    """Write ``fig`` to ``out_png`` (its folder made) at 120 dpi and close it."""
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out_png


def curves_figure(
    metrics: pd.DataFrame,
    value: str = "val_acc",
    smooth: int = 1,
    ylabel: str | None = None,
):
    """The figure of ``plot_curves``: a line per (setting, gamma), the seeds each averages in
    the title (all alike) or the legend, an SD band only where a line has more than one seed."""
    agg = over_seeds(metrics, value, smooth=smooth)
    if agg.empty:
        raise NoData(f"no {value} measured yet")
    keys = sorted(
        agg[["setting", "gamma"]].drop_duplicates().itertuples(index=False),
        key=lambda k: (setting_rank(k[0]), k[1]),
    )
    groups = [(label(s, g), agg[(agg["setting"] == s) & (agg["gamma"] == g)]) for s, g in keys]
    groups, said = _lines(groups)
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, d in groups:
        _band(ax, d, name, _top(value))
    ax.set(
        xlabel="iteration",
        ylabel=ylabel or YLABELS.get(value, value),
        title=f"{YLABELS.get(value, value)} ({said})",
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def plot_curves(
    metrics: pd.DataFrame,
    out_png: str | Path,
    value: str = "val_acc",
    smooth: int = 1,
    ylabel: str | None = None,
) -> Path:
    """A line per (setting, gamma) of ``value`` over iterations, mean ± SD over seeds (Fig. 3a)."""
    return save_figure(curves_figure(metrics, value, smooth, ylabel), out_png)


STEPS_WINDOW = 25
"""Iterations in the trailing mean of Fig. 3b's training steps (analysis.headline's window)."""


def plot_steps(metrics: pd.DataFrame, out_png: str | Path, smooth: int = STEPS_WINDOW) -> Path:
    """Average sender steps of the training games over iterations, a trailing mean over
    ``smooth`` iterations (Fig. 3b). The training games are played at every iteration, so the
    early rise shows; validation (``val_steps``) comes every ``val_every`` iterations and can
    miss it."""
    ylabel = f"average steps (training games, {smooth}-iteration mean)" if smooth > 1 else None
    return plot_curves(metrics, out_png, value="train_steps", smooth=smooth, ylabel=ylabel)


def kstep_figure(
    metrics: pd.DataFrame,
    setting: str,
    gamma: float | None = None,
    smooth: int = 1,
    probe: str = "val_acc",
):
    """The figure of ``plot_kstep``: a line per k, the probe named under the title."""
    cols = kstep_columns(probe)
    d = metrics[metrics["setting"] == setting]
    if d.empty:
        raise NoData(f"no metrics of setting {setting!r}")
    gammas = sorted(d["gamma"].unique())
    if gamma is None:
        gamma = next((g for g in gammas if math.isclose(g, DEFAULT_GAMMA)), gammas[0])
    d = d[d["gamma"] == gamma]
    groups = []
    for col in cols:
        agg = over_seeds(d, col, smooth=smooth)
        if not agg.empty:
            groups.append((f"{col.rsplit('_', 1)[1]}-step", agg))
    if not groups:
        raise NoData(f"no k-step accuracies ({probe}_k) of {label(setting, gamma)} yet")
    groups, said = _lines(groups)
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, agg in groups:
        _band(ax, agg, name, top=1.0)
    ax.set(xlabel="iteration", ylabel="prediction accuracy")
    ax.set_title(
        f"k-step prediction accuracy, {label(setting, gamma)} ({said})\n{KSTEP_PROBES[probe]}",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def plot_kstep(
    metrics: pd.DataFrame,
    setting: str,
    out_png: str | Path,
    gamma: float | None = None,
    smooth: int = 1,
    probe: str = "val_acc",
) -> Path:
    """The k-step probe of one setting over iterations, k = 1, 3, 5, 7 (the receiver choosing
    after k steps, early decision off; Fig. 3c). ``probe``: ``val_acc`` (ours, the default: its
    argmax among the M images) or ``val_ref_acc`` (the reference's: its argmax over all M + 1
    actions, a wait counting as a failure). ``gamma`` defaults to 0.85 if that setting ran at
    it, else its lowest gamma."""
    return save_figure(kstep_figure(metrics, setting, gamma, smooth, probe), out_png)

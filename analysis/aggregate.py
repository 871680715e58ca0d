"""Aggregates over seeds, and the names settings go by in plots and tables."""

from __future__ import annotations

import math
from collections.abc import Sequence

import pandas as pd

DEFAULT_GAMMA = 0.85
"""The paper's gamma: a setting at this gamma is labelled by its name alone."""

SETTING_ORDER = ("complete", "max-step", "sender-fixed", "one-step", "retrieve", "cumulative")

SPLIT_TITLES = {
    "seen": "seen",
    "unseen_instance": "unseen instance",
    "unseen_class": "unseen class",
}
"""The test splits (trainables.results.columns.SPLITS) in words, as figures and tables name them."""


def split_title(split: str) -> str:
    """``unseen class`` for ``unseen_class``; any other name with its underscores as spaces."""
    return SPLIT_TITLES.get(split, split.replace("_", " "))


def count(n: int, noun: str) -> str:
    """``1 trial``, ``3 trials``, ``0 trials``."""
    n = int(n)
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def seeds(n: int) -> str:
    """``1 seed``, ``3 seeds``."""
    return count(n, "seed")


def label(setting: str, gamma: float) -> str:
    """``complete`` at the paper's gamma 0.85, ``complete (γ=0.95)`` at any other.

    A pure function of its arguments, so one (setting, gamma) reads the same in every plot and
    table of every experiment (the paper's complete95 is ``complete (γ=0.95)``)."""
    if gamma is None or (isinstance(gamma, float) and math.isnan(gamma)):
        return setting
    if math.isclose(gamma, DEFAULT_GAMMA):
        return setting
    return f"{setting} (γ={gamma:g})"


def setting_rank(setting: str) -> tuple[int, str]:
    """Sort key: the paper's order of settings, then others by name."""
    order = {s: i for i, s in enumerate(SETTING_ORDER)}
    return (order.get(setting, len(order)), setting)


def sort_settings(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` ordered by setting (paper order), then gamma."""
    key = df["setting"].map(lambda s: setting_rank(s)[0])
    return (
        df.assign(_rank=key)
        .sort_values(["_rank", "setting", "gamma"], kind="stable")
        .drop(columns="_rank")
        .reset_index(drop=True)
    )


def at_point(evals: pd.DataFrame, at: int | None = None) -> pd.DataFrame:
    """The evaluation rows of Table 1 and the comparisons: each trial's at iteration ``at`` (a
    trial with none there left out), or without ``at`` each trial's last evaluation point."""
    if evals.empty:
        return evals
    if at is not None:
        return evals[evals["iteration"] == at]
    last = evals.groupby("trial")["iteration"].transform("max")
    return evals[evals["iteration"] == last]


def over_seeds(
    df: pd.DataFrame,
    value: str,
    by: Sequence[str] = ("setting", "gamma", "iteration"),
    smooth: int = 1,
) -> pd.DataFrame:
    """Mean and sample SD (ddof=1) of ``value`` across seeds at every ``by`` point.

    Rows where ``value`` is NaN are dropped first (val_* exist only every val_every iterations).
    ``smooth`` > 1 takes a trailing rolling mean over each trial's remaining points, in iteration
    order, before aggregating. Returns ``by`` + ``mean``, ``sd`` (NaN for one seed), ``n_seeds``
    (trials present at that point: a missing seed shows, it is not averaged away)."""
    by = list(by)
    d = df.dropna(subset=[value])
    trial = ["trial"] if "trial" in d else [c for c in by if c != "iteration"] + ["seed"]
    if smooth > 1:
        order = [*trial, "iteration"] if "iteration" in d else trial
        d = d.sort_values(order, kind="stable")
        d = d.assign(
            **{
                value: d.groupby(trial, sort=False)[value].transform(
                    lambda s: s.rolling(smooth, min_periods=1).mean()
                )
            }
        )
    count = trial[0] if trial == ["trial"] else "seed"
    g = d.groupby(by, sort=True, dropna=False)
    out = g[value].agg(mean="mean", sd="std").reset_index()  # pandas std: ddof=1
    out["n_seeds"] = g[count].nunique().to_numpy().astype("int64")
    return out

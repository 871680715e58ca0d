"""Table 1: test accuracy (mean ± SD over seeds, and a bootstrap interval of the mean) and
average steps per setting and split."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from analysis import stats
from analysis.aggregate import SPLIT_TITLES, at_point, label, sort_settings
from trainables.results.columns import SPLITS

TABLE1_COLUMNS = [
    "setting", "gamma", "label", "split", "acc_mean", "acc_sd", "acc_ci_low", "acc_ci_high",
    "steps_mean", "steps_sd", "n_seeds", "iteration_min", "iteration_max",
]  # fmt: skip
NOTE = (
    "Accuracy in % as mean ± SD over seeds (SD in percentage points too; the paper writes its SD "
    "as a fraction: 0.01 there is 1.00 here), average sender steps in parentheses."
)
CI_NOTE = (
    f"In square brackets: the {100 * stats.LEVEL:.0f} % confidence interval of the mean accuracy, "
    f"a percentile bootstrap over seeds ({stats.RESAMPLES:,} resamples, RNG seed {stats.SEED}), "
    f"where a cell has at least {stats.MIN_SEEDS} seeds; none with fewer, as one seed has no "
    "spread to resample and two give only their own two values as the interval. At 3 seeds it "
    "is the range of the three (each extreme drawn three times has probability 1/27, above "
    "2.5 %), a rough guide that narrows from 4 seeds up."
)


def table1(evals: pd.DataFrame, at: int | None = None) -> pd.DataFrame:
    """One row per (setting, gamma, split), accuracies as fractions.

    Each trial contributes its evaluation at ``at``; a trial that has none there is left out (its
    absence shows in ``n_seeds``). Without ``at``, each trial contributes its last evaluation
    point (``iteration_min``/``iteration_max`` show whether trials stand at different points).
    ``acc_ci_low``/``acc_ci_high``: ``stats.bootstrap_ci`` of the accuracies over seeds (NaN
    where fewer than ``stats.MIN_SEEDS``)."""
    d = at_point(evals, at)
    if d.empty:
        return pd.DataFrame(columns=TABLE1_COLUMNS)
    g = d.groupby(["setting", "gamma", "split"], sort=False)
    out = g.agg(
        acc_mean=("acc", "mean"),
        acc_sd=("acc", "std"),
        steps_mean=("steps", "mean"),
        steps_sd=("steps", "std"),
        n_seeds=("trial", "nunique"),
        iteration_min=("iteration", "min"),
        iteration_max=("iteration", "max"),
    ).reset_index()
    ci = {k: stats.bootstrap_ci(a) for k, a in g["acc"]}
    keys = list(zip(out["setting"], out["gamma"], out["split"]))
    out["acc_ci_low"] = [ci[k][0] for k in keys]
    out["acc_ci_high"] = [ci[k][1] for k in keys]
    out["label"] = [label(s, g) for s, g in zip(out["setting"], out["gamma"])]
    out["_split"] = out["split"].map({s: i for i, s in enumerate(SPLITS)}).fillna(len(SPLITS))
    out = sort_settings(out.sort_values("_split", kind="stable")).drop(columns="_split")
    return out[TABLE1_COLUMNS]


def cell(
    acc_mean: float,
    acc_sd: float,
    steps_mean: float,
    ci_low: float = math.nan,
    ci_high: float = math.nan,
) -> str:
    """``98.07 ± 1.00 [96.90, 99.10] (1.03)``: accuracy, SD and the interval of the mean in %,
    steps; ``–`` for an SD of one seed, no interval where there is none (NaN)."""
    sd = "–" if acc_sd is None or math.isnan(acc_sd) else f"{100 * acc_sd:.2f}"
    ci = "" if _nan(ci_low) or _nan(ci_high) else f" [{100 * ci_low:.2f}, {100 * ci_high:.2f}]"
    return f"{100 * acc_mean:.2f} ± {sd}{ci} ({steps_mean:.2f})"


def _nan(x: float | None) -> bool:
    return x is None or math.isnan(x)


def to_markdown(table: pd.DataFrame) -> str:
    """The paper's layout: a row per setting, columns seen / unseen instance / unseen class, then
    the seeds behind each cell and the evaluation iteration(s); under it, the interval's method
    and which rows have cells too small for one."""
    head = ["setting", *SPLIT_TITLES.values(), "seeds", "iteration"]
    lines = [f"_{NOTE}_", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    if table.empty:
        return "\n".join([*lines, "| (no evaluations yet) |" + " |" * (len(head) - 1)]) + "\n"
    few = [
        name
        for name, rows in table.groupby("label", sort=False)
        if rows["n_seeds"].min() < stats.MIN_SEEDS
    ]
    for name, rows in table.groupby("label", sort=False):
        by = {r.split: r for r in rows.itertuples()}
        cells = [
            cell(r.acc_mean, r.acc_sd, r.steps_mean, r.acc_ci_low, r.acc_ci_high)
            if (r := by.get(s)) is not None
            else "–"
            for s in SPLIT_TITLES
        ]
        seeds = sorted({int(r.n_seeds) for r in by.values()})
        lo, hi = int(rows["iteration_min"].min()), int(rows["iteration_max"].max())
        its = str(hi) if lo == hi else f"{lo}–{hi}"
        n = "/".join(str(int(by[s].n_seeds)) if s in by else "0" for s in SPLIT_TITLES)
        lines.append(
            f"| {name} | "
            + " | ".join(cells)
            + f" | {seeds[0] if len(seeds) == 1 else n} | {its} |"
        )
    lines += ["", f"_{CI_NOTE}_"]
    if few:
        lines += [
            "",
            f"_No interval where a cell has fewer than {stats.MIN_SEEDS} seeds: in the row of "
            f"{', '.join(few)}._",
        ]
    return "\n".join(lines) + "\n"


def write_csv(table: pd.DataFrame, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False)
    return path

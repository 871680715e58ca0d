"""The headline numbers of an experiment, trial by trial: what docs/results.md reports.

For each trial: the last evaluation point's accuracy on the three test splits and its steps on
the seen games, and whether its training steps rose then fell (the paper's Fig. 3b): the
peak of the ``window``-iteration rolling mean of ``train_steps`` stands at least ``margin``
steps above both its first and its last window. ``python -m analysis.headline DIR`` prints the
table; tests/test_results_data.py rebuilds docs/results.md's tables from the committed
Parquet with it.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pandas as pd

from analysis.aggregate import DEFAULT_GAMMA, label, seeds, setting_rank
from analysis.load import load

WINDOW = 25
MARGIN = 0.5


def rise_and_fall(steps: pd.Series, window: int = WINDOW) -> tuple[float, float, float]:
    """(first, peak, last) of the ``window``-iteration rolling mean of a trial's steps,
    ``steps`` indexed by iteration in order."""
    rolled = steps.rolling(window).mean().dropna()
    if rolled.empty:
        return float("nan"), float("nan"), float("nan")
    return float(rolled.iloc[0]), float(rolled.max()), float(rolled.iloc[-1])


def headline(path: str | Path, window: int = WINDOW, margin: float = MARGIN) -> pd.DataFrame:
    """One row per trial of the experiment at ``path``, in the paper's order of settings."""
    res = load(path)
    rows = []
    for trial, ev in res.evals.groupby("trial"):
        last = ev[ev["iteration"] == ev["iteration"].max()].set_index("split")
        m = res.metrics[res.metrics["trial"] == trial].sort_values("iteration")
        first, peak, end = rise_and_fall(m.set_index("iteration")["train_steps"], window)
        rows.append({
            "trial": trial,
            "setting": last["setting"].iloc[0],
            "seed": int(last["seed"].iloc[0]),
            "gamma": float(last["gamma"].iloc[0]),
            "iteration": int(last["iteration"].iloc[0]),
            "seen": float(last.loc["seen", "acc"]),
            "unseen_instance": float(last.loc["unseen_instance", "acc"]),
            "unseen_class": float(last.loc["unseen_class", "acc"]),
            "steps": float(last.loc["seen", "steps"]),
            "steps_first": first,
            "steps_peak": peak,
            "steps_last": end,
            "rise_and_fall": bool(peak - first >= margin and peak - end >= margin),
        })
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    out["_rank"] = out["setting"].map(setting_rank)
    return out.sort_values(["_rank", "gamma", "seed"]).drop(columns="_rank").reset_index(drop=True)


def to_markdown(table: pd.DataFrame) -> str:
    """The table as docs/results.md shows it: accuracies in %, steps to two decimals; a trial
    at a gamma other than the paper's 0.85 is named as every table names it
    (``complete (γ=0.95)``)."""
    head = ("| setting | seed | iteration | seen % | unseen instance % | unseen class % | "
            "steps (seen) | train steps: first / peak / last | rose then fell |")
    lines = [head, "|" + "---|" * 9]
    for r in table.itertuples():
        lines.append(
            f"| {label(r.setting, r.gamma)} | {r.seed} | {r.iteration} | {100 * r.seen:.1f} | "
            f"{100 * r.unseen_instance:.1f} | {100 * r.unseen_class:.1f} | {r.steps:.2f} | "
            f"{r.steps_first:.2f} / {r.steps_peak:.2f} / {r.steps_last:.2f} | "
            f"{'yes' if r.rise_and_fall else 'no'} |"
        )
    return "\n".join(lines)


PASS = {"complete": (">=", 0.80), "one-step": ("<=", 0.45)}
"""The contrast's targets on the seen test games: complete learns, one-step does not
(the targets line of docs/results.md)."""


def targets(table: pd.DataFrame) -> str:
    """One line: for each setting with a target, on how many of its seeds it is met, at the
    paper's gamma 0.85 (the targets' own; a gamma-0.95 trial is not one of its seeds)."""
    if table.empty:
        return ""
    parts = []
    at_default = table["gamma"].map(lambda g: math.isclose(g, DEFAULT_GAMMA))
    for setting, (op, bound) in PASS.items():
        d = table[(table["setting"] == setting) & at_default]
        if d.empty:
            continue
        met = d["seen"] >= bound if op == ">=" else d["seen"] <= bound
        which = ", ".join(str(s) for s in d.loc[met, "seed"]) or "none"
        parts.append(
            f"{setting} {op} {100 * bound:.0f} % seen on {int(met.sum())} of {len(d)} seeds run "
            f"(met: {which})"
        )
    return "Targets: " + "; ".join(parts) + "." if parts else ""


def _cell(mean: float, sd: float) -> str:
    """``mean ± sd`` to two decimals; the mean alone where every seed gives the same number
    (the images' semanticity does not depend on the classifier's split)."""
    return f"{mean:.2f}" if not sd or pd.isna(sd) else f"{mean:.2f} ± {sd:.2f}"


def convention_rows(symbolicity: pd.DataFrame, semanticity: pd.DataFrame) -> list[str]:
    """docs/results.md's convention table rows, as far as they are ours: per setting of the
    aggregates ``analysis.conventions.convention_metrics`` returns (or their CSVs,
    ``analyze --conventions both``), symbolicity then semanticity under our measure then the
    reference's, mean ± SD over seeds. Each row is the start of the page's row: the paper's
    column follows it there."""
    rows = []
    key = ["measure", "setting"]
    sym, sem = symbolicity.set_index(key), semanticity.set_index(key)
    for setting in symbolicity["setting"].drop_duplicates():
        cells = [
            _cell(t.loc[(m, setting), "mean"], t.loc[(m, setting), "sd"])
            for t in (sym, sem)
            for m in ("ours", "reference")
        ]
        n = int(sym.loc[("ours", setting), "n_seeds"])
        name = setting if setting == "images" else f"{setting} ({seeds(n)})"
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    return rows


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m analysis.headline EXPERIMENT_DIR", file=sys.stderr)
        return 2
    table = headline(args[0])
    print(to_markdown(table))
    print()
    print(targets(table))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Validation accuracy and steps of single trials (``sketchsweep trial --out DIR``), a line each.

    python scripts/plot_runs.py OUT_PREFIX DIR [DIR ...]

writes OUT_PREFIX_curves.png and OUT_PREFIX_steps.png and prints, per trial, the test games
at its last test point and its best and last-five validation accuracy.
"""

from __future__ import annotations

import sys

import pandas as pd

from analysis.curves import plot_curves


def main(prefix: str, runs: list[str]) -> None:
    frames = []
    for run in runs:
        m = pd.read_parquet(f"{run}/metrics")
        v = m.dropna(subset=["val_acc"])
        best = v.loc[v["val_acc"].idxmax()]
        e = pd.read_parquet(f"{run}/evals")
        last = e[e["iteration"] == e["iteration"].max()].set_index("split")
        tests = ", ".join(f"{s} {100 * r.acc:.2f} ({r.steps:.2f})" for s, r in last.iterrows())
        print(
            f"{run}: iteration {int(m['iteration'].max())}; tests at {int(last['iteration'].iloc[0])}: "
            f"{tests}; best val {best.val_acc:.3f} ({int(best.iteration)}), "
            f"last 5 val {v['val_acc'].tail(5).mean():.3f}"
        )
        m["setting"] = m["setting"] + " seed " + m["seed"].astype(str)  # a line per trial
        m["seed"] = 0
        frames.append(m)
    m = pd.concat(frames, ignore_index=True)
    print(plot_curves(m, f"{prefix}_curves.png"))
    print(plot_curves(m, f"{prefix}_steps.png", value="val_steps"))


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2:])

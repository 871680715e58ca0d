"""analysis.tables: Table 1 numbers, the 'at' rule and the markdown cells."""

from __future__ import annotations

import numpy as np
import pytest
from analysis_fakes import eval_acc

from analysis.load import load
from analysis.tables import cell, table1, to_markdown, write_csv
from trainables.results.columns import point_part


def test_table1_at_the_last_point(experiment):
    t = table1(load(experiment).evals)
    assert len(t) == 3 * 3
    r = t[
        (t["setting"] == "complete") & (t["gamma"] == 0.85) & (t["split"] == "unseen_instance")
    ].iloc[0]
    accs = [eval_acc("complete", s, 40, "unseen_instance") for s in (0, 1, 2)]
    assert r["acc_mean"] == pytest.approx(np.mean(accs))
    assert r["acc_sd"] == pytest.approx(np.std(accs, ddof=1))
    assert r["steps_mean"] == pytest.approx(np.mean([2.0, 3.0, 4.0]))
    assert r["n_seeds"] == 3 and r["iteration_max"] == 40
    assert t["label"].tolist()[:3] == ["complete"] * 3
    assert t["split"].tolist()[:3] == ["seen", "unseen_instance", "unseen_class"]


def test_table1_at_excludes_trials_without_that_point(experiment):
    (experiment / "evals" / point_part("complete_s2_g0.85", 20)).unlink()
    evals = load(experiment).evals
    t = table1(evals, at=20)
    r = t[(t["label"] == "complete") & (t["split"] == "seen")].iloc[0]
    assert r["n_seeds"] == 2
    assert r["acc_mean"] == pytest.approx(
        np.mean([eval_acc("complete", s, 20, "seen") for s in (0, 1)])
    )
    assert table1(evals, at=999).empty


def test_markdown_cells_in_percent(experiment, tmp_path):
    t = table1(load(experiment).evals)
    md = to_markdown(t)
    # complete seen at 40: accs 0.54, 0.56, 0.58 -> 56.00 ± 2.00, steps 1, 2, 3 -> 2.00; the
    # bootstrap interval of three seeds is their range, [54.00, 58.00]
    assert (
        "| complete | 56.00 ± 2.00 [54.00, 58.00] (2.00) | 46.00 ± 2.00 [44.00, 48.00] (3.00) "
        "| 36.00 ± 2.00 [34.00, 38.00] (4.00) | 3 | 40 |" in md
    )
    assert "| complete (γ=0.95) |" in md and "percentage points" in md
    assert "percentile bootstrap over seeds (10,000 resamples, RNG seed 0)" in md
    assert md.index("percentile bootstrap") > md.index("| complete |")  # a note under the table
    assert "No interval where" not in md  # every cell has 3 seeds
    assert cell(0.9807, float("nan"), 1.03) == "98.07 ± – (1.03)"
    assert cell(0.9807, 0.01, 1.03, 0.969, 0.991) == "98.07 ± 1.00 [96.90, 99.10] (1.03)"
    csv = write_csv(t, tmp_path / "t.csv")
    assert csv.read_text().splitlines()[0].startswith("setting,gamma,label,split,acc_mean")


def test_interval_only_from_three_seeds(experiment):
    evals = load(experiment).evals
    evals = evals[(evals["setting"] != "max-step") | (evals["seed"] < 2)]  # max-step: 2 seeds
    t = table1(evals)
    full = t[t["label"] == "complete"]
    assert full["acc_ci_low"].tolist() == pytest.approx(full["acc_mean"] - 0.02)
    assert full["acc_ci_high"].tolist() == pytest.approx(full["acc_mean"] + 0.02)
    two = t[t["label"] == "max-step"]
    assert (two["n_seeds"] == 2).all() and two[["acc_ci_low", "acc_ci_high"]].isna().all().all()
    md = to_markdown(t)
    row = next(ln for ln in md.splitlines() if ln.startswith("| max-step |"))
    assert "[" not in row and row.startswith("| max-step | 35.00 ± 1.41 (1.50) |")
    assert "_No interval where a cell has fewer than 3 seeds: in the row of max-step._" in md
    assert "none with fewer, as one seed has no spread" in md


def test_empty_evals():
    from analysis.load import EVALS_COLUMNS, empty

    t = table1(empty(EVALS_COLUMNS))
    assert t.empty and "no evaluations yet" in to_markdown(t)

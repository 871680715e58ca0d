"""analysis.tables: Table 1 numbers, the 'at' rule and the markdown cells."""

from __future__ import annotations

import numpy as np
import pytest
from analysis_fakes import eval_acc

from analysis.load import load
from analysis.tables import cell, table1, to_markdown, write_csv
from trainables.columns import point_part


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
    # complete seen at 40: accs 0.54, 0.56, 0.58 -> 56.00 ± 2.00, steps 1, 2, 3 -> 2.00
    assert (
        "| complete | 56.00 ± 2.00 (2.00) | 46.00 ± 2.00 (3.00) | 36.00 ± 2.00 (4.00) | 3 | 40 |"
        in md
    )
    assert "| complete (γ=0.95) |" in md and "percentage points" in md
    assert cell(0.9807, float("nan"), 1.03) == "98.07 ± – (1.03)"
    csv = write_csv(t, tmp_path / "t.csv")
    assert csv.read_text().splitlines()[0].startswith("setting,gamma,label,split,acc_mean")


def test_empty_evals():
    from analysis.load import EVALS_COLUMNS, empty

    t = table1(empty(EVALS_COLUMNS))
    assert t.empty and "no evaluations yet" in to_markdown(t)

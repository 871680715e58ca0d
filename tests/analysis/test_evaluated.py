"""What ``sketchsweep evaluate`` wrote, read back: the cross-play matrices and their summary,
the matrix of settings, the newcomer table (all against numbers worked out by hand from
analysis_fakes' known values), and their sections in report.md and report.html."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from analysis_fakes import make_experiment, write_crossplay, write_newcomer
from test_analyze import HOOKS

from analysis import cli, crossplay, evaluated, newcomer
from analysis.load import EVALS_COLUMNS
from trainables.results.columns import point_part

SEEDS = (0, 1, 2)
BOTH = [(s, 0.85, seed) for s in ("complete", "max-step") for seed in SEEDS]


def test_cross_play_matrix_and_summary(tmp_path):
    ev = evaluated.load_evaluated(tmp_path, where=str(write_crossplay(tmp_path, BOTH)))
    assert len(ev.cross) == 36 and ev.cross["acc"].dtype == "float64"
    acc, steps = crossplay.matrices(ev.cross)[("complete", 0.85)]
    # 0.9 on the diagonal; off it 0.3 + 0.1 (sender seed) + 0.05 (receiver seed)
    assert acc.to_numpy() == pytest.approx(
        np.array([[0.9, 0.35, 0.40], [0.40, 0.9, 0.50], [0.50, 0.55, 0.9]]))  # fmt: skip
    assert steps.loc[2].tolist() == pytest.approx([1.2] * 3)  # the sender's 1 + seed / 10
    s = crossplay.summary(ev.cross).set_index("label")
    c = s.loc["complete"]
    # off the diagonal: (0.35 + 0.40 + 0.40 + 0.50 + 0.50 + 0.55) / 6 = 0.45
    assert (c["self_acc"], c["other_acc"], c["gap"]) == pytest.approx((0.9, 0.45, 0.45))
    assert (c["self_steps"], c["other_steps"], c["n_other"]) == pytest.approx((1.1, 1.1, 6))
    md = crossplay.to_markdown(crossplay.summary(ev.cross))
    assert "| complete | 3 | 40 | 90.00 (1.10) | 45.00 (1.10) | +45.00 pp |" in md

    m = crossplay.settings_matrix(ev.cross)
    assert list(m.index) == list(m.columns) == ["complete", "max-step"]
    # a setting with itself: its off-diagonal mean; with the other: all 9 pairs, 0.2 below:
    # (3 * 0.9 + 2.70) / 9 - 0.2 = 0.4
    assert m.to_numpy() == pytest.approx(np.array([[0.45, 0.4], [0.4, 0.45]]))
    within = ev.cross[ev.cross["sender_setting"] == ev.cross["receiver_setting"]]
    assert crossplay.settings_matrix(within).empty  # nothing crosses settings
    assert crossplay.summary(ev.cross, at=7).empty


def test_newcomer_table(tmp_path):
    write_newcomer(tmp_path, "complete", SEEDS)
    ev = evaluated.load_evaluated(tmp_path, where=str(tmp_path))
    t = newcomer.table(ev.newcomer)
    assert set(t["k"]) == {2}  # each trial's largest k: the whole drawing
    r = t.set_index(["sender", "split", "updates"]).loc[("trained", "seen", 100)]
    # 0.4 + 0.1 (trained) + 0.01 seed + 100 / 1000, over seeds 0, 1, 2: 0.61 ± 0.01
    assert (r["acc_mean"], r["acc_sd"], r["n_seeds"]) == pytest.approx((0.61, 0.01, 3))
    md = newcomer.to_markdown(t)
    assert (
        "| sender | seen @10 | seen @100 | unseen instance @10 | unseen instance @100 | seeds |"
        in md
    )
    assert (
        "| pretrained (iteration 0) | 42.00 ± 1.00 | 51.00 ± 1.00 | 37.00 ± 1.00 | 46.00 ± 1.00 | 3 |"
        in md
    )
    assert (
        "| trained (iteration 40) | 52.00 ± 1.00 | 61.00 ± 1.00 | 47.00 ± 1.00 | 56.00 ± 1.00 | 3 |"
        in md
    )
    assert "| trained − pretrained | +10.00 pp | +10.00 pp | +10.00 pp | +10.00 pp | |" in md
    k1 = newcomer.table(ev.newcomer, k=1)
    assert (k1["acc_mean"] == 0).all() and newcomer.table(ev.newcomer, at=7).empty


def _evaluation_set(folder, note: str) -> None:
    """An evaluation set of two seeds of complete, unseen-class games only."""
    (folder / "evals").mkdir(parents=True)
    rows = [{"trial": f"complete_s{s}_g0.85", "setting": "complete", "seed": s, "gamma": 0.85,
             "iteration": 40, "split": "unseen_class", "acc": 0.25 + 0.1 * s, "steps": 2.0,
             "games": 30} for s in (0, 1)]  # fmt: skip
    for r in rows:
        pd.DataFrame([r]).astype(EVALS_COLUMNS).to_parquet(
            folder / "evals" / point_part(r["trial"], 40), index=False)  # fmt: skip
    trials = {r["trial"]: {"iteration": 40, "splits": ["unseen_class"], "note": note} for r in rows}
    (folder / "evaluation.json").write_text(json.dumps({"dataset": "/d/other", "trials": trials}))


def test_analyze_shows_what_evaluate_wrote_beside_the_experiment(tmp_path):
    exp = make_experiment(tmp_path / "exp", keys=(("complete", 0.85), ("max-step", 0.85)))
    beside = tmp_path / "exp-evaluate"  # evaluate's default --out
    write_crossplay(beside, BOTH)
    write_newcomer(beside, "complete", SEEDS)
    _evaluation_set(beside / "on_other", "other: its classes differ: unseen-class games only")
    out = tmp_path / "out"
    assert cli.main([str(exp), "--out", str(out)], **HOOKS) == 0
    md = (out / "report.md").read_text()
    assert "## Notes" not in md, md
    cross = md.index("## Cross-play: how private")
    assert md.index("## Evolution of the final canvases") < cross < md.index("## A new participant")
    assert "| complete | 3 | 40 | 90.00 (1.10) | 45.00 (1.10) | +45.00 pp |" in md
    assert "| max-step | 3 | 40 | 90.00 (1.10) | 45.00 (1.10) | +45.00 pp |" in md
    for png in ("crossplay_complete_g0.85.png", "crossplay_max-step_g0.85.png",
                "crossplay_settings.png"):  # fmt: skip
        assert f"]({png})" in md and (out / png).stat().st_size > 0
    assert (
        "| sender \\ receiver | complete | max-step |\n|---|---|---|\n| complete | 45.00 | 40.00 |"
        in md
    )
    assert "| trained − pretrained | +10.00 pp |" in md
    assert "## Evaluation set `on_other`: the pairs on `/d/other`" in md
    assert "- other: its classes differ: unseen-class games only" in md
    assert "| complete | – | – | 30.00 ± 7.07 (2.00) | 2 | 40 |" in md  # (0.25, 0.35)
    page = (out / "report.html").read_text()
    assert page.count('<img class="figure" src="data:image/png;base64,') >= 3 + 4
    assert "<td>trained − pretrained</td>" in page and "Evaluation set" in page

    # nothing evaluated: a pointer, no notes; a stale heat map goes
    (out / "crossplay_old.png").write_bytes(b"x")
    plain = make_experiment(tmp_path / "plain", keys=(("complete", 0.85),), seeds=(0,))
    assert cli.main([str(plain), "--out", str(out)], **HOOKS) == 0
    md = (out / "report.md").read_text()
    assert "_not played: `python -m sketchsweep evaluate EXPERIMENT_DIR --cross`" in md
    assert "_not trained: `python -m sketchsweep evaluate EXPERIMENT_DIR --newcomer`" in md
    assert "## Notes" not in md and not list(out.glob("crossplay_*.png"))


def test_an_evaluation_set_has_a_report_of_its_own(tmp_path):
    _evaluation_set(tmp_path / "on_other", "other: unseen-class games only")
    out = tmp_path / "out"
    assert cli.main([str(tmp_path / "on_other"), "--out", str(out)]) == 0
    md = (out / "report.md").read_text()
    assert md.startswith("# sketchsweep evaluation") and "/d/other" in md
    assert "complete_s1_g0.85 at iteration 40: other: unseen-class games only" in md
    assert "| complete | – | – | 30.00 ± 7.07 (2.00) | 2 | 40 |" in md
    assert (out / "report.html").is_file()
    assert math.isclose(evaluated.load_set(str(tmp_path / "on_other")).evals["acc"].sum(), 0.6)

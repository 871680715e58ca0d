"""analyze on a stopped sweep: where each trial stands, from the sweep's own files, never
"running"; trials tested only at iteration 0 left out of Table 1 and the conventions."""

from __future__ import annotations

import json
import re

import pandas as pd
from analysis_fakes import (
    fake_images,
    fake_vectors,
    make_experiment,
    write_point_zero,
    write_sweep_state,
)

from analysis import cli
from analysis.conventions import pixel_features
from analysis.load import load
from analysis.status import trial_status, untrained

HOOKS = {"features_fn": pixel_features, "vectors_fn": fake_vectors, "images_fn": fake_images}

GRID = {"name": "stopped", "settings": ["complete", "max-step"], "seeds": [0, 1, 2, 3, 4],
        "gammas": [0.85], "preset": "quick", "overrides": {"iterations": 40}}  # fmt: skip


def stopped_sweep(root):
    """A sweep whose driver is gone: complete s0 finished (40 of 40), s1 failed at 30, s2
    stopped by its launch at 25 (TERMINATED), s3 played its iteration-0 tests and no more
    (Tune last saw it RUNNING), s4 and max-step s0 never started (max-step s1-s4 are only in
    grid.json: Tune had not created them)."""
    for seed, its in ((0, 40), (1, 30), (2, 25)):
        make_experiment(root, keys=(("complete", 0.85),), seeds=(seed,), iterations=its,
                        planned=40)  # fmt: skip
    write_point_zero(root, "complete", 3, 0.85, planned=40)
    write_sweep_state(
        root,
        {
            "complete_s0_g0.85": ("TERMINATED", 40, 40, None),
            "complete_s1_g0.85": ("ERROR", 30, 40, "RuntimeError: training diverged at 31"),
            "complete_s2_g0.85": ("TERMINATED", 25, 40, None),
            "complete_s3_g0.85": ("RUNNING", 0, 40, None),
            "complete_s4_g0.85": ("PENDING", None, 40, None),
            "max-step_s0_g0.85": ("PENDING", None, 40, None),
        },
        grid=GRID,
    )
    # an older state, of before the driver went on: the newest is the one read
    older = {"trial_data": [], "runner_data": {}, "stats": {}}
    (root / "experiment_state-2026-12-17_19-00-00.json").write_text(json.dumps(older))
    return root


def test_each_trial_of_a_stopped_sweep_is_where_its_files_say(tmp_path):
    st = trial_status(load(stopped_sweep(tmp_path / "stopped"))).set_index("trial")
    assert list(st.index[:5]) == [f"complete_s{s}_g0.85" for s in range(5)]  # grid.json's order
    assert len(st) == 10
    assert st.loc["complete_s0_g0.85", "status"] == "finished"
    assert st.loc["complete_s1_g0.85", ["status", "error"]].tolist() == [
        "failed",
        "RuntimeError: training diverged at 31",
    ]
    assert st.loc["complete_s2_g0.85", "status"] == "stopped"
    assert st.loc["complete_s3_g0.85", "status"] == "not finished"
    never = ["complete_s4_g0.85", *(f"max-step_s{s}_g0.85" for s in range(5))]
    assert (st.loc[never, "status"] == "never started").all()
    assert st["iteration"].to_dict() == {
        **dict.fromkeys(never, 0), "complete_s0_g0.85": 40, "complete_s1_g0.85": 30,
        "complete_s2_g0.85": 25, "complete_s3_g0.85": 0,
    }  # fmt: skip
    assert (st["iterations"] == 40).all()  # from configs, Tune's state, or grid.json
    assert st["written"].notna().sum() == 3  # the three with metrics


def test_a_trial_folder_without_tune_is_not_finished_never_running(tmp_path):
    """``sketchsweep trial --out DIR`` short of its iterations: no Tune, no grid.json."""
    exp = make_experiment(tmp_path / "t", keys=(("complete", 0.85),), seeds=(0,),
                          iterations=12, planned=100)  # fmt: skip
    st = trial_status(load(exp))
    assert st[["trial", "status", "iteration", "iterations"]].values.tolist() == [
        ["complete_s0_g0.85", "not finished", 12, 100]
    ]


def test_analyze_on_a_stopped_sweep_tells_the_truth(tmp_path):
    exp = stopped_sweep(tmp_path / "stopped")
    assert untrained(load(exp)) == ["complete_s3_g0.85"]
    out = tmp_path / "out"
    assert cli.main([str(exp), "--out", str(out)], **HOOKS) == 0
    md = (out / "report.md").read_text()
    assert not re.search(r"running", md, re.I), md  # no process is: nothing is said to run
    assert "snapshot" not in md
    assert "- trials: 1 finished, 1 failed, 1 stopped, 1 not finished, 6 never started" in md, md
    assert "- **not finished** (1 trial): short of the iterations asked for" in md
    rows = {ln.split(" | ")[0][2:]: ln for ln in md.splitlines() if ln.startswith("| complete_s")}
    assert rows["complete_s1_g0.85"].startswith(
        "| complete_s1_g0.85 | failed: `RuntimeError: training diverged at 31` | 30 of 40 | 20"
    )
    assert "| complete_s2_g0.85 | stopped | 25 of 40 |" in rows["complete_s2_g0.85"]
    assert "| complete_s3_g0.85 | not finished | 0 of 40 | – |" in md
    assert "| complete_s4_g0.85 | never started | 0 of 40 | – |" in md
    # one line says what Table 1 and the conventions leave out; they do
    line = (
        "- Table 1, the comparisons and the conventions leave out 1 trial tested only at "
        "iteration 0, before any training: complete_s3_g0.85"
    )
    assert md.count(line) == 1, md
    t1 = pd.read_csv(out / "table1.csv")
    assert (t1["n_seeds"] == 3).all() and (t1["iteration_min"] == 20).all(), t1
    sym = pd.read_csv(out / "symbolicity.csv").set_index("setting")
    assert sym.loc["complete", "n_seeds"] == 3 and sym.loc["complete", "iteration_min"] == 20
    assert (out / "tsne_complete.png").exists() and (out / "evolution_complete.png").exists()


def test_at_0_asked_for_keeps_the_untrained_trials(tmp_path):
    exp = stopped_sweep(tmp_path / "stopped")
    out = tmp_path / "out"
    assert cli.main([str(exp), "--out", str(out), "--at", "0"], **HOOKS) == 0
    md = (out / "report.md").read_text()
    assert "leave out" not in md
    t1 = pd.read_csv(out / "table1.csv")
    assert t1["iteration_max"].tolist() == [0, 0, 0] and (t1["n_seeds"] == 1).all()


def test_a_finished_sweep_has_no_trials_section_and_waits_for_nothing(tmp_path):
    exp = make_experiment(tmp_path / "e", keys=(("complete", 0.85),), seeds=(0,),
                          iterations=20, sketches=False)  # fmt: skip
    out = tmp_path / "out"
    assert cli.main([str(exp), "--out", str(out)], features_fn=pixel_features) == 0
    md = (out / "report.md").read_text()
    assert "- all trials reached their configured iterations" in md
    assert "## Trials" not in md
    assert "- 1 trial with metrics: 1 (setting, gamma) (complete), seed 0\n" in md
    assert "- conventions: no sketches\n" in md  # finished: not "yet"

"""The analyze command: every output on a full fake experiment, notes on a partial one, errors."""

from __future__ import annotations

import argparse
import shutil

import pandas as pd
import pytest
from analysis_fakes import fake_images, fake_vectors, make_experiment

from analysis import cli
from analysis.conventions import pixel_features

HOOKS = {"features_fn": pixel_features, "vectors_fn": fake_vectors, "images_fn": fake_images}
EVERY = [
    "curves.png",
    "steps.png",
    "kstep.png",
    "kstep_ref.png",
    "table1.csv",
    "table1.md",
    "comparisons.csv",
    "symbolicity.csv",
    "symbolicity.png",
    "semanticity.csv",
    "report.md",
    "report.html",
]


def test_writes_every_output(experiment, tmp_path):
    out = tmp_path / "out"
    assert cli.main(["analyze", str(experiment), "--out", str(out)], **HOOKS) == 0
    for name in EVERY:
        assert (out / name).stat().st_size > 0, name
    for s in ("complete", "complete_g0.95", "max-step"):
        assert (out / f"tsne_{s}.png").exists() and (out / f"evolution_{s}.png").exists()
    assert (out / "tsne_images.png").exists()
    md = (out / "report.md").read_text()
    assert "## Notes" not in md, md
    assert "9 trials" in md and "seeds 0, 1, 2" in md and "all trials reached" in md
    assert "![validation accuracy](curves.png)" in md
    assert "| complete | 56.00 ± 2.00 [54.00, 58.00] (2.00)" in md
    assert "(kstep_ref.png)" in md and "the reference's probe" in md
    # after Table 1: complete vs max-step, 3 seeds each, 20 pp apart on every split (exact p)
    comparisons = md.index("## Settings compared")
    assert md.index("## Table 1") < comparisons < md.index("## Symbolicity")
    assert (
        "| complete | max-step | +20.00 pp, p = 0.1 | +20.00 pp, p = 0.1 | +20.00 pp, p = 0.1 "
        "| 3 vs 3 |" in md[comparisons:]
    )
    assert "| complete | complete (γ=0.95) |" in md[comparisons:]
    assert "No recorded games yet" in (out / "report.html").read_text()  # no games/ here


def test_both_convention_measures_in_the_report(experiment, tmp_path):
    out = tmp_path / "out"
    argv = [str(experiment), "--out", str(out), "--conventions", "both"]
    assert cli.main(argv, **HOOKS) == 0
    md = (out / "report.md").read_text()
    semanticity = md[md.index("## Semanticity") :]
    assert "**ours:" in semanticity and "**the reference's:" in semanticity
    sem = pd.read_csv(out / "semanticity.csv")
    assert sorted(set(sem["measure"])) == ["ours", "reference"]
    # the fake's canvases are too few a class for the reference's 7-a-class classifier: a note
    assert "needs more than 7 canvases a class" in md


def test_partial_sweep_says_where_its_trials_stand_with_notes(tmp_path):
    exp = make_experiment(
        tmp_path / "e",
        seeds=(0, 1),
        iterations=12,
        evals=False,
        sketches=False,
        planned=100,
        keys=(("complete", 0.85),),
    )
    shutil.rmtree(exp / "evals")
    assert cli.main([str(exp)], **HOOKS) == 0
    out = exp / "analysis"
    md = (out / "report.md").read_text()
    assert (
        "- trials: 2 not finished" in md
        and "| complete_s1_g0.85 | not finished | 12 of 100 |" in md
    )
    assert "no evaluations yet" in md and "no sketches yet" in md
    assert (out / "curves.png").exists() and (out / "table1.md").exists()
    assert not (out / "symbolicity.png").exists()


def test_setting_and_at(tmp_path):
    exp = make_experiment(
        tmp_path / "e", keys=(("complete", 0.85), ("max-step", 0.85)), seeds=(0, 1)
    )
    out = tmp_path / "o"
    assert (
        cli.main([str(exp), "--out", str(out), "--setting", "max-step", "--at", "20"], **HOOKS) == 0
    )
    md = (out / "report.md").read_text()
    assert "(max-step)" in md
    rows = [ln for ln in (out / "table1.md").read_text().splitlines() if ln.startswith("| ")]
    assert rows[-1].startswith("| max-step |") and rows[-1].endswith(" | 2 | 20 |")
    assert "fewer than 3 seeds: in the row of complete, max-step" in md  # 2 seeds: no interval
    assert "| complete | max-step | +20.00 pp, n too small to tell |" in md


def test_errors_exit_2(tmp_path, capsys):
    assert cli.main([str(tmp_path / "missing")]) == 2
    (tmp_path / "empty").mkdir()
    assert cli.main([str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert (
        "does not exist" in err and "no metrics yet" in err and len(err.strip().splitlines()) == 2
    )


def test_bad_setting_exits_2(experiment, capsys):
    assert cli.main([str(experiment), "--setting", "nope"], **HOOKS) == 2
    assert "use one of complete, max-step" in capsys.readouterr().err


def test_add_parser_registers_analyze():
    p = argparse.ArgumentParser()
    cli.add_parser(p.add_subparsers(dest="cmd"))
    args = p.parse_args(["analyze", "X", "--at", "5"])
    assert args.func is cli.run and args.at == 5 and args.out is None and args.setting is None


def test_notebook_runs_on_a_tiny_experiment(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    from pathlib import Path

    exp = make_experiment(
        tmp_path / "e", seeds=(0, 1), iterations=20, sketches=False, keys=(("complete", 0.85),)
    )
    monkeypatch.setenv("SKETCHSWEEP_EXPERIMENT", str(exp))
    path = Path(__file__).parents[2] / "notebooks" / "results.ipynb"
    nb = nbformat.read(path, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), "clear the outputs"
    nbclient.NotebookClient(
        nb, timeout=60, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    ).execute()
    text = "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs", []))
    assert "| complete |" in text and "40 rows, 2 trials" in text
    assert (exp / "analysis" / "curves.png").exists()

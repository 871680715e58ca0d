"""``sketchsweep compare``: single trials side by side, with the fake experiment's known values."""

from __future__ import annotations

import numpy as np
import pytest
from analysis_fakes import eval_acc, make_experiment, metric_value

from analysis.compare import runs, summary
from sketchsweep.cli import main
from trainables.results.columns import SPLITS


@pytest.fixture
def folders(tmp_path):
    one = make_experiment(tmp_path / "probe_a", keys=(("complete", 0.85),), seeds=(1,))
    sweep = make_experiment(tmp_path / "sweep", keys=(("max-step", 0.85),), seeds=(0, 2))
    return one, sweep


def test_a_line_per_trial_folder_and_per_trial_of_a_sweep(folders):
    metrics, evals = runs([str(f) for f in folders])
    assert list(metrics["run"].unique()) == [
        "probe_a", "sweep/max-step_s0_g0.85", "sweep/max-step_s2_g0.85",
    ]  # fmt: skip
    table = summary(metrics, evals).set_index("run")
    r = table.loc["probe_a"]
    assert r["iteration"] == 40 and r["tested_at"] == 40
    for split in SPLITS:
        assert r[f"{split}_acc"] == pytest.approx(eval_acc("complete", 1, 40, split))
    assert r["seen_steps"] == 2.0  # 1 + seed
    assert r["best_val"] == pytest.approx(metric_value("complete", 1, 0.85, 40))
    assert r["best_at"] == 40
    last5 = np.mean([metric_value("complete", 1, 0.85, i) for i in (20, 25, 30, 35, 40)])
    assert r["last_val"] == pytest.approx(last5)
    assert r["last_wait_first"] == pytest.approx(metric_value("complete", 1, 0.85, 40))
    assert table.loc["sweep/max-step_s2_g0.85", "seen_acc"] == pytest.approx(
        eval_acc("max-step", 2, 40, "seen")
    )


def test_the_command_writes_the_table_and_figures(folders, tmp_path, capsys):
    out = tmp_path / "cmp" / "probes"
    assert main(["compare", *map(str, folders), "--out", str(out)]) == 0
    text = (tmp_path / "cmp" / "probes.md").read_text()
    assert text in capsys.readouterr().out
    seen = 100 * eval_acc("complete", 1, 40, "seen")
    assert f"| probe_a | 40 | {seen:.2f} (2.00) @40 |" in text
    assert "| seen (tested at) | unseen instance (tested at) | unseen class (tested at) |" in text
    for value in ("val_acc", "val_steps", "val_wait_first"):
        assert (tmp_path / "cmp" / f"probes_{value}.png").stat().st_size > 1000


def test_a_folder_without_metrics_is_refused_in_one_line(tmp_path, capsys):
    (tmp_path / "empty" / "metrics").mkdir(parents=True)
    assert main(["compare", str(tmp_path / "empty"), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "has no metrics yet" in err

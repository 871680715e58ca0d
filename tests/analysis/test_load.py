"""analysis.load: parts, dtypes, corrupt parts, missing evals, duplicates and gaps, sketches."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from analysis_fakes import CLASS_NAMES, make_experiment, metrics_rows, write_parquet

from analysis.load import EVALS_COLUMNS, METRICS_COLUMNS, check_rows, load
from trainables.errors import UserError


def test_reads_every_part_with_the_layout_dtypes(experiment):
    r = load(experiment)
    assert len(r.metrics) == 9 * 40  # 9 trials x 40 iterations, 4 parts each
    assert list(r.metrics.columns[: len(METRICS_COLUMNS)]) == list(METRICS_COLUMNS)
    assert r.metrics["iteration"].dtype == np.int64 and r.metrics["gamma"].dtype == np.float64
    t = r.metrics[r.metrics["trial"] == "complete_s1_g0.85"]
    assert t["iteration"].tolist() == list(range(1, 41))
    assert len(r.evals) == 9 * 2 * 3
    assert r.configs["complete_s1_g0.85"]["iterations"] == 40
    assert r.trials[0] == "complete_s0_g0.85"


def test_corrupt_part_is_skipped_with_a_warning_naming_it(experiment):
    bad = experiment / "metrics" / "complete_s0_g0.85__0000031-0000040.parquet"
    bad.write_bytes(bad.read_bytes()[:50])  # truncated mid-write
    with pytest.warns(UserWarning, match=bad.name):
        r = load(experiment)
    t = r.metrics[r.metrics["trial"] == "complete_s0_g0.85"]
    assert t["iteration"].max() == 30
    assert len(r.metrics) == 9 * 40 - 10


def test_missing_evals_is_an_empty_frame_with_the_columns(tmp_path):
    root = make_experiment(tmp_path / "e", evals=False, sketches=False)
    (root / "evals").rmdir()
    r = load(root)
    assert r.evals.empty and list(r.evals.columns) == list(EVALS_COLUMNS)
    assert r.evals["acc"].dtype == np.float64
    assert r.sketch_points("complete_s0_g0.85") == []


def test_missing_folder_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        load(tmp_path / "nope")


def test_check_rows_reports_duplicates_and_gaps(tmp_path):
    (tmp_path / "metrics").mkdir()
    a = metrics_rows("complete", 0, 0.85, range(1, 11), 5)
    b = metrics_rows("complete", 0, 0.85, range(8, 13), 5)  # 8..10 again (a resumed writer)
    c = metrics_rows("complete", 0, 0.85, range(16, 21), 5)  # 13..15 missing
    for i, df in enumerate((a, b, c)):
        write_parquet(df, METRICS_COLUMNS, tmp_path / "metrics" / f"complete_s0_g0.85__{i}.parquet")
    with pytest.warns(UserWarning, match="3 duplicated and 3 missing"):
        r = load(tmp_path)
    assert len(r.metrics) == 20  # nothing deduplicated
    rows = check_rows(r.metrics).iloc[0]
    assert rows["duplicates"] == [8, 9, 10] and rows["missing"] == [13, 14, 15]
    assert (rows["first"], rows["last"], rows["rows"]) == (1, 20, 20)


def test_clean_experiment_loads_without_warnings(experiment):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = load(experiment)
    assert check_rows(r.metrics)["duplicates"].map(len).sum() == 0


def test_sketches(experiment):
    r = load(experiment)
    assert r.sketch_points("complete_s0_g0.85") == [20, 40]
    z = r.canvases("complete_s0_g0.85", 40)
    assert z["canvases"].dtype == np.uint8 and z["canvases"].ndim == 3
    assert z["meta"]["iteration"] == 40 and z["class_names"] == CLASS_NAMES
    assert isinstance(r.metrics, pd.DataFrame)


def test_a_part_that_vanishes_while_reading_is_skipped_silently(experiment, monkeypatch):
    from trainables.results import storage

    listed = storage._list
    gone = experiment / "metrics" / "max-step_s2_g0.85__0000001-0000010.parquet"

    def then_renamed(fs, folder):
        names = listed(fs, folder)
        gone.unlink(missing_ok=True)  # renamed by a writer after the listing
        return names

    monkeypatch.setattr(storage, "_list", then_renamed)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = load(experiment)
    assert len(r.metrics) == 9 * 40 - 10
    assert not [w for w in caught if gone.name in str(w.message)]  # the gap is warned, not it

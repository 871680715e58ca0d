"""A grid's ``search:`` block on Ray Tune: sampled points crossed with the seeds, ASHA
stopping trials early with every row kept, Tune's own result readers on the experiment, and
a Ctrl-C then a relaunch that goes on with the same points. The bad input of the block is
refused in test_grid.py.

The fake run_trial (sketchsweep_fakes: validation accuracy 0.4 + wait_bias / 10) ranks the
points; the slow test runs the real trials of a toy dataset.
"""

from __future__ import annotations

import json
import re
import signal
from pathlib import Path

import pandas as pd
import pytest
import ray
from drivers import driver, wait_until
from sketchsweep_fakes import FAKE, TINY

from sketchsweep import launch as launch_mod
from sketchsweep.cli import main
from trainables.results.storage import read_parts

ROOT = Path(__file__).parents[2]
ASHA = {
    "space": {"wait_bias": {"uniform": [0, 1]}, "lr": {"loguniform": ["1e-4", "1e-3"]}},
    "num_samples": 4,
    "scheduler": "asha",
    "metric": "val_acc",
    "grace_period": 2,
    "reduction_factor": 2,
}


@pytest.fixture(autouse=True)
def _no_ray_left():
    yield
    assert not ray.is_initialized()


def dry_names(path: Path, capsys) -> list[str]:
    """The trials ``launch --dry-run`` lists, in order."""
    assert main(["launch", str(path), "--dry-run"]) == 0
    return re.findall(r"^  (complete_s\d_g0\.85_p[0-9a-f]{6}) ", capsys.readouterr().out, re.M)


def check_rows(exp: Path, total: int) -> dict[str, int]:
    """Each trial's rows are exactly 1..n, n its stop mark's iteration or ``total``: the
    trial -> n."""
    m = read_parts(str(exp)).to_pandas()
    marks = {p.stem: json.loads(p.read_text()) for p in (exp / "stopped").glob("*.json")}
    got = {t: g["iteration"].tolist() for t, g in m.groupby("trial")}
    want = {t: marks[t]["iteration"] if t in marks else total for t in got}
    assert got == {t: list(range(1, n + 1)) for t, n in want.items()}
    return want


def test_asha_search_stops_trials_early_keeps_their_rows_and_tune_reads_it(
    write_grid, tmp_path, toy_dataset, fake_launch, capsys
):
    path = write_grid(
        seeds=[0, 1],
        overrides={**TINY, **FAKE},
        dataset=str(toy_dataset),
        resources={"cpu": 2, "gpu": 0},  # one trial at a time: ASHA decides the same each run
        search=ASHA,
    )
    names = dry_names(path, capsys)
    assert len(names) == 8 and len(set(names)) == 8
    assert names[0][:-6] == "complete_s0_g0.85_p" and names[1][:-6] == "complete_s1_g0.85_p"
    assert names[0][-6:] == names[1][-6:]  # a point, crossed with the seeds

    assert fake_launch(path) == 0
    out = capsys.readouterr().out
    exp = tmp_path / "results" / "g"
    rows = check_rows(exp, total=6)
    stopped = sorted(t for t, n in rows.items() if n < 6)
    assert sorted(rows) == sorted(names) and stopped and len(stopped) < 8, out
    assert f"summary: {8 - len(stopped)}/8 trials finished, {len(stopped)} stopped early" in out
    for t in stopped:
        assert re.search(rf"{t}\s+STOPPED\s+iter\s+{rows[t]}/6 ", out), out
        assert f"{t} STOPPED early by the scheduler at iteration {rows[t]}" in out
    assert "to resume" not in out

    # The point: in each trial's config, and columns of its rows after the key columns.
    m = read_parts(str(exp)).to_pandas()
    assert list(m.columns[:7]) == ["trial", "setting", "seed", "gamma", "iteration", "lr", "wait_bias"]
    for t, g in m.groupby("trial"):
        cfg = json.loads((exp / "configs" / f"{t}.json").read_text())
        assert cfg["searched"] == "lr,wait_bias"
        assert (g["wait_bias"] == cfg["wait_bias"]).all() and (g["lr"] == cfg["lr"]).all()
        assert g["val_acc"].dropna().eq(0.4 + cfg["wait_bias"] / 10).all()
    e = read_parts(str(exp), "evals").to_pandas()
    assert e["wait_bias"].notna().all() and set(e["trial"]) <= set(names)

    # Tune's readers: a row per trial of its reported metrics, and the best trial Parquet names.
    from ray import tune

    last = m.dropna(subset=["val_acc"]).groupby("trial").last()
    best = last["val_acc"].idxmax()
    frame = tune.ExperimentAnalysis(str(exp)).dataframe()
    assert len(frame) == 8 and frame["val_acc"].notna().all()
    assert sorted(frame["config/point/wait_bias"].round(12)) == sorted(last["wait_bias"].round(12))
    results = tune.Tuner.restore(str(exp), trainable=launch_mod.train_trial).get_results()
    df = results.get_dataframe()
    assert len(df) == 8 and sorted(df["iteration"]) == sorted(rows.values())
    top = results.get_best_result("val_acc", "max")
    assert top.config["point"]["wait_bias"] == last.loc[best, "wait_bias"]
    assert top.metrics["val_acc"] == last.loc[best, "val_acc"]
    assert Path(top.path).name[-6:] == best[-6:]
    assert results.get_best_result().config["point"] == top.config["point"]  # the grid's metric
    if ray.is_initialized():
        ray.shutdown()

    # analyze and compare see each point as a setting of its own
    from analysis.compare import runs, summary
    from analysis.load import load

    r = load(exp)
    assert r.points == ["lr", "wait_bias"] and set(r.stopped) == set(stopped)
    assert r.metrics["setting"].nunique() == 4
    assert r.metrics["setting"].iloc[0].startswith("complete [lr=")
    cm, ce = runs([str(exp)])
    table = summary(cm, ce)
    assert len(table) == 8 and table["stopped"].sum() == len(stopped)
    assert all(table["run"].str.fullmatch(r"g/complete \[lr=.*, wait_bias=.*\] s[01]"))


def test_ctrl_c_then_relaunch_goes_on_with_the_same_points(
    write_grid, tmp_path, toy_dataset, fake_launch, capsys, monkeypatch
):
    """SIGINT to the driver while the search's trials run: a summary and exit 1; the relaunch
    restores Tune's searcher (the points after the interruption are the ones an
    uninterrupted search draws: the dry run's), and every trial ends with its rows 1..n."""
    monkeypatch.setenv("FAKE_SLEEP", "0.2")
    monkeypatch.setenv("FAKE_FAIL_SEED", "none")
    path = write_grid(
        seeds=[0, 1],
        overrides={**TINY, **FAKE},
        dataset=str(toy_dataset),
        resources={"cpu": 2, "gpu": 0},
        search={**ASHA, "num_samples": 3},
    )
    names = dry_names(path, capsys)
    exp = tmp_path / "results" / "g"
    log_path = tmp_path / "driver.log"

    def two_trials_written() -> bool:
        return len({p.name.split("__")[0] for p in (exp / "metrics").glob("c*.parquet")}) >= 2

    with driver(path, log_path, fake=True) as proc:
        wait_until(two_trials_written, proc, log_path)
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=90)
    out = log_path.read_text()
    assert rc == 1 and "Traceback" not in out, out
    assert re.search(r"summary: [0-5]/6 trials finished", out), out
    assert out.strip().splitlines()[-1].startswith("to resume (finished trials are kept): ")
    before = read_parts(str(exp)).to_pandas()
    assert 0 < len(before) < 6 * 6

    assert fake_launch(path) == 0
    out = capsys.readouterr().out
    assert f"resuming {exp}" in out and "to resume" not in out, out
    rows = check_rows(exp, total=6)
    assert sorted(rows) == sorted(names)
    after = read_parts(str(exp)).to_pandas().set_index(["trial", "iteration"])
    kept = before.set_index(["trial", "iteration"]).index.intersection(after.index)
    assert len(kept) == len(before)  # no row of the first launch lost
    pd.testing.assert_series_equal(
        after.loc[kept, "val_acc"], before.set_index(["trial", "iteration"]).loc[kept, "val_acc"]
    )


def test_dry_run_of_the_search_example_lists_its_trials(capsys):
    """examples/search.yaml: 12 points of complete x seeds 0-2, their values drawn as the
    launch will draw them."""
    assert main(["launch", str(ROOT / "examples" / "search.yaml"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("search: 36 trials (12 points of a random search), preset quick"), out
    rows = re.findall(r"^  (complete_s([012])_g0\.85_p([0-9a-f]{6})) .* 60 ", out, re.M)
    assert len(rows) == 36 and len({r[0] for r in rows}) == 36
    assert len({r[2] for r in rows}) == 12 and [r[1] for r in rows[:3]] == ["0", "1", "2"]


@pytest.mark.slow
def test_real_trials_of_a_search_carry_their_point(write_grid, tmp_path, toy_dataset, capsys):
    """The real loop reports each validation to Tune with its rows stored, and its metrics,
    evals and games rows carry the point."""
    path = write_grid(
        dataset=str(toy_dataset),
        resources={"cpu": 2, "gpu": 0},
        search={**ASHA, "num_samples": 2, "space": {"wait_bias": {"uniform": [-4, 0]}},
                "metric": "escape"},
    )
    assert main(["launch", str(path)]) == 0
    exp = tmp_path / "results" / "g"
    rows = check_rows(exp, total=6)
    assert len(rows) == 2
    for kind in ("metrics", "evals", "games"):
        table = read_parts(str(exp), kind).to_pandas()
        assert table.columns[5] == "wait_bias" and table["wait_bias"].between(-4, 0).all()
    from ray import tune

    from trainables.results.columns import flat_trial_name

    m = read_parts(str(exp)).to_pandas()
    for trial in tune.ExperimentAnalysis(str(exp)).trials:  # escape: the best val_acc - 0.5
        name = flat_trial_name(trial.config["trial"])
        best = m.loc[m["trial"] == name, "val_acc"].max()
        assert trial.last_result["escape"] == pytest.approx(best - 0.5), name


@pytest.mark.parametrize("algorithm", ["random", "optuna", "hyperopt"])
def test_each_algorithm_crosses_its_points_and_is_told_their_mean(algorithm):
    """Without Ray: the searcher's point, once per seed, in each trial's whole flat config;
    the searcher told the mean of the point's trials. A point already drawn (a space of two)
    is not drawn again."""
    pytest.importorskip(algorithm if algorithm != "random" else "numpy")
    from sketchsweep.grid import parse
    from sketchsweep.tuning import tune_setup

    space = {"lr": {"loguniform": ["1e-4", "1e-3"]}, "scale_logits": {"choice": [True, False]}}
    if algorithm == "random":
        space = {"scale_logits": space["scale_logits"]}
    grid = parse({"name": "n", "settings": ["complete"], "seeds": [0, 1], "search": {
        "space": space, "num_samples": 2, "algorithm": algorithm, "metric": "val_acc"}})
    setup = tune_setup(grid.search, grid.trials())
    assert setup["num_samples"] == 4 and setup["metric"] == "val_acc"
    alg = setup["search_alg"]
    assert alg.set_search_properties("val_acc", "max", setup["param_space"])
    a, b, c, d = (alg.suggest(f"t{i}") for i in range(4))
    assert a["point"] == b["point"] != c["point"] == d["point"]
    assert [x["trial"]["seed"] for x in (a, b, c, d)] == [0, 1, 0, 1]
    for x in (a, b):
        assert {k: x["trial"][k] for k in x["point"]} == x["point"]
        assert x["trial"]["searched"] == ",".join(space)
    alg.on_trial_complete("t0", {"val_acc": 0.2})
    alg.on_trial_complete("t1", {"val_acc": 0.4})
    inner = alg.searcher
    if algorithm == "optuna":
        assert inner._ot_study.trials[0].value == pytest.approx(0.3)
    elif algorithm == "hyperopt":
        assert inner._hpopt_trials.trials[0]["result"]["loss"] == pytest.approx(-0.3)


def test_a_trial_stored_before_searches_existed_still_resumes(tmp_path):
    """A config written before the ``searched`` field was one has none: it is no search's."""
    from sketchsweep.runner import check_stored_config
    from trainables.config import make_config

    cfg = make_config("quick")
    flat = cfg.to_flat()
    del flat["searched"]
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / f"{cfg.name}.json").write_text(json.dumps(flat))
    check_stored_config(str(tmp_path), cfg)
    flat["lr"] = 1.0
    (tmp_path / "configs" / f"{cfg.name}.json").write_text(json.dumps(flat))
    with pytest.raises(Exception, match="lr: 1.0 -> 0.0003"):
        check_stored_config(str(tmp_path), cfg)

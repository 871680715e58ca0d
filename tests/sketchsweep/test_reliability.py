"""What happens when things fail: a killed driver, a killed trial worker, a trial
that diverges, damaged files on disk, and bad input refused before any trial starts.

Real trials of a toy dataset on local Ray (2 CPUs); the tests marked slow run whole sweeps.
"""

from __future__ import annotations

import functools
import os
import re
import signal
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import ray
import ray.cloudpickle
import torch
import yaml
from drivers import driver, kill_driver, wait_until
from sketchsweep_fakes import TINY

from sketchsweep import launch as launch_mod
from sketchsweep.cli import main, run_one
from sketchsweep.grid import load
from trainables.results.storage import StorageWarning, first_unreadable, read_parts

ITERS = 15
# Real trials of ~3 s: 15 iterations, a checkpoint every 3, tests at 0, 6, 12 and 15.
REAL = {**TINY, "iterations": ITERS, "flush_every": 3, "val_every": 3, "test_every": 6}


@pytest.fixture(autouse=True)
def _no_ray_left():
    yield
    assert not ray.is_initialized()


def grid_file(folder: Path, name: str, storage: Path, dataset: Path, **keys) -> Path:
    grid = {
        "name": name,
        "storage": str(storage),
        "settings": ["complete"],
        "seeds": [0, 1],
        "dataset": str(dataset),
        "overrides": dict(REAL),
        "resources": {"cpu": 1, "gpu": 0},
        **keys,
    }
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(grid))
    return path


def metrics(exp: Path) -> pd.DataFrame:
    m = read_parts(str(exp)).to_pandas()
    return m.sort_values(["trial", "iteration"]).reset_index(drop=True)


def evals(exp: Path) -> pd.DataFrame:
    e = read_parts(str(exp), "evals").to_pandas()
    return e.sort_values(["trial", "iteration", "split"]).reset_index(drop=True)


def assert_rows(m: pd.DataFrame, expected: dict[str, int]) -> None:
    """Exactly iterations 1..n of each trial: no gap, no duplicate."""
    got = {t: g["iteration"].tolist() for t, g in m.groupby("trial")}
    assert got == {t: list(range(1, n + 1)) for t, n in expected.items()}


def assert_same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """Bit-identical loss/accuracy columns (NaN where the other is NaN); iter_time_s ignored."""
    cols = [c for c in a.columns if c != "iter_time_s"]
    pd.testing.assert_frame_equal(a[cols], b[cols], check_exact=True)


@pytest.fixture(scope="module")
def reference(tmp_path_factory, toy_dataset):
    """The uninterrupted trials of the grid the fault tests break (2 trials, 15 iterations),
    each run to the end by ``run_one`` (``sketchsweep trial``) in this process, without Ray:
    a sweep's trial writes the same rows bit for bit (test_sweep_load.py checks it; the
    resumed sweeps below are compared with these rows, so they check it too)."""
    tmp = tmp_path_factory.mktemp("reference")
    exp = tmp / "results" / "reference"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SKETCHSWEEP_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))
        path = grid_file(tmp, "reference", tmp / "results", toy_dataset)
        threads = torch.get_num_threads()  # run_one sets the trial's: give the tests theirs
        try:
            for cfg in load(str(path)).trials():
                assert run_one(cfg, str(exp)) == 0
        finally:
            torch.set_num_threads(threads)
    m, e = metrics(exp), evals(exp)
    assert_rows(m, {"complete_s0_g0.85": ITERS, "complete_s1_g0.85": ITERS})
    return m, e


# ------------------------------------------------------------------ 1. the driver killed


def _parts_per_trial(exp: Path) -> dict[str, int]:
    out: dict[str, int] = {}
    for p in (exp / "metrics").glob("*.parquet"):
        if not p.name.startswith("."):
            out[p.name.split("__")[0]] = out.get(p.name.split("__")[0], 0) + 1
    return out if len(out) == 2 else {}


@pytest.mark.slow
def test_driver_killed_mid_sweep_is_resumed_bit_identically(
    tmp_path, toy_dataset, reference, capsys
):
    path = grid_file(tmp_path, "sweep", tmp_path / "results", toy_dataset)
    exp = tmp_path / "results" / "sweep"
    log_path = tmp_path / "driver.log"
    with driver(path, log_path) as proc:
        # checkpoints at 3 and 6
        wait_until(lambda: min(_parts_per_trial(exp).values(), default=0) >= 2, proc, log_path)
        time.sleep(0.2)  # Tune snapshots its state at every 2nd checkpoint of a trial
        kill_driver(proc)
    written = len(read_parts(str(exp)))
    assert 0 < written < 2 * ITERS  # killed in the middle

    # A crash can also leave the newest checkpoint damaged: the resume falls back past it.
    ckpts = sorted((exp / "checkpoints" / "complete_s0_g0.85").glob("state_*.pt"))
    if len(ckpts) >= 2:
        ckpts[-1].write_bytes(ckpts[-1].read_bytes()[:100])
    first_parts = {p: p.stat().st_ino for p in (exp / "metrics").glob("*__0000001-0000003.*")}

    assert main(["launch", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"resuming {exp}" in out and "summary: 2/2 trials finished" in out, out
    kept = [p.name for p, ino in first_parts.items() if p.exists() and p.stat().st_ino == ino]
    print(f"killed after {written} rows; resumed from a checkpoint (rows 1..3 kept): {kept}")
    assert kept  # not started over: at least one trial continued from its checkpoint
    m = metrics(exp)
    assert_rows(m, {"complete_s0_g0.85": ITERS, "complete_s1_g0.85": ITERS})
    ref_m, ref_e = reference
    assert_same(m, ref_m)
    assert_same(evals(exp), ref_e)


@pytest.mark.slow
def test_ctrl_c_ends_in_a_summary_and_a_relaunch_finishes(tmp_path, toy_dataset):
    """SIGINT while a trial waits for a CPU: Tune stops and saves, the driver prints the summary
    (the waiting trial has no result and no r.config: it must not crash it), exits 1, and a
    relaunch finishes every trial."""
    path = grid_file(tmp_path, "sigint", tmp_path / "results", toy_dataset, seeds=[0, 1, 2])
    exp = tmp_path / "results" / "sigint"
    log_path = tmp_path / "driver.log"
    with driver(path, log_path) as proc:
        wait_until(lambda: list((exp / "metrics").glob("*.parquet")), proc, log_path)
        proc.send_signal(signal.SIGINT)  # the driver only, as a terminal's Ctrl-C would
        rc = proc.wait(timeout=90)
    out = log_path.read_text()
    assert "Traceback" not in out, out
    assert re.search(r"summary: [0-2]/3 trials finished", out), out
    assert "UNFINISHED" in out and "complete_s2_g0.85" in out, out
    assert "Tuner.restore" not in out, out
    last = out.strip().splitlines()[-1]
    assert last == f"to resume (finished trials are kept): python -m sketchsweep launch {path}"
    assert rc == 1, out

    assert main(["launch", str(path)]) == 0
    assert_rows(metrics(exp), {f"complete_s{s}_g0.85": ITERS for s in range(3)})


# ------------------------------------------------------------------ 2, 3. trials that fail


def faulty_run_trial(cfg, sinks, state=None, sender_init=None, dataset=None, *, plan, marker_dir):
    """trainables.loop.run_trial, with the fault ``plan[trial] = (what, iteration)``
    injected in the worker: 'kill' SIGKILLs the worker process once (a marker file remembers
    it), 'nan' makes the actor loss NaN (every time: a real divergence repeats on resume)."""
    from trainables import loop
    from trainables import trial as tr

    what, at = plan.get(cfg.name, (None, 0))
    step, losses = tr.Trial.train_step, tr.Trial.losses
    marker = os.path.join(marker_dir, cfg.name)

    def train_step(self):
        if what == "kill" and self.iteration + 1 == at and not os.path.exists(marker):
            open(marker, "w").close()
            os.kill(os.getpid(), signal.SIGKILL)
        return step(self)

    def nan_losses(self, ro):
        actor, value = losses(self, ro)
        return (actor * float("nan"), value) if self.iteration + 1 == at else (actor, value)

    tr.Trial.train_step = train_step
    if what == "nan":
        tr.Trial.losses = nan_losses
    try:
        return loop.run_trial(cfg, sinks, state=state, sender_init=sender_init, dataset=dataset)
    finally:
        tr.Trial.train_step, tr.Trial.losses = step, losses


@pytest.mark.slow
def test_killed_worker_is_retried_and_a_diverged_trial_fails_alone(
    tmp_path, toy_dataset, reference, capsys
):
    path = grid_file(tmp_path, "faults", tmp_path / "results", toy_dataset, max_failures=1)
    (tmp_path / "markers").mkdir()
    plan = {"complete_s0_g0.85": ("kill", 5), "complete_s1_g0.85": ("nan", 5)}
    run = functools.partial(faulty_run_trial, plan=plan, marker_dir=str(tmp_path / "markers"))
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        assert launch_mod.launch(str(path), _run_trial=run) == 1
    finally:
        ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    out = capsys.readouterr().out
    assert (tmp_path / "markers" / "complete_s0_g0.85").exists()  # the worker did die
    assert "complete_s0_g0.85 RETRYING from its last checkpoint" in out, out
    assert "summary: 1/2 trials finished" in out, out
    diverged = (
        "trainables.trial.TrainingDiverged: actor_loss is nan at iteration 5 "
        "(complete_s1_g0.85): lower lr or check the data"
    )
    assert f"complete_s1_g0.85 FAILED: {diverged}" in out, out
    summary = dict(ln.split(maxsplit=1) for ln in out.split("summary: ")[1].splitlines()[1:])
    assert summary["complete_s0_g0.85"].startswith("DONE       iter       15/15")
    assert summary["complete_s1_g0.85"].startswith("FAILED")
    assert summary["complete_s1_g0.85"].endswith(f"error: {diverged}")

    exp = tmp_path / "results" / "faults"
    m = metrics(exp)
    # The killed trial: resumed from iteration 3, rows 4.. written again, once each. The
    # diverged one: its rows up to the failure are kept (1..4), whatever the retries did.
    assert_rows(m, {"complete_s0_g0.85": ITERS, "complete_s1_g0.85": 4})
    ref_m, _ = reference
    assert_same(
        m,
        ref_m[(ref_m["trial"] == "complete_s0_g0.85") | (ref_m["iteration"] <= 4)].reset_index(
            drop=True
        ),
    )


# ------------------------------------------------------------------ 4. damaged files


@pytest.mark.slow
def test_trial_out_resumes_before_a_truncated_part_and_rewrites_its_rows(
    tmp_path, toy_dataset, reference, capsys
):
    out = tmp_path / "exp"
    t = "complete_s0_g0.85"
    argv = [
        "trial",
        "--setting",
        "complete",
        "--seed",
        "0",
        "--gamma",
        "0.85",
        "--out",
        str(out),
        "--dataset",
        str(toy_dataset),
    ]
    for k, v in REAL.items():
        argv += ["--set", f"{k}={v}"]
    assert main(argv) == 0
    # A crash on a filesystem without atomic rename: the last part truncated. The resume
    # starts from the newest checkpoint before it (iteration 12) and writes rows 13..15 again.
    part = out / "metrics" / f"{t}__0000013-0000015.parquet"
    part.write_bytes(part.read_bytes()[:60])
    with pytest.warns(StorageWarning, match="resuming before iteration 13"):
        assert first_unreadable(str(out), t) == 13
    with pytest.warns(StorageWarning, match="resuming before iteration 13"):
        assert main(argv) == 0
    assert f"{t}: resuming" in capsys.readouterr().out
    m = metrics(out)
    assert_rows(m, {t: ITERS})
    ref_m, ref_e = reference
    assert_same(m, ref_m[ref_m["trial"] == t].reset_index(drop=True))
    assert_same(evals(out), ref_e[ref_e["trial"] == t].reset_index(drop=True))


# ------------------------------------------------------------------ bad input, refused early


BAD = [
    # (grid keys, overrides on top of TINY, message)
    ({}, {"iterations": -5}, "iterations: -5 is outside its domain: an integer >= 1"),
    (
        {},
        {"batch_size": 7},
        "batch_size 7 is larger than the seen split (3 train_classes x 2 "
        "seen_per_class = 6 images): use batch_size <= 6",
    ),
    (
        {"dataset": "TOY"},
        {"unseen_classes": 4},
        "has 6 classes, the splits need 7: set train_classes/unseen_classes smaller",
    ),
    (
        {"dataset": "TOY"},
        {"seen_per_class": 3},
        "has 4 images, the splits need 5: set seen_per_class/unseen_per_class smaller",
    ),
    (
        {"resources": {"cpu": 64, "gpu": 0}},
        {},
        "no node has 64 CPUs; the cluster's largest node has 2: lower resources.cpu",
    ),
]


@pytest.mark.parametrize("keys,over,message", BAD, ids=[m[:28] for *_, m in BAD])
def test_bad_input_is_one_line_exit_2_before_any_trial(
    write_grid, tmp_path, toy_dataset, capsys, keys, over, message
):
    keys = {k: (str(toy_dataset) if v == "TOY" else v) for k, v in keys.items()}
    path = write_grid(overrides={**TINY, **over}, **keys)
    assert main(["launch", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert message in err, err
    assert "Traceback" not in err
    results = tmp_path / "results"
    assert not results.exists() or not any(results.iterdir())  # nothing written


def test_trial_command_refuses_unwritable_out_and_unfillable_batch(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    base = ["trial", "--setting", "complete", "--seed", "0", "--gamma", "0.85"]
    assert main([*base, "--out", str(tmp_path / "file" / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: storage {tmp_path}/file/out is not writable: "), err
    assert err.endswith(": use a folder this user may write to\n") and err.count("\n") == 1
    sets = ["--set", "train_classes=3", "--set", "seen_per_class=2", "--set", "batch_size=8"]
    assert main([*base, *sets, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "batch_size 8 is larger than the seen split" in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()

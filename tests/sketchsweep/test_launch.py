"""launch: the checks before any trial, Tune on local Ray, retries, resume, and a Ray head.

The fake run_trial (sketchsweep_fakes) tests the launcher's mechanics in seconds; the slow
tests run the real trainables.loop.run_trial on a toy dataset.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
import ray
from sketchsweep_fakes import FAKE, TINY, eta_fits
from tb_events import read_events, scalars

from analysis.load import load as load_results
from analysis.status import trial_status
from sketchsweep import launch as launch_mod
from sketchsweep.cli import main
from sketchsweep.grid import load
from trainables.results.storage import read_parts

ROOT = Path(__file__).parents[2]


@pytest.fixture(autouse=True)
def _no_ray_left():
    yield
    assert not ray.is_initialized()


def parts(exp: Path) -> dict[str, tuple[int, int]]:
    """Every result file under exp -> (inode, mtime_ns): to see what a run rewrote."""
    out = {}
    for folder in ("metrics", "evals", "sketches", "configs", "checkpoints"):
        for p in (exp / folder).rglob("*"):
            if p.is_file():
                st = p.stat()
                out[str(p.relative_to(exp))] = (st.st_ino, st.st_mtime_ns)
    return out


def intervals(exp: Path) -> dict[str, tuple[float, float]]:
    """Trial -> (time of its first metrics part, time of its last one)."""
    out: dict[str, list[float]] = {}
    for p in sorted((exp / "metrics").glob("*.parquet")):
        out.setdefault(p.name.split("__")[0], []).append(p.stat().st_mtime)
    return {t: (min(v), max(v)) for t, v in out.items()}


def tune_spans(exp: Path) -> dict[str, tuple[float, float]]:
    """Trial -> (start, end) from Tune's last experiment state (whole trial, setup included)."""
    state = json.loads(sorted(exp.glob("experiment_state-*.json"))[-1].read_text())
    out = {}
    for trial_json, meta_json in state["trial_data"]:
        last = json.loads(meta_json)["last_result"]
        name = json.loads(trial_json)["relative_logdir"]
        out[name] = (last["timestamp"] - last["time_total_s"], last["timestamp"])
    return out


def max_overlap(spans: dict[str, tuple[float, float]]) -> int:
    events = sorted([(a, 1) for a, _ in spans.values()] + [(b, -1) for _, b in spans.values()])
    cur = best = 0
    for _, d in events:
        cur += d
        best = max(best, cur)
    return best


def check_rows(exp: Path, trials: int, iterations: int) -> None:
    m = read_parts(str(exp)).to_pandas()
    assert len(m) == trials * iterations
    assert not m.duplicated(["setting", "seed", "gamma", "iteration"]).any()
    assert sorted(set(m["iteration"])) == list(range(1, iterations + 1))


def test_dry_run_lists_trials_and_writes_nothing(write_grid, tmp_path, capsys):
    path = write_grid(
        settings=["complete", "one-step"], seeds=[0, 1], resources={"cpu": 2, "gpu": 0}
    )
    assert main(["launch", str(path), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "g: 4 trials, preset quick, dataset emoji40, each 2 cpu + 0 gpu" in out
    assert re.search(r"one-step_s1_g0\.85\s+one-step\s+1\s+0\.85\s+6", out)
    assert not (tmp_path / "results").exists()


def test_dry_run_refuses_what_a_launch_refuses(write_grid, tmp_path, capsys):
    """A missing dataset, unwritable storage: exit 2 without Ray."""
    cases = [
        (dict(dataset=str(tmp_path / "nodata")), f"dataset {tmp_path}/nodata does not exist"),
        (dict(storage=str(tmp_path / "file" / "r")), f"storage {tmp_path}/file/r is not writable"),
    ]
    (tmp_path / "file").write_text("")
    for keys, message in cases:
        assert main(["launch", str(write_grid(**keys)), "--dry-run"]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
        assert not ray.is_initialized()
    assert not (tmp_path / "results").exists()


def test_dry_run_here_of_trials_this_machine_cannot_run_lists_them_and_warns(
    write_grid, tmp_path, capsys
):
    """Resources no local node has (a cluster's grid, examples/paper.yaml's gpu 0.25 on a
    CPU machine): the dry run without --address lists the trials, then one warning line, exit
    0; a launch here still refuses them (test_resources_no_node_can_hold)."""
    cpus = os.cpu_count()
    gpus = launch_mod.local_resources()["GPU"]
    for res in ({"cpu": 1, "gpu": gpus + 0.25}, {"cpu": cpus + 1, "gpu": 0}):
        path = write_grid(settings=["complete", "one-step"], resources=res)
        assert main(["launch", str(path), "--dry-run"]) == 0
        out, err = capsys.readouterr()
        assert "g: 2 trials" in out and re.search(r"one-step_s0_g0\.85\s+one-step", out), out
        assert err == (
            f"warning: this machine ({cpus} CPUs, {gpus:g} GPUs) cannot run these trials "
            f"(each asks {res['cpu']:g} cpu + {res['gpu']:g} gpu): launch them with --address on "
            "a cluster that can, or lower resources in the grid\n"
        ), err
        assert not ray.is_initialized()
    assert not (tmp_path / "results").exists()


def test_dry_run_of_the_paper_grid(capsys):
    """examples/paper.yaml (4 cpu + 0.25 gpu a trial) dry-run here: its 25 trials, and a warning
    unless this machine has a GPU and 4 CPUs."""
    assert main(["launch", str(ROOT / "examples" / "paper.yaml"), "--dry-run"]) == 0
    out, err = capsys.readouterr()
    assert "paper: 25 trials, preset paper" in out and out.count("_g0.85 ") == 25, out
    here = launch_mod.local_resources()
    if here["GPU"] < 0.25 or here["CPU"] < 4:
        assert err.startswith("warning: this machine (") and err.count("\n") == 1, err
    else:
        assert err == ""


def test_unwritable_storage_missing_dataset_changed_grid(write_grid, tmp_path, capsys):
    (tmp_path / "file").write_text("")
    path = write_grid(storage=str(tmp_path / "file" / "results"))
    assert main(["launch", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: storage {tmp_path}/file/results is not writable: ")
    assert err.count("\n") == 1

    path = write_grid(dataset=str(tmp_path / "nodata"))
    assert main(["launch", str(path)]) == 2
    assert "dataset" in capsys.readouterr().err and not (tmp_path / "results" / "g").exists()

    first = load(str(write_grid(seeds=[0])))
    launch_mod.record_grid(str(tmp_path / "results" / "g"), first, str(write_grid(seeds=[0])))
    path = write_grid(seeds=[0, 1], overrides={**TINY, "lr": 0.001})
    assert main(["launch", str(path)]) == 2
    err = capsys.readouterr().err
    assert (
        "was started with a different grid (overrides.lr: (unset) -> 0.001; seeds: [0] -> [0, 1])"
        in err
        and err.count("\n") == 1
    )


def test_resources_no_node_can_hold(write_grid, tmp_path, capsys):
    path = write_grid(resources={"cpu": 1, "gpu": 2})
    assert main(["launch", str(path)]) == 2
    err = capsys.readouterr().err
    assert "error: no node has 2 GPUs; the cluster's largest node has 0" in err
    assert err.count("\n") == 1
    assert not (tmp_path / "results" / "g").exists()


def test_fake_grid_retries_from_checkpoints_and_rerun_reruns_nothing(
    write_grid, tmp_path, toy_dataset, fake_launch, capsys, monkeypatch
):
    path = write_grid(
        settings=["complete", "one-step"],
        seeds=[0, 1],
        overrides=FAKE,
        dataset=str(toy_dataset),
        max_failures=1,
    )
    monkeypatch.setenv("FAKE_FAIL_SEED", "1")
    assert fake_launch(path) == 0
    out = capsys.readouterr().out
    assert (
        out.count(
            "RETRYING from its last checkpoint after: RuntimeError: injected failure at iteration 5"
        )
        == 2
    ), out
    assert "summary: 4/4 trials finished" in out
    exp = tmp_path / "results" / "g"
    check_rows(exp, trials=4, iterations=6)
    names = sorted(p.name for p in (exp / "metrics").iterdir())
    assert not any("0000005-0000005" in n for n in names)  # the failure path's rows: dropped
    assert len(read_parts(str(exp), "evals")) == 4 * 2 * 3
    spans = intervals(exp)
    assert max_overlap(spans) >= 2, spans  # trials ran side by side (retries blur the spans)
    assert (exp / "grid.yaml").read_text() == path.read_text()
    from ray import tune  # Tune's own reader finds each trial's reported metrics

    frame = tune.ExperimentAnalysis(str(exp)).dataframe()
    assert len(frame) == 4 and (frame["iteration"] == 6).all() and (frame["val_acc"] == 0.4).all()

    before = parts(exp)
    t0 = time.time()
    assert fake_launch(path) == 0
    assert parts(exp) == before
    assert "summary: 4/4 trials finished" in capsys.readouterr().out
    assert time.time() - t0 < 30


def test_failed_trial_is_reported_and_resumed_by_a_relaunch(
    write_grid, tmp_path, toy_dataset, fake_launch, capsys
):
    path = write_grid(
        settings=["retrieve"], seeds=[3], overrides=FAKE, dataset=str(toy_dataset), max_failures=0
    )
    assert fake_launch(path) == 1
    out = capsys.readouterr().out
    assert "retrieve_s3_g0.85 FAILED: RuntimeError: injected failure at iteration 5" in out
    assert re.search(r"retrieve_s3_g0\.85\s+FAILED.*error: RuntimeError: injected failure", out)
    assert out.strip().splitlines()[-1] == (
        f"to resume (finished trials are kept): python -m sketchsweep launch {path}"
    ), out
    exp = tmp_path / "results" / "g"
    before = parts(exp)
    assert "metrics/retrieve_s3_g0.85__0000005-0000005.parquet" in before
    # analyze reads the failure from Tune's own state and the trial's error.txt
    st = trial_status(load_results(str(exp)))
    assert st[["trial", "status", "iteration", "iterations", "error"]].values.tolist() == [
        ["retrieve_s3_g0.85", "failed", 5, 6, "RuntimeError: injected failure at iteration 5"]
    ]

    assert fake_launch(path) == 0
    after = parts(exp)
    for kept in (
        "metrics/retrieve_s3_g0.85__0000001-0000002.parquet",
        "metrics/retrieve_s3_g0.85__0000003-0000004.parquet",
        "evals/retrieve_s3_g0.85__0000003.parquet",
    ):
        assert after[kept] == before[kept]  # resumed from iteration 4, not restarted
    assert "metrics/retrieve_s3_g0.85__0000005-0000005.parquet" not in after
    check_rows(exp, trials=1, iterations=6)


@pytest.mark.slow
def test_real_trials_on_local_ray(write_grid, tmp_path, toy_dataset, capsys):
    path = write_grid(
        settings=["complete", "retrieve"],
        seeds=[0, 1],
        dataset=str(toy_dataset),
        loggers=["tensorboard"],
    )
    assert main(["launch", str(path)]) == 0
    out = capsys.readouterr().out
    assert "summary: 4/4 trials finished" in out, out
    exp = tmp_path / "results" / "g"
    check_rows(exp, trials=4, iterations=6)
    ev = read_parts(str(exp), "evals").to_pandas()
    assert len(ev) == 4 * 3 * 3 and sorted(set(ev["iteration"])) == [0, 3, 6]
    assert max_overlap(tune_spans(exp)) >= 2, tune_spans(exp)  # side by side on 2 CPUs
    m = read_parts(str(exp)).to_pandas()
    assert m["train_acc"].between(0, 1).all() and (m["iter_time_s"] > 0).all()
    games = read_parts(str(exp), "games").to_pandas()
    assert len(games) == 4 * 3 * (3 + 3 + 3)  # 4 trials, 3 points, a game per class and split
    for trial in ("complete_s0_g0.85", "retrieve_s1_g0.85"):  # the logger saw the same
        events = read_events(exp / trial / "tensorboard")
        got = scalars(events)
        assert sorted(got["train_acc"]) == list(range(1, 7))
        mine = m[m["trial"] == trial].set_index("iteration")["train_acc"]
        assert got["train_acc"] == pytest.approx(mine.to_dict(), abs=1e-6)
        strips = {(v.tag, e.step) for e in events for v in e.summary.value if v.HasField("image")}
        assert len(strips) == 3 * 3 and {s for _, s in strips} == {0, 3, 6}

    before = parts(exp)
    assert main(["launch", str(path)]) == 0
    assert parts(exp) == before


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def ray_head(tmp_path, monkeypatch):
    """A Ray head on loopback in its own session; only its processes are stopped after."""
    port = _free_port()
    temp = Path("/tmp") / f"sks-head-{os.getpid()}-{port}"  # short: unix socket paths
    # Head and driver agree on token authentication, whatever ran before in this process: a
    # driver given an explicit address uses tokens only with RAY_AUTH_MODE=token, read into
    # Ray's config (as when set in the shell before the driver starts).
    from ray._private.authentication.authentication_token_setup import _enable_token_auth

    monkeypatch.setenv("RAY_AUTH_MODE", "token")
    _enable_token_auth()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RAY_USAGE_STATS_ENABLED": "0"}
    log = open(tmp_path / "ray-head.log", "w")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ray.scripts.scripts",
            "start",
            "--head",
            "--block",
            f"--port={port}",
            f"--temp-dir={temp}",
            "--num-cpus=2",
            "--include-dashboard=false",
            "--node-ip-address=127.0.0.1",
            "--disable-usage-stats",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=env,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 60
        while (
            time.time() < deadline and "ray status" not in (tmp_path / "ray-head.log").read_text()
        ):
            assert proc.poll() is None, (tmp_path / "ray-head.log").read_text()
            time.sleep(0.5)
        yield f"127.0.0.1:{port}"
    finally:
        sid = proc.pid
        mine = [p for p in psutil.process_iter() if _sid(p) == sid]
        for p in mine:
            p.send_signal(signal.SIGKILL)
        psutil.wait_procs(mine, timeout=10)
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


def _sid(p: psutil.Process) -> int | None:
    try:
        return os.getsid(p.pid)
    except (ProcessLookupError, PermissionError):
        return None


@pytest.mark.slow
def test_launch_on_a_ray_head(write_grid, tmp_path, toy_dataset, ray_head, capsys):
    big = write_grid(settings=["one-step"], dataset=str(toy_dataset), resources={"cpu": 3})
    assert main(["launch", str(big), "--address", ray_head, "--dry-run"]) == 2
    err = capsys.readouterr().err  # the head was started with 2 CPUs
    assert (
        "no node has 3 CPUs; the cluster's largest node has 2" in err and not ray.is_initialized()
    )
    path = write_grid(settings=["one-step"], seeds=[0, 1], dataset=str(toy_dataset))
    assert main(["launch", str(path), "--address", ray_head, "--dry-run"]) == 0
    assert "g: 2 trials" in capsys.readouterr().out
    assert main(["launch", str(path), "--address", ray_head]) == 0
    assert "summary: 2/2 trials finished" in capsys.readouterr().out
    check_rows(tmp_path / "results" / "g", trials=2, iterations=6)


ROW = re.compile(
    r"^  (?P<trial>\S+)\s+(?P<status>[A-Z]+)\s+(?P<it>\d+)/(?P<total>\d+)\s+(?P<rate>[\d.]+|-)"
    r"\s+(?P<eta>\S+)\s"
)
HEAD = re.compile(r"trials: .*; elapsed (?P<elapsed>\S+), ETA (?P<eta>\S+)$")


def seconds(text: str) -> float:
    """``45s``, ``1m05s``, ``2h03m`` -> seconds (progress.duration's inverse; a ``~`` before
    it, a guessed speed in the ETA, is dropped)."""
    m = re.fullmatch(r"~?(?:(\d+)h)?(?:(\d+)m)?(?:(\d+)s)?", text)
    assert m and text.strip("~"), text
    h, mi, s = (int(g or 0) for g in m.groups())
    return 3600 * h + 60 * mi + s


def test_progress_shows_totals_speeds_etas_and_wall_times(
    write_grid, tmp_path, toy_dataset, fake_launch, capsys, monkeypatch
):
    """Every fake iteration sleeps 0.1 s, so a trial runs at most 10 it/s; each table row's ETA
    is what is left at its speed, the head's the sweep's; the summary has wall times."""
    monkeypatch.setenv("SKETCHSWEEP_PROGRESS_EVERY", "0")  # a table at every result
    monkeypatch.setenv("FAKE_SLEEP", "0.1")
    monkeypatch.setenv("FAKE_FAIL_SEED", "none")
    path = write_grid(seeds=[0, 1, 2], overrides=FAKE, dataset=str(toy_dataset))
    assert fake_launch(path) == 0
    out = capsys.readouterr().out
    rows = [m.groupdict() for line in out.splitlines() if (m := ROW.match(line))]
    heads = [m.groupdict() for line in out.splitlines() if (m := HEAD.search(line))]
    running = [r for r in rows if r["status"] == "RUNNING" and r["rate"] != "-"]
    assert running, out
    for r in running:
        assert r["total"] == "6" and 1 <= int(r["it"]) <= 6
        rate = float(r["rate"])
        assert 0 < rate <= 10.5, r  # at most one iteration per 0.1 s sleep
        assert eta_fits(seconds(r["eta"]), 6 - int(r["it"]), r["rate"]), r
    assert max(float(r["rate"]) for r in running) > 2, out  # past the workers' start-up
    assert any(r["status"] == "PENDING" and r["it"] == "0" for r in rows), out  # 3 trials, 2 CPUs
    etas = [seconds(h["eta"]) for h in heads if h["eta"] != "-"]
    assert etas and etas[-1] == 0 and max(etas) > 0, heads  # counts down to 0
    # at least the remaining iterations of the pending trial at 2 x 10 it/s
    assert max(etas) >= round(6 / 20), heads
    elapsed = [seconds(h["elapsed"]) for h in heads]
    assert elapsed == sorted(elapsed), heads
    walls = re.findall(r"complete_s\d_g0\.85\s+DONE\s+iter\s+6/6 .* wall\s+(\S+)", out)
    assert len(walls) == 3 and all(0.6 <= seconds(w) < 60 for w in walls), out
    assert "to resume" not in out

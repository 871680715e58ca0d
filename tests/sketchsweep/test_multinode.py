"""Several Ray nodes on this machine (ray.cluster_utils.Cluster: real raylets on 127.0.0.1), a
sweep of real tiny trials to s3:// on moto, a worker node lost mid-sweep, and the analysis of
the result from s3:// compared with that of a local copy."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import threading
import time
from pathlib import Path

import cluster_trial
import pandas as pd
import pytest
import ray
import ray.cloudpickle
from ray.cluster_utils import Cluster
from s3_server import assert_exact, assert_same_analysis
from sketchsweep_fakes import TINY

from sketchsweep import launch as launch_mod
from sketchsweep.grid import load
from trainables.results.storage import part_names

ROOT = Path(__file__).parents[2]
ITERS = 12
GRID = {**TINY, "iterations": ITERS, "flush_every": 2, "val_every": 2, "test_every": 6}


@pytest.fixture
def cluster(s3, tmp_path, monkeypatch):
    """A head with no CPU and two one-CPU worker nodes, all on 127.0.0.1; only they are
    stopped after. Their processes see this test's environment (S3 endpoint, credentials)."""
    temp = Path("/tmp") / f"sks-cl-{os.getpid()}"  # short: unix socket paths
    (temp / "ray").mkdir(parents=True, exist_ok=True)
    monkeypatch.setenv("RAY_TMPDIR", str(temp))
    monkeypatch.setenv("PYTHONPATH", str(ROOT))  # workers import this worktree
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    monkeypatch.setenv("CLUSTER_LOG", str(tmp_path / "log"))
    (tmp_path / "log").mkdir()
    common = {"node_ip_address": launch_mod.LOOPBACK, "include_dashboard": False}
    with launch_mod.loopback_only():
        c = Cluster(
            initialize_head=True, head_node_args={**common, "num_cpus": 0, "temp_dir": str(temp)}
        )
        try:
            c.workers = [c.add_node(**common, num_cpus=1) for _ in range(2)]
            c.wait_for_nodes()
            yield c
        finally:
            ray.shutdown()
            c.shutdown()
            shutil.rmtree(temp, ignore_errors=True)


def events(folder: Path, kind: str) -> list[dict]:
    out = [json.loads(p.read_text()) for p in folder.glob(f"{kind}-*.json")]
    return sorted(out, key=lambda e: e["time"])


def remove_when_checkpointed(c: Cluster, exp: str, log: Path, done: dict) -> None:
    """Once trials run on both workers and the one running on the second has written two
    metrics parts (so Tune holds its checkpoint), kill that node's processes, not gracefully."""
    second = c.workers[1].node_id
    deadline = time.time() + 240
    while time.time() < deadline:
        last = {e["trial"]: e["node"] for e in events(log, "attempt")}  # latest attempt's node
        on_second = sorted(t for t, node in last.items() if node == second)
        parts = [p.split("__")[0] for p in part_names(exp)]
        running = [t for t in on_second if 2 <= parts.count(t) < ITERS // 2]
        if len(set(last.values())) == 2 and running:
            done["trials"] = running
            c.remove_node(c.workers[1], allow_graceful=False)
            done["at"] = time.time()
            return
        time.sleep(0.2)


@pytest.mark.slow
def test_sweep_on_two_workers_survives_losing_one(
    cluster, s3, write_grid, toy_dataset, tmp_path, monkeypatch, capsys
):
    exp = f"{s3}/sweeps/g"
    path = write_grid(
        storage=f"{s3}/sweeps",
        settings=["complete", "one-step"],
        seeds=[0, 1],
        overrides=GRID,
        dataset=str(toy_dataset),
        max_failures=3,
    )
    pretrain = launch_mod.pretrain
    driver: list[dict] = []

    def counted(trials):
        senders, sender_of = pretrain(trials)
        driver.append({sha: hashlib.sha256(b).hexdigest() for sha, b in senders.items()})
        return senders, sender_of

    monkeypatch.setattr(launch_mod, "pretrain", counted)
    log = tmp_path / "log"
    lost: dict = {}
    killer = threading.Thread(target=remove_when_checkpointed, args=(cluster, exp, log, lost))
    ray.cloudpickle.register_pickle_by_value(cluster_trial)
    killer.start()
    try:
        rc = launch_mod.launch(
            str(path), address=cluster.address, _run_trial=cluster_trial.run_trial
        )
    finally:
        killer.join()
        ray.cloudpickle.unregister_pickle_by_value(cluster_trial)
    out = capsys.readouterr().out
    assert rc == 0 and "summary: 4/4 trials finished" in out, out
    assert lost, "no worker was removed"

    attempts = events(log, "attempt")
    first, second = (w.node_id for w in cluster.workers)
    before = [e for e in attempts if e["time"] < lost["at"]]
    assert {e["node"] for e in before} == {first, second}  # both workers ran trials
    after = [e for e in attempts if e["time"] > lost["at"]]
    assert {e["node"] for e in after} == {first}
    moved = [e for e in after if e["trial"] in lost["trials"]]
    assert moved and all(e["resumed"] for e in moved)  # from their checkpoint on S3

    with capsys.disabled():
        print(
            f"\n{len(before)} attempts before the loss (on 2 workers), {len(after)} after (on "
            f"1); moved and resumed from a checkpoint: {', '.join(lost['trials'])}"
        )
    # The sender: pretrained once by the driver, handed to every attempt, never by a worker.
    assert len(driver) == 1 and len(driver[0]) == 1
    (sha,) = driver[0].values()
    assert {e["sender_sha"] for e in attempts} == {sha}
    assert events(log, "worker-pretrain") == []

    trials = [c.name for c in load(str(path)).trials()]
    ev = assert_exact(exp, trials, ITERS, [0, 6, 12])
    # Analysis of the cluster's sweep from s3:// is that of a local copy.
    out_dir = assert_same_analysis(exp, tmp_path)
    table = pd.read_csv(out_dir / "table1.csv")
    last = ev[ev["iteration"] == ITERS].groupby(["setting", "split"])["acc"].mean()
    assert table.set_index(["setting", "split"])["acc_mean"].to_dict() == pytest.approx(
        last.to_dict(), abs=1e-12
    )
    assert len(table) == 2 * 3 and set(table["n_seeds"]) == {2}

"""A launch is never silent (README, "Watching a sweep"): a tiny real sweep's output line by
line, a wait for another process's pretraining of the same sender, and trials whose progress
reports change nothing they store."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml
from sketchsweep_fakes import TINY

from sketchsweep import launch as launch_mod
from sketchsweep import progress as pg
from trainables.results.sink import Sink
from trainables.results.storage import ParquetSink, read_parts

ROOT = Path(__file__).parents[2]
HEARTBEAT = 3.0
"""The heartbeat of the subprocess sweep (the default, 30 s, would check little in a short
sweep); a gap may exceed it by SLACK (the heartbeat thread wakes every 0.3 s, the machine is
loaded)."""
SLACK = 2.5


def timed_lines(proc: subprocess.Popen) -> list[tuple[float, str]]:
    """Every line (ended by \\n or \\r: tqdm's updates too) of ``proc``'s output with the
    monotonic time it came, until the output closes."""
    out: list[tuple[float, str]] = []
    buf = b""
    while chunk := os.read(proc.stdout.fileno(), 65536):
        now = time.monotonic()
        buf += chunk
        *done, buf = re.split(rb"[\r\n]", buf)
        out += [(now, ln.decode(errors="replace")) for ln in done if ln.strip()]
    if buf.strip():
        out.append((time.monotonic(), buf.decode(errors="replace")))
    return out


def run_timed(
    argv: list[str], tmp_path: Path, env: dict[str, str], timeout: float
) -> tuple[int, list[tuple[float, str]]]:
    """``python -m sketchsweep ARGV`` in a subprocess, the heartbeat at HEARTBEAT s and a
    cache of its own (the sender is pretrained there): its exit status and its timed lines,
    the first at the time it started."""
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "PYTHONUNBUFFERED": "1",
        "SKETCHSWEEP_HEARTBEAT_S": str(HEARTBEAT),
        "SKETCHSWEEP_CACHE": str(tmp_path / "cache"),
        **env,
    }
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "sketchsweep", *argv],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,  # its Ray processes too: killed with it if the test fails
    )
    lines: list[tuple[float, str]] = [(t0, "(started)")]
    reader = threading.Thread(target=lambda: lines.extend(timed_lines(proc)), daemon=True)
    reader.start()
    try:
        rc = proc.wait(timeout=timeout)
        reader.join(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return rc, lines


def assert_no_gap(lines: list[tuple[float, str]]) -> None:
    """No two of the timed ``lines`` more than HEARTBEAT + SLACK apart."""
    times = [t for t, _ in lines]
    gaps = [b - a for a, b in zip(times, times[1:])]
    worst = max(range(len(gaps)), key=gaps.__getitem__)
    print(
        f"{len(lines)} lines in {times[-1] - times[0]:.0f} s, the longest gap {gaps[worst]:.1f} s"
    )
    assert gaps[worst] <= HEARTBEAT + SLACK, (gaps[worst], lines[max(0, worst - 3) : worst + 2])


@pytest.mark.slow
def test_a_real_sweep_says_something_at_least_every_heartbeat(tmp_path, toy_dataset):
    """Two real TINY trials through ``sketchsweep launch`` in a subprocess, the heartbeat at
    HEARTBEAT s: no gap longer than it (+ SLACK) from the start to the summary, and the lines
    say what the launch waits for."""
    grid = {
        "name": "quiet",
        "storage": str(tmp_path / "results"),
        "settings": ["complete"],
        "seeds": [0, 1],
        "dataset": str(toy_dataset),
        "overrides": dict(TINY),
        "resources": {"cpu": 1, "gpu": 0},
    }
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(grid))
    short_tmp = tempfile.mkdtemp(prefix="sks-quiet-", dir="/tmp")  # Ray's socket paths
    env = {"TMPDIR": short_tmp, "RAY_USAGE_STATS_ENABLED": "0",
           "SKETCHSWEEP_PROGRESS_EVERY": str(HEARTBEAT)}  # fmt: skip
    rc, lines = run_timed(["launch", str(path)], tmp_path, env, timeout=540)
    text = "\n".join(ln for _, ln in lines)
    assert rc == 0, text
    summary = next(i for i, (_, ln) in enumerate(lines) if ln.startswith("summary: "))
    assert lines[summary][1] == "summary: 2/2 trials finished", text
    assert_no_gap(lines[: summary + 1])
    assert "starting a local Ray instance" in text
    assert re.search(r"sender \w+ for 2 trials: from the cache, else pretrained now", text)
    assert "pretrain sender" in text  # its tqdm bar
    for s in (0, 1):
        assert f"complete_s{s}_g0.85: playing the iteration-0 test games" in text, text
    assert re.search(r"trials: .*running.*; elapsed \S+, ETA ~?\S+$", text, re.M), text
    assert lines[-1][0] - lines[summary][0] < 60  # and then it ends


@pytest.mark.slow
def test_a_trial_says_something_at_least_every_heartbeat(tmp_path, toy_dataset):
    """``sketchsweep trial`` in a subprocess, a checkpoint only at its end: a line at least
    every HEARTBEAT s (+ SLACK) from its start to its last, its iteration and speed between
    checkpoints, and what it waits for meanwhile (the sender's pretraining, the test games)."""
    over = {**TINY, "iterations": 40, "flush_every": 40, "test_every": 20}
    sets = [a for k, v in over.items() for a in ("--set", f"{k}={v}")]
    argv = ["trial", "--setting", "complete", "--seed", "0", "--gamma", "0.85",
            "--dataset", str(toy_dataset), *sets, "--out", str(tmp_path / "exp")]  # fmt: skip
    rc, lines = run_timed(argv, tmp_path, {}, timeout=540)
    text = "\n".join(ln for _, ln in lines)
    assert rc == 0, text
    assert lines[-1][1].startswith("complete_s0_g0.85: done"), text
    assert_no_gap(lines)
    assert "pretrain sender" in text  # its tqdm bar
    assert re.search(r"^\S+ complete_s0_g0\.85: playing the iteration-0 test games", text, re.M)
    between = [
        int(m[1])
        for _, ln in lines
        if (m := re.search(r"complete_s0_g0\.85 (\d+)/40 \([\d.]+ it/s, ETA \S+\)$", ln))
    ]
    assert between and min(between) < 40, text  # lines before its one checkpoint, at 40
    assert re.search(r"complete_s0_g0\.85 40/40 train_acc .*, ETA 0s\)$", text, re.M), text


def test_waiting_for_another_process_pretraining_names_the_lock_and_its_pid(
    tmp_path, toy_dataset, monkeypatch, capsys
):
    """Another process holds the sender's lock for a while: launch.pretrain says at once which
    lock and which pid it waits for, then again every heartbeat, then pretrains itself."""
    from trainables import pretrain as pt
    from trainables.config import make_config
    from trainables.data import load_dataset

    monkeypatch.setenv("SKETCHSWEEP_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("SKETCHSWEEP_HEARTBEAT_S", "0.5")
    cfg = make_config("quick", **TINY, dataset=str(toy_dataset))
    ds = load_dataset(cfg.data, size=cfg.renderer.canvas_size)
    sender = tmp_path / "cache" / "senders" / f"{pt.sender_key(cfg.sender_spec, ds)}.pt"
    sender.parent.mkdir(parents=True)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from pathlib import Path; from trainables.pretrain import "
            "sender_lock\nwith sender_lock(Path(sys.argv[1])):\n print('held', flush=True)\n"
            " time.sleep(2.5)",
            str(sender),
        ],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline() == "held\n"
        assert Path(f"{sender}.lock.pid").exists()
        with pg.Heartbeat():
            senders, sender_of = launch_mod.pretrain([cfg])
    finally:
        holder.kill() if holder.poll() is None else None
        holder.wait()
    out = capsys.readouterr().out
    lock = f"{sender}.lock"
    assert f"waiting for {lock}: pid {holder.pid} (since " in out, out
    assert re.search(
        rf"still waiting for {re.escape(lock)} \(\d+ s so far\), held by pid {holder.pid}", out
    ), out
    assert list(sender_of) == [cfg.name] and len(senders) == 1
    assert sender.exists() and not Path(f"{lock}.pid").exists()  # the pid file goes too


class Told(Sink):
    """A sink that records what the loop tells its ``progress``."""

    def __init__(self) -> None:
        self.told: list[tuple[int, str]] = []

    def progress(self, iteration: int, doing: str) -> None:
        self.told.append((iteration, doing))


def test_progress_calls_change_nothing_stored(tmp_path, toy_dataset):
    """The loop tells its sinks where it is (the iteration-0 tests, every iteration, every
    test point); the rows and evaluations stored beside a sink that listens equal those stored
    alone."""
    from trainables.config import make_config
    from trainables.loop import run_trial

    cfg = make_config("quick", **TINY, dataset=str(toy_dataset))
    told = Told()
    run_trial(cfg, [ParquetSink(str(tmp_path / "told"), cfg.name), told])
    run_trial(cfg, [ParquetSink(str(tmp_path / "plain"), cfg.name)])
    n = cfg.optim.iterations
    tests = [(i, "testing") for i in range(1, n + 1) if i % cfg.test_every == 0 or i == n]
    assert told.told[0] == (0, "testing")
    assert [t for t in told.told if t[1] == "training"] == [
        (i, "training") for i in range(1, n + 1)
    ]
    assert [t for t in told.told[1:] if t[1] == "testing"] == tests

    def rows(folder: Path, kind: str) -> pd.DataFrame:  # parts in name order, rows as stored
        return (
            read_parts(str(folder), kind).to_pandas().drop(columns="iter_time_s", errors="ignore")
        )

    for kind in ("metrics", "evals", "games"):
        pd.testing.assert_frame_equal(rows(tmp_path / "told", kind), rows(tmp_path / "plain", kind))

"""Load: a grid of 24 tiny real trials on 2 cores finishes with every result, in bounded
memory, and leaves small folders (our Parquet and Tune's own files alike)."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pandas as pd
import psutil
import pytest
import ray
import yaml
from sketchsweep_fakes import TINY

from sketchsweep import launch as launch_mod
from sketchsweep.cli import main, run_one
from sketchsweep.grid import load
from trainables.config import SETTINGS
from trainables.results.storage import read_parts

SEEDS = [0, 1, 2, 3]
# The smallest trials: 16 px canvas, 3 iterations, one checkpoint, 8-d projections.
SMALL = {
    **TINY,
    "canvas_size": 16,
    "embed_dim": 8,
    "iterations": 3,
    "flush_every": 3,
    "val_every": 3,
    "test_every": 3,
}
MB = 1e6
TUNE_LOGS = ("result.json", "progress.csv", "events.out")


class RssSampler(threading.Thread):
    """Peak RSS of this process and of its whole process tree (Ray's processes and workers)."""

    def __init__(self, every: float = 0.25) -> None:
        super().__init__(daemon=True)
        self.every, self.stop = every, threading.Event()
        self.peak_total = self.peak_driver = self.peak_workers = 0
        self.peak_procs = 0

    def run(self) -> None:
        me = psutil.Process()
        while not self.stop.is_set():
            total = driver = me.memory_info().rss
            workers = 0
            procs = me.children(recursive=True)
            for p in procs:
                try:
                    rss = p.memory_info().rss
                    total += rss
                    if p.name().startswith("ray::") or "default_worker" in " ".join(p.cmdline()):
                        workers += rss
                except psutil.Error:
                    pass
            self.peak_total = max(self.peak_total, total)
            self.peak_driver = max(self.peak_driver, driver)
            self.peak_workers = max(self.peak_workers, workers)
            self.peak_procs = max(self.peak_procs, len(procs))
            self.stop.wait(self.every)


def sizes(exp: Path, trial: str) -> dict[str, int]:
    """Bytes of a trial's results, by kind: our layout's files and Tune's trial folder."""
    ours = [
        *(exp / "metrics").glob(f"{trial}__*"),
        *(exp / "evals").glob(f"{trial}__*"),
        *(exp / "configs").glob(f"{trial}.json"),
        *(exp / "sketches" / trial).rglob("*"),
    ]
    tune = list((exp / trial).rglob("*"))
    return {
        "ours": sum(p.stat().st_size for p in ours if p.is_file()),
        "tune": sum(p.stat().st_size for p in tune if p.is_file()),
    }


@pytest.mark.slow
def test_24_tiny_trials_complete_in_bounded_memory_and_small_folders(
    tmp_path, toy_dataset, monkeypatch, capsys
):
    grid = {
        "name": "load",
        "storage": str(tmp_path / "results"),
        "settings": list(SETTINGS),
        "seeds": SEEDS,
        "dataset": str(toy_dataset),
        "overrides": SMALL,
        "resources": {"cpu": 1, "gpu": 0},
    }
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(grid))
    pretrain = launch_mod.pretrain
    distinct: list[int] = []

    def counted(trials):
        senders, sender_of = pretrain(trials)
        distinct.append(len(senders))
        return senders, sender_of

    monkeypatch.setattr(launch_mod, "pretrain", counted)
    sampler = RssSampler()
    sampler.start()
    t0 = time.time()
    try:
        rc = main(["launch", str(path)])
    finally:
        sampler.stop.set()
        sampler.join()
    took = time.time() - t0
    out = capsys.readouterr().out
    assert rc == 0 and "summary: 24/24 trials finished" in out, out
    assert not ray.is_initialized()
    assert distinct == [1]  # one pretrained sender shared by all 24 trials

    exp = tmp_path / "results" / "load"
    m = read_parts(str(exp)).to_pandas()
    assert len(m) == 24 * 3 and not m.duplicated(["trial", "iteration"]).any()
    assert m.groupby("trial")["iteration"].apply(list).tolist() == [[1, 2, 3]] * 24
    ev = read_parts(str(exp), "evals").to_pandas()
    assert len(ev) == 24 * 2 * 3  # iterations 0 and 3, three splits

    # Workers are reused trial after trial: the last trial is what it is in a fresh process.
    last = next(c for c in load(str(path)).trials() if c.name == "cumulative_s3_g0.85")
    assert run_one(last, str(tmp_path / "alone")) == 0
    cols = [c for c in m.columns if c != "iter_time_s"]
    alone = read_parts(str(tmp_path / "alone")).to_pandas()[cols]
    swept = m[m["trial"] == "cumulative_s3_g0.85"][cols].reset_index(drop=True)
    pd.testing.assert_frame_equal(swept, alone, check_exact=True)

    trials = sorted(set(m["trial"]))
    per_trial = {t: sizes(exp, t) for t in trials}
    ours = max(s["ours"] for s in per_trial.values())
    tune = max(s["tune"] for s in per_trial.values())
    total = sum(p.stat().st_size for p in exp.rglob("*") if p.is_file())
    tune_logs = [
        (p, p.stat().st_size)
        for t in trials
        for p in (exp / t).rglob("*")
        if p.name.startswith(TUNE_LOGS)
    ]
    biggest_log = max((s for _, s in tune_logs), default=0)
    with capsys.disabled():
        print(
            f"\n24 trials in {took:.0f} s; peak RSS: driver {sampler.peak_driver / MB:.0f} MB, "
            f"workers {sampler.peak_workers / MB:.0f} MB, whole tree "
            f"{sampler.peak_total / MB:.0f} MB ({sampler.peak_procs} processes); per trial: "
            f"our files <= {ours / MB:.2f} MB, Tune's folder <= {tune / MB:.2f} MB "
            f"(Tune logs <= {biggest_log / 1e3:.1f} kB); experiment {total / MB:.1f} MB"
        )
    # No bound on ``took``: speed lives in the bench, not in tests (it is printed above; a
    # 180 s bound failed at 186 s on 2 cores shared with two trials).
    assert sampler.peak_total < 12e9 and sampler.peak_driver < 3e9
    assert ours + tune < 5 * MB  # everything a tiny trial leaves
    assert biggest_log < 50e3  # Tune's per-trial loggers are off (TUNE_DISABLE_AUTO_...)

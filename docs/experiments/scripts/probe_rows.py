"""Short probe trials of docs/results.md ("Reference fidelity, row by row"), two at a time.

Each probe is ``python -m sketchsweep trial`` with the quick preset and ``--set`` overrides,
one core each; a finished probe (its metrics reach the last iteration) is not run again.
Then ``--summary`` prints, per probe, the mean training steps at iterations 30 and the last,
validation accuracy, the k-step probes and the first step's pi_R(wait).

    python docs/experiments/scripts/probe_rows.py --out /tmp/probes --iterations 60 --seeds 0-4 \\
        --probe ref --probe noise:sender_noise=0.05 --settings complete [--jobs 2]
    python docs/experiments/scripts/probe_rows.py --out /tmp/probes --summary   # a row per probe trial
    python docs/experiments/scripts/probe_rows.py --out /tmp/probes --levers    # counted per probe, setting
"""

from __future__ import annotations

import argparse
import itertools
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd


def parse_probe(text: str) -> tuple[str, list[str]]:
    """'name:k=v,k=v' -> (name, ['k=v', ...]); 'ref' -> ('ref', [])."""
    name, _, sets = text.partition(":")
    return name, [s for s in sets.split(",") if s]


def seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def done(folder: Path, iterations: int) -> bool:
    parts = list((folder / "metrics").glob("*.parquet"))
    return bool(parts) and max(int(p.stem.split("-")[-1]) for p in parts) >= iterations


def run(args) -> None:
    jobs = []
    for (name, sets), setting, seed in itertools.product(
        [parse_probe(p) for p in args.probe], args.settings, seeds(args.seeds)
    ):
        folder = Path(args.out) / f"{name}__{setting}__s{seed}"
        if done(folder, args.iterations):
            continue
        cmd = [sys.executable, "-m", "sketchsweep", "trial", "--setting", setting, "--seed",
               str(seed), "--gamma", str(args.gamma), "--preset", args.preset, "--iterations",
               str(args.iterations), "--set", "threads=1", "--set", "val_every=10",
               "--set", f"test_every={args.iterations}", "--out", str(folder)]
        for s in sets:
            cmd += ["--set", s]
        jobs.append((folder, cmd))
    running: list[tuple[Path, subprocess.Popen, float]] = []
    while jobs or running:
        while jobs and len(running) < args.jobs:
            folder, cmd = jobs.pop(0)
            folder.mkdir(parents=True, exist_ok=True)
            log = open(folder / "log.txt", "w")
            running.append((folder, subprocess.Popen(cmd, stdout=log, stderr=log), time.time()))
        time.sleep(5)
        for item in list(running):
            folder, proc, t0 = item
            if proc.poll() is not None:
                running.remove(item)
                print(f"{folder.name}: exit {proc.returncode} in {time.time() - t0:.0f} s",
                      flush=True)


def summary(out: Path) -> pd.DataFrame:
    rows = []
    for folder in sorted(out.iterdir()):
        parts = sorted((folder / "metrics").glob("*.parquet"))
        if not parts:
            continue
        m = pd.concat([pd.read_parquet(p) for p in parts]).sort_values("iteration")
        name, setting, seed = folder.name.split("__")
        last = int(m["iteration"].max())
        val = m.dropna(subset=["val_acc"])

        def at(col, it, frame=m):
            r = frame[frame["iteration"] == it]
            return float(r[col].iloc[0]) if len(r) else float("nan")

        ev = pd.concat([pd.read_parquet(p) for p in (folder / "evals").glob("*.parquet")])
        seen = ev[(ev["split"] == "seen") & (ev["iteration"] == ev["iteration"].max())]
        rows.append({
            "probe": name, "setting": setting, "seed": int(seed[1:]), "last": last,
            "steps30": m[m["iteration"].between(26, 30)]["train_steps"].mean(),
            "steps_last": m[m["iteration"] > last - 5]["train_steps"].mean(),
            "val_acc": at("val_acc", last, val), "val_steps": at("val_steps", last, val),
            "k1": at("val_acc_1", last, val), "k7": at("val_acc_7", last, val),
            "ref_k1": at("val_ref_acc_1", last, val), "ref_k7": at("val_ref_acc_7", last, val),
            "wait0": at("val_wait_first", last, val),
            "seen_test": float(seen["acc"].iloc[0]) if len(seen) else float("nan"),
            # into waiting: 6+ mean steps by iteration 30, or (one-step) no game chosen at the end
            "collapsed": bool(m[m["iteration"].between(26, 30)]["train_steps"].mean() >= 6
                              or at("val_acc", last, val) < 0.05),
        })
    return pd.DataFrame(rows)


def levers(table: pd.DataFrame) -> pd.DataFrame:
    """Per (probe, setting): seeds, how many collapsed into waiting (the criterion above), how
    many wait in every validation game at the end, how many escaped (validation accuracy
    above 0.5, where a guess beats a wait), and the mean validation accuracy at the end."""
    waiting = (table["val_acc"] < 0.05) | (table["val_steps"] >= 6.5)
    g = table.assign(waiting=waiting, escaped=table["val_acc"] > 0.5).groupby(
        ["probe", "setting"], sort=False
    )
    return g.agg(seeds=("seed", "size"), last=("last", "max"), collapsed=("collapsed", "sum"),
                 waiting_at_end=("waiting", "sum"), escaped=("escaped", "sum"),
                 val_acc=("val_acc", "mean")).reset_index()


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--out", required=True)
    p.add_argument("--probe", action="append", default=[])
    p.add_argument("--settings", nargs="+", default=["complete"])
    p.add_argument("--seeds", default="0-4")
    p.add_argument("--iterations", type=int, default=60)
    p.add_argument("--gamma", type=float, default=0.85)
    p.add_argument("--preset", default="quick")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--summary", action="store_true")
    p.add_argument("--levers", action="store_true", help="the summary counted per probe")
    args = p.parse_args()
    if args.summary or args.levers:
        pd.set_option("display.width", 200)
        table = summary(Path(args.out))
        print((levers(table) if args.levers else table).round(3).to_string(index=False))
    else:
        run(args)


if __name__ == "__main__":
    main()

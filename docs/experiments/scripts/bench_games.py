"""The cost of recording the viewer's games (trainables/record.py): time per evaluation point
and bytes per evaluation point and per trial, beside the test games it adds to.

    python docs/experiments/scripts/bench_games.py [--preset quick] [--repeats 3] [--sender FILE] [--set k=v ...]

Without ``--sender`` the sender is freshly initialised (nothing is pretrained); a pretrained
sender's canvases hold other strokes, so their PNGs differ somewhat in size.
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import time

import numpy as np
import pyarrow as pa
import torch
from trainables.trainable import Trial

from sketchsweep.cliargs import parse_sets
from trainables.bench.measure import sender_bytes
from trainables.config import make_config
from trainables.data import SPLITS, test_games
from trainables.record import record_games
from trainables.results.storage import GAMES_SCHEMA, _parquet_bytes


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--preset", default="quick")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sender", help="a pretrained sender's state file (default: a fresh one)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    args = p.parse_args()
    cfg = make_config(args.preset, **parse_sets(args.set))
    torch.set_num_threads(1)
    sender = open(args.sender, "rb").read() if args.sender else sender_bytes(cfg)
    trial = Trial(cfg, sender_init=sender)
    games = {s: test_games(trial.ds, s) for s in SPLITS}
    times: dict[str, list[float]] = {"test": [], "record_0": [], "record": []}
    keys = {"trial": "t", "setting": "s", "seed": 0, "gamma": 1.0}
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        _, arrays = trial.test(games)
        t1 = time.perf_counter()
        rows = record_games(trial, games, {**keys, "iteration": 0})
        t2 = time.perf_counter()
        later = record_games(trial, games, {**keys, "iteration": 1})
        times["test"].append(t1 - t0)
        times["record_0"].append(t2 - t1)
        times["record"].append(time.perf_counter() - t2)
    first = len(_parquet_bytes(pa.Table.from_pylist(rows, schema=GAMES_SCHEMA)))
    part = len(_parquet_bytes(pa.Table.from_pylist(later, schema=GAMES_SCHEMA)))
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    o = cfg.optim
    points = len({0, *range(cfg.test_every, o.iterations + 1, cfg.test_every), o.iterations})
    out = {
        "preset": args.preset,
        "canvas": cfg.renderer.canvas_size,
        "games_recorded": len(rows),
        "steps_recorded": sum(r["choice_step"] for r in rows),
        "test_s": statistics.median(times["test"]),
        "record_s_iteration_0": statistics.median(times["record_0"]),
        "record_s_later": statistics.median(times["record"]),
        "games_part_bytes_iteration_0": first,
        "games_part_bytes_later": part,
        "images_bytes": sum(
            len(r["sketch"]) + len(r["sender_image"]) + sum(map(len, r["context"])) for r in rows
        ),
        "canvas_png_bytes": sum(sum(map(len, r["canvases"])) for r in rows),
        "sketches_npz_bytes": len(buf.getvalue()),
        "evaluation_points": points,
        "games_bytes_per_trial": first + part * (points - 1),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()

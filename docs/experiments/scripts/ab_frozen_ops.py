"""A/B: a quick train_step with the config field frozen_ops on and off (alternating, 1 thread).

Usage: python docs/experiments/scripts/ab_frozen_ops.py [REPEATS]   (docs/benchmarks.md quotes its medians)
"""

import statistics
import sys
import time

import torch
from trainables.trainable import Trial

from trainables.config import make_config
from trainables.data import load_dataset

torch.set_num_threads(1)
ITERS = 8  # timed train steps per repeat and mode

configs = {m: make_config("quick", setting="complete", frozen_ops=m == "frozen")
           for m in ("frozen", "plain")}
ds = load_dataset(configs["frozen"].data, size=configs["frozen"].renderer.canvas_size)
times = {"frozen": [], "plain": []}
for rep in range(int(sys.argv[1]) if len(sys.argv) > 1 else 3):
    for mode in ("plain", "frozen"):
        torch.manual_seed(0)
        t = Trial(configs[mode], dataset=ds)
        t.train_step()  # warm-up
        st = time.perf_counter()
        for _ in range(ITERS):
            t.train_step()
        times[mode].append((time.perf_counter() - st) / ITERS)
        print(mode, rep, f"{times[mode][-1] * 1000:.0f} ms/it", flush=True)
for k, v in times.items():
    print(k, "median", f"{statistics.median(v) * 1000:.0f} ms/it")
print("frozen/plain", statistics.median(times["frozen"]) / statistics.median(times["plain"]))

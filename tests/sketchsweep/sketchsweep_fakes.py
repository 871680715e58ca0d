"""A stand-in for trainables.loop.run_trial: the Sink contract, no science, fast.

It writes one metrics row per iteration, an eval row set and a canvas file every ``test_every``
iterations, and a checkpoint (its iteration as JSON) at every flush; to a sink with a
``validation`` (a search's) it hands the rows and the row of each validation as the loop does.
Its validation accuracy is 0.4 + wait_bias / 10 (a search over wait_bias ranks its points by
it), its rows carry a searched trial's point; with ``$FAKE_FAIL_DIR``
set it fails once at iteration ``$FAKE_FAIL_AT`` (a marker file remembers that it did), only
the trials of seed ``$FAKE_FAIL_SEED`` if that is set.
"""

from __future__ import annotations

import json
import math
import os
import time

import numpy as np

from trainables.results.sink import Sinks

# A trial of a few seconds on a 32 px canvas: 3 + 3 classes of 4 images, tiny budgets.
TINY = {
    "canvas_size": 32,
    "backbone": "efficientnet_lite0",
    # 8, not 4: with one torch thread, oneDNN's convolutions on a 4-channel sender corrupt
    # the heap on some CPUs (seen on an AMD EPYC, torch 2.14.1: "corrupted double-linked
    # list" in pretraining; fine at 8 and 16, or with torch.backends.mkldnn off)
    "sender_width": 8,
    "curve_samples": 4,
    "pretrain_iterations": 2,
    "pretrain_batch": 4,
    "iterations": 6,
    "batch_size": 4,
    "warmup": 2,
    "val_every": 2,
    "val_batches": 1,
    "test_every": 3,
    "flush_every": 2,
    "max_steps": 3,
    "train_classes": 3,
    "unseen_classes": 3,
    "seen_per_class": 2,
    "unseen_per_class": 2,
    "unseen_class_per_class": 2,
    # the quick preset's science rows before they became the contrast's
    "strokes_per_step": 5,
    "sender_norm": "batch",
    "backbone_input": "raw_bgr",
    "scale_logits": False,
    "sender_lr": 3e-5,
}

# A fake sweep's trials: 6 iterations, a checkpoint every 2, tests at 0, 3 and 6.
FAKE = {"iterations": 6, "flush_every": 2, "test_every": 3, "val_every": 2}


def eta_fits(eta: float, left: int, rate: str) -> bool:
    """An ETA printed in whole seconds fits ``left`` iterations at a speed printed as ``rate``
    (two decimals): within half a second of left / speed for some speed that rounds to it."""
    r = float(rate)
    return left / (r + 0.005) - 0.5 <= eta <= left / max(r - 0.005, 1e-9) + 0.5


def no_pretrain(trials: list) -> tuple[dict[str, bytes], dict[str, str]]:
    """launch.pretrain's stand-in: one empty sender for every trial (the fakes read none)."""

    return {"x": b""}, {c.name: "x" for c in trials}


def run_trial(cfg, sinks, state=None, sender_init=None, dataset=None):
    it = json.loads(state)["iteration"] if state else 0
    flat = cfg.to_flat()
    ident = {"setting": cfg.game.setting, "seed": cfg.seed, "gamma": cfg.game.gamma, **cfg.point}
    sink = Sinks(sinks)
    validation = sink.validation
    sink.start(it, flat)
    fail_dir, fail_at = os.environ.get("FAKE_FAIL_DIR"), int(os.environ.get("FAKE_FAIL_AT", 0))
    if os.environ.get("FAKE_FAIL_SEED", str(cfg.seed)) != str(cfg.seed):
        fail_dir = None
    marker = os.path.join(fail_dir, f"{cfg.game.setting}_{cfg.seed}") if fail_dir else None
    buf, last = [], {}
    val_acc = 0.4 + cfg.receiver.wait_bias / 10
    try:
        while it < cfg.optim.iterations:
            time.sleep(float(os.environ.get("FAKE_SLEEP", 0.05)))
            it += 1
            row = {
                **ident,
                "iteration": it,
                "train_acc": 0.5,
                "iter_time_s": 0.05,
                "val_acc": val_acc if it % cfg.val_every == 0 else math.nan,
            }
            buf.append(row)
            if marker and it == fail_at and not os.path.exists(marker):
                open(marker, "w").close()  # row `it` is buffered: the failure path flushes it
                raise RuntimeError(f"injected failure at iteration {it}")
            last.update({k: v for k, v in row.items() if isinstance(v, float) and v == v})
            if it % cfg.test_every == 0 or it == cfg.optim.iterations:
                sink.evals(
                    [
                        {**ident, "iteration": it, "split": s, "acc": 0.5, "steps": 2.0, "games": 3}
                        for s in ("seen", "unseen_instance", "unseen_class")
                    ]
                )
                sink.canvases(it, {"canvases": np.zeros((3, 8, 8), np.uint8)})
            if it % cfg.flush_every == 0 or it == cfg.optim.iterations:
                sink.metrics(buf)
                buf = []
                sink.checkpoint(
                    json.dumps({"iteration": it}).encode(), it, {"iteration": it, **last}
                )
            if validation is not None and it % cfg.val_every == 0:
                sink.metrics(buf)
                buf = []
                validation(it, row)
    finally:
        if buf:
            sink.metrics(buf)
        sink.close()
    return {"iteration": it, **last}

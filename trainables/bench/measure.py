"""The whole bench: our iteration and evaluation timed, the straightforward one compared
from the same states, scaling with batch and canvas, and the notes.

torch, and the modules of trainables that import it, are imported inside the functions:
``sketchsweep --help`` registers the bench and must stay fast.
"""

from __future__ import annotations

import copy
import io
import statistics
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from trainables.bench.baseline import straightforward_step
from trainables.bench.split import (
    bench_renderer,
    count_sender_calls,
    measure_split,
    restore,
    snapshot,
)
from trainables.bench.timing import (
    count_flops,
    cuda_peak_mb,
    device_name,
    median_time,
    peak_matmul_flops,
    rss_mb,
    timed,
)
from trainables.config import from_flat, validate
from trainables.data import load_dataset
from trainables.errors import UserError
from trainables.results.columns import CHECKPOINT_FILE

SCALE_BATCHES = "16,32,64"
SCALE_CANVASES = "64,128"


def sender_bytes(cfg) -> bytes:
    """State of a freshly initialised sender: Trial skips pretraining with it."""
    import torch

    from trainables.agents import make_sender

    torch.manual_seed(cfg.seed)
    buf = io.BytesIO()
    torch.save(make_sender(cfg.sender_spec).state_dict(), buf)
    return buf.getvalue()


def _load_backbone(cfg, notes: list[str]):
    """The configured backbone, or the same architecture with random weights (said in notes)."""
    from trainables.backbones import BackboneError, load_backbone, random_backbone

    r = cfg.receiver
    try:
        return load_backbone(r.backbone, r.backbone_weights, r.feature_dropout, r.backbone_input)
    except BackboneError as e:
        notes.append(
            f"random backbone weights: {r.backbone} weights not found "
            f"({' '.join(str(e).split())[:120]}...); timings only, losses are still compared"
        )
        return random_backbone(r.backbone, r.feature_dropout, r.backbone_input)


def _make_trial(cfg, backbone, dataset=None):
    """A Trial with a fresh sender and a copy of ``backbone``."""
    from trainables.trial import Trial

    ds = dataset or load_dataset(cfg.data, size=cfg.renderer.canvas_size)
    return Trial(cfg, sender_init=sender_bytes(cfg), dataset=ds, backbone=copy.deepcopy(backbone))


def _time_steps(trial, repeats: int) -> tuple[list[tuple], list[float], list[dict], list[int]]:
    """Time ``repeats`` train_steps: (state before each, seconds, outputs, steps drawn)."""
    states, times, outs, drawn = [], [], [], []
    for _ in range(repeats):
        states.append(snapshot(trial))
        with count_sender_calls(trial) as n:
            dt, out = timed(trial.train_step, trial.device)
        times.append(dt)
        outs.append(out)
        drawn.append(n[0])
    return states, times, outs, drawn


def read_state(path: str) -> bytes:
    """A trial's checkpoint: a ``state_*.pt`` file, a trial's checkpoint folder, or an
    experiment folder holding one trial (its newest intact checkpoint)."""
    p = Path(path)
    if p.is_file():
        return p.read_bytes()
    if not p.is_dir():
        raise UserError(f"--state {path}: no such file or folder: give a checkpoint "
                        "(checkpoints/<trial>/state_*.pt) or its experiment folder")
    folders = [p] if any(CHECKPOINT_FILE.match(f.name) for f in p.iterdir()) else sorted(
        d for d in (p / "checkpoints").glob("*") if d.is_dir())
    if len(folders) != 1:
        names = ", ".join(d.name for d in folders) or "none"
        raise UserError(f"--state {path}: {len(folders)} trials with checkpoints ({names}): "
                        "give one trial's folder, e.g. <experiment>/checkpoints/<trial>")
    files = sorted(f for f in folders[0].iterdir() if CHECKPOINT_FILE.match(f.name))
    if not files:
        raise UserError(f"--state {path}: no checkpoint in {folders[0]}")
    return files[-1].read_bytes()


def state_config(state: bytes, **sets):
    """The config a checkpoint was trained with, with ``sets`` (device, threads) applied."""
    import torch

    st = torch.load(io.BytesIO(state), map_location="cpu", weights_only=False)
    return from_flat({**st["config"], **sets})


def trained_timing(cfg, backbone, ds, repeats: int, state: bytes | None, notes: list[str]):
    """What a real trial pays: its pretrained sender, restored from ``state`` (a checkpoint)
    if given, else at iteration 0; iteration time, sender steps drawn and time per step."""
    from trainables.pretrain import pretrained_sender
    from trainables.trial import Trial

    trial = Trial(cfg, sender_init=pretrained_sender(cfg, dataset=ds), dataset=ds,
                  backbone=copy.deepcopy(backbone))
    if state is not None:
        trial.load_bytes(state)
    it0, start = trial.iteration, snapshot(trial)
    trial.train_step()  # warm-up
    restore(trial, start)
    times, drawn, steps = [], [], []
    for _ in range(repeats):  # each from the same state: the trial's own next iteration
        restore(trial, start)
        with count_sender_calls(trial) as n:
            dt, out = timed(trial.train_step, trial.device)
        times.append(dt)
        drawn.append(n[0])
        steps.append(out["train_steps"])
    notes.append(
        "trained: the pretrained sender "
        + (f"and the checkpoint's pair at iteration {it0}" if state is not None
           else "and a fresh receiver at iteration 0")
        + "; each repeat replays the same next iteration from that state")
    return {
        "iteration": it0,
        "iter_time_s": statistics.median(times),
        "steps_drawn": statistics.median(drawn),
        "game_steps": statistics.median(steps),
        "s_per_step_drawn": statistics.median(t / d for t, d in zip(times, drawn)),
    }


def compare_straightforward(trial, images, states: list[tuple], outs: list[dict]) -> dict[str, Any]:
    """From each state, our train_step and the straightforward one, timed back to back.

    ``outs``: our train_step's results when ``states`` were first timed; replaying them from
    the restored states must give the same losses (the snapshot holds everything).
    """
    dev = trial.device
    restore(trial, states[0])
    straightforward_step(trial, images)  # warm-up
    cuda_peak_mb(dev, reset=True)
    ours_t, ref_t, diffs, ref_peak = [], [], {"actor_loss": 0.0, "value_loss": 0.0}, 0.0
    per_step, replay = [], 0.0
    for s, first in zip(states, outs):
        restore(trial, s)
        with count_sender_calls(trial) as drawn:
            t_o, o = timed(trial.train_step, dev)
        restore(trial, s)
        cuda_peak_mb(dev, reset=True)
        t_r, r = timed(lambda: straightforward_step(trial, images), dev)
        ref_peak = max(ref_peak, cuda_peak_mb(dev) or 0.0)
        ours_t.append(t_o)
        ref_t.append(t_r)
        replay = max(replay, *(abs(o[k] - first[k]) for k in diffs))
        per_step.append((t_r / trial.cfg.steps) / (t_o / drawn[0]))
        for k in diffs:
            diffs[k] = max(diffs[k], abs(o[k] - r[k]))
    restore(trial, states[0])
    ref_flops = count_flops(lambda: straightforward_step(trial, images))
    return {
        "iter_time_s": statistics.median(ref_t),
        "ours_iter_time_s": statistics.median(ours_t),
        "ratio": statistics.median(r / o for r, o in zip(ref_t, ours_t)),
        "ratio_per_step_drawn": statistics.median(per_step),
        "loss_diff": diffs,
        "replay_max_abs_diff": replay,
        "flops_per_iter": ref_flops,
        "cuda_max_memory_mb": ref_peak if dev.type == "cuda" else None,
    }


def scaling(cfg, backbone, trial, batches, canvases, repeats: int) -> list[dict[str, Any]]:
    """Median iteration time for each (canvas, batch); canvas 128+ on CPU: one repeat."""
    rows, cuda = [], trial.device.type == "cuda"
    for c in canvases:
        base = replace(cfg, renderer=replace(cfg.renderer, canvas_size=c))
        validate(base)
        t = trial if c == cfg.renderer.canvas_size else _make_trial(base, backbone)
        reps = repeats if cuda else (1 if c >= 128 else max(1, repeats // 2))
        for i, b in enumerate(batches):
            t.cfg = replace(base, optim=replace(base.optim, batch_size=b))
            if cuda or i == 0:
                t.train_step()  # warm-up
            _, times, _, drawn = _time_steps(t, reps)
            sec, steps = statistics.median(times), statistics.median(drawn)
            rows.append(
                {
                    "canvas": c,
                    "batch": b,
                    "iter_time_s": sec,
                    "steps_drawn": steps,
                    "ms_per_game_step": 1e3 * sec / (b * steps),
                    "repeats": reps,
                }
            )
        t.cfg = cfg
        del t
    return rows


def bench(cfg, preset: str, repeats: int, batches, canvases, log=None,
          state: bytes | None = None) -> dict[str, Any]:
    """Every measurement of the module docstring, as one JSON-ready dict."""
    import torch

    from trainables.agents import to_tensor_images
    from trainables.trial import resolve_device

    log = log or (lambda msg: print(f"bench: {msg}", file=sys.stderr, flush=True))
    dev, notes = resolve_device(cfg.device), []
    res: dict[str, Any] = {
        "preset": preset,
        "device": dev.type,
        "device_name": device_name(dev),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "repeats": repeats,
        "config": cfg.to_flat(),
    }
    log(f"matmul peak on {res['device_name']}")
    res["peak_flops"], res["peak_flops_how"] = peak_matmul_flops(dev)
    backbone = _load_backbone(cfg, notes)
    res["backbone"] = backbone.name
    ds = load_dataset(cfg.data, size=cfg.renderer.canvas_size)
    trial = _make_trial(cfg, backbone, ds)
    cuda = dev.type == "cuda"
    log(f"ours: {1 + cuda} warm-up + {repeats} train_steps")
    for _ in range(1 + cuda):
        trial.train_step()
    cuda_peak_mb(dev, reset=True)
    states, times, outs, drawn = _time_steps(trial, repeats)
    end_state = snapshot(trial)
    res["iter_time_s"] = statistics.median(times)
    res["iters_per_s"] = 1 / res["iter_time_s"]
    res["steps_drawn"] = statistics.median(drawn)
    res["s_per_step_drawn"] = statistics.median(t / d for t, d in zip(times, drawn))
    log("a trained state: " + ("the checkpoint given" if state else "the pretrained sender"))
    res["trained"] = trained_timing(cfg, backbone, ds, repeats, state, notes)
    gen = torch.Generator().manual_seed(cfg.seed + 12345)
    batch = trial.make_batch("seen", *trial.sample_games("seen", cfg.optim.batch_size, gen))
    t_eval = median_time(lambda: trial.play(batch), dev, repeats)
    res["eval_games_per_s"] = cfg.optim.batch_size / t_eval
    res["cuda_max_memory_mb"] = cuda_peak_mb(dev)
    res["peak_rss_mb_ours"] = rss_mb()
    log("split of an iteration")
    res["split"] = measure_split(trial, min(repeats, 3))
    log("FLOPs")
    fl = []
    for s in states[: min(repeats, 3)]:
        restore(trial, s)
        fl.append(count_flops(trial.train_step))
    res["flops_per_iter"] = statistics.median(fl)
    res["achieved_flops"] = statistics.median(f / t for f, t in zip(fl, times))
    res["achieved_pct_of_peak"] = 100 * res["achieved_flops"] / res["peak_flops"]
    log(f"straightforward implementation: 1 warm-up + {repeats} pairs")
    sf = compare_straightforward(trial, to_tensor_images(ds.seen.images, dev), states, outs)
    res["straightforward"] = sf
    res["ratio_vs_straightforward"] = sf["ratio"]
    res["loss_max_abs_diff"] = max(sf["loss_diff"].values())
    res["peak_rss_mb_straightforward"] = rss_mb()
    log("renderer alone")
    restore(trial, end_state)
    rd = bench_renderer(trial, max(3, repeats))
    res["renderer"], res["renderer_ratio"] = rd, rd["ratio"]
    if batches and canvases:
        log(f"scaling: batch {batches} x canvas {canvases}")
        res["scaling"] = scaling(cfg, backbone, trial, batches, canvases, repeats)
    res["peak_rss_mb"] = rss_mb()
    notes += [
        "ratio_vs_straightforward = straightforward / ours iteration time, median of pairs "
        "timed back to back from identical states (same weights, batch, noise)",
        "straightforward: f_R re-run every step on the M context images, C_t and C_{t+1} for "
        "the receiver and again (plus the sender image) for the value net; all-pairs renderer "
        "of our intensity formula; all T steps drawn (ours stops once every game ended, on CPU)",
        "loss_max_abs_diff: actor and value losses of the two implementations on the same "
        "iterations; the loss maths (trainables.surrogate, .reinforce) is shared, the rollouts are not",
        "renderer_ratio: render.allpairs_stroke_maps (our intensity formula, every pixel against "
        "every curve sample) / our separable Renderer, forward + backward (ratio_forward: "
        "forward only)",
        "flops: FlopCounterMode (matmul/conv only, elementwise ops not counted); achieved = "
        "median over iterations of flops / time of that same iteration",
        "split: forward by timers, backward attributed by autograd markers (approximate); "
        "'other' = the rest (losses, Python, checks)",
    ]
    if not cuda:
        notes.append("CPU: float32; bf16 autocast and channels_last apply on CUDA only")
    res["notes"] = notes
    return res

"""``sketchsweep bench``: how fast one training iteration is, where its time goes, and how it
compares with a straightforward implementation of the same iteration, in one process.

Measured (medians of repeats after warm-up): our ``Trial.train_step`` and greedy evaluation
games; the split of an iteration into data, sender, renderer, f_R on canvases, receiver/value
heads and optimiser steps (forward by timers, backward by autograd markers); the same
iteration written the way the reference code does it (``sketchsweep/baseline.py``: f_R re-run
every step on the context images and both canvases, once for the receiver and again for the
value net; an all-pairs renderer), from the same weights, batch and noise, with its losses checked against ours; the
renderer alone; FLOPs (FlopCounterMode), achieved FLOP/s and the matmul peak; scaling with
batch and canvas size; peak memory.

torch is imported inside the functions: ``sketchsweep --help`` registers this parser and must
stay fast.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import functools
import io
import json
import platform
import resource
import statistics
import sys
import time
from collections import defaultdict
from dataclasses import replace
from typing import Any

from sketchsweep.baseline import allpairs_stroke_maps, straightforward_step

COMPONENTS = ("data", "sender", "renderer", "backbone", "heads", "optimiser", "other")
"""Parts of the iteration split; 'backbone' = f_R on canvases, 'heads' = receiver and value."""
SCALE_BATCHES = "16,32,64"
SCALE_CANVASES = "64,128"
_MISSING = object()


# ----------------------------------------------------------------------------- timing helpers


def _sync(device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _timed(fn, device) -> tuple[float, Any]:
    """(seconds, result) of fn(), synchronised on CUDA."""
    _sync(device)
    t0 = time.perf_counter()
    out = fn()
    _sync(device)
    return time.perf_counter() - t0, out


def _median_time(fn, device, repeats: int, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    return statistics.median(_timed(fn, device)[0] for _ in range(repeats))


def peak_matmul_flops(device, repeats: int = 5) -> tuple[float, str]:
    """Measured matmul FLOP/s: fp32 on CPU, bf16 on CUDA; (flops, description)."""
    import torch

    n, dtype = (8192, torch.bfloat16) if device.type == "cuda" else (1024, torch.float32)
    g = torch.Generator(device).manual_seed(0)
    a = torch.randn(n, n, device=device, dtype=dtype, generator=g)
    b = torch.randn(n, n, device=device, dtype=dtype, generator=g)
    t = _median_time(lambda: a @ b, device, repeats, warmup=2)
    return 2 * n**3 / t, f"{n}x{n} {str(dtype).removeprefix('torch.')} matmul"


# ----------------------------------------------------------------------------- building trials


def _sender_bytes(cfg) -> bytes:
    """State of a freshly initialised sender: Trial skips pretraining with it."""
    import torch

    from trainables.agents import make_sender

    torch.manual_seed(cfg.seed)
    buf = io.BytesIO()
    torch.save(make_sender(cfg).state_dict(), buf)
    return buf.getvalue()


def _load_backbone(cfg, notes: list[str]):
    """The configured backbone, or the same architecture with random weights (said in notes)."""
    from trainables.backbones import BackboneError, load_backbone, random_backbone

    try:
        a = cfg.agent
        return load_backbone(a.backbone, a.backbone_weights, a.feature_dropout, a.backbone_input)
    except BackboneError as e:
        notes.append(
            f"random backbone weights: {cfg.agent.backbone} weights not found "
            f"({' '.join(str(e).split())[:120]}...); timings only, losses are still compared"
        )
        a = cfg.agent
        return random_backbone(a.backbone, a.feature_dropout, a.backbone_input)


def _make_trial(cfg, backbone, dataset=None):
    """A Trial with a fresh sender and a copy of ``backbone`` (build_agents loads it)."""
    import trainables.backbones as backbones
    from trainables.data import load_dataset
    from trainables.trainable import Trial

    ds = dataset or load_dataset(cfg.data, size=cfg.agent.canvas_size)
    saved = backbones.load_backbone
    backbones.load_backbone = lambda *args, **kwargs: copy.deepcopy(backbone)
    try:
        return Trial(cfg, sender_init=_sender_bytes(cfg), dataset=ds)
    finally:
        backbones.load_backbone = saved


_PARTS = ("sender", "receiver", "value")
_OPTS = ("opt_sender", "opt_receiver", "opt_value")


def _snapshot(trial) -> tuple:
    """Weights, optimiser states, random streams and iteration, in memory on any device.

    Not Trial.state_bytes/load_bytes: those round-trip generator states through
    map_location, and a generator state must stay a CPU tensor.
    """
    import torch

    a = trial.agents
    return (
        {k: copy.deepcopy(getattr(a, k).state_dict()) for k in _PARTS},
        {k: copy.deepcopy(getattr(trial, k).state_dict()) for k in _OPTS},
        trial.data_gen.get_state(),
        trial.play_gen.get_state(),
        trial.iteration,
        torch.get_rng_state(),  # dropout's masks
    )


def _restore(trial, snap: tuple) -> None:
    import torch

    mods, opts, data_state, play_state, iteration, rng = snap
    torch.set_rng_state(rng)
    for k in _PARTS:
        getattr(trial.agents, k).load_state_dict(mods[k])
    for k in _OPTS:  # a copy: Adam updates its loaded state tensors in place
        getattr(trial, k).load_state_dict(copy.deepcopy(opts[k]))
    trial.data_gen.set_state(data_state)
    trial.play_gen.set_state(play_state)
    trial.iteration = iteration


@contextlib.contextmanager
def _count_sender_calls(trial):
    """Counts sender forwards (= steps drawn) while inside; yields a one-item list."""
    n = [0]
    h = trial.agents.sender.register_forward_hook(lambda *_: n.__setitem__(0, n[0] + 1))
    try:
        yield n
    finally:
        h.remove()


# ----------------------------------------------------------------------------- split


@functools.cache
def _mark_function():
    import torch

    class Mark(torch.autograd.Function):
        """Identity whose backward records when the gradient reached this point."""

        @staticmethod
        def forward(ctx, x, split, name):
            ctx.split, ctx.name = split, name
            return x.view_as(x)

        @staticmethod
        def backward(ctx, grad):
            ctx.split.events.append((ctx.split.now(), ctx.name))
            return grad, None, None

    return Mark


class _Split:
    """Forward timers around the components, autograd markers on their outputs for backward.

    Backward: autograd runs nodes roughly in reverse creation order, so the time from the
    gradient reaching a component's output to the next marker is that component's backward.
    Approximate by nature; 'other' is the iteration minus everything attributed.
    """

    def __init__(self, device):
        self.device = device
        self.secs: dict[str, float] = defaultdict(float)
        self.events: list[tuple[float, str]] = []
        self.backward_end: float | None = None

    def now(self) -> float:
        _sync(self.device)
        return time.perf_counter()

    def mark(self, name: str, out):
        if getattr(out, "requires_grad", False):
            return _mark_function().apply(out, self, name)
        return out

    def wrap(self, name: str, fn, mark: bool = True, end_backward: bool = False):
        def timed(*args, **kwargs):
            if end_backward and self.backward_end is None:
                self.backward_end = self.now()
            t0 = self.now()
            out = fn(*args, **kwargs)
            self.secs[name] += self.now() - t0
            return self.mark(name, out) if mark else out

        return timed

    def hook(self, name: str, module) -> list:
        start: list[float] = []

        def pre(_mod, _args):
            start.append(self.now())

        def post(_mod, _args, out):
            self.secs[name] += self.now() - start.pop()
            return self.mark(name, out)

        return [module.register_forward_pre_hook(pre), module.register_forward_hook(post)]

    def close_backward(self) -> None:
        ev = self.events + [(self.backward_end or self.now(), "")]
        for (t, name), (t_next, _) in zip(ev, ev[1:]):
            self.secs[name] += t_next - t
        self.events, self.backward_end = [], None


def measure_split(trial, iterations: int) -> dict[str, dict[str, float]]:
    """Seconds per iteration and % of it for each of COMPONENTS, over ``iterations``."""
    a, sp = trial.agents, _Split(trial.device)
    patched = [
        (a, "renderer"),
        (a, "embed"),
        (a.receiver, "logits"),
        (a.receiver, "context_keys"),
        (trial, "_batch"),
        (trial, "_check_grads"),
    ]
    opts = (trial.opt_sender, trial.opt_receiver, trial.opt_value)
    patched += [(opt, "step") for opt in opts]
    saved = [(obj, name, vars(obj).get(name, _MISSING)) for obj, name in patched]
    a.renderer = sp.wrap("renderer", a.renderer)
    a.embed = sp.wrap("backbone", a.embed)
    a.receiver.logits = sp.wrap("heads", a.receiver.logits)
    a.receiver.context_keys = sp.wrap("heads", a.receiver.context_keys)
    trial._batch = sp.wrap("data", trial._batch, mark=False)
    trial._check_grads = sp.wrap("other", trial._check_grads, mark=False, end_backward=True)
    for opt in opts:
        opt.step = sp.wrap("optimiser", opt.step, mark=False, end_backward=True)
    hooks = sp.hook("sender", a.sender) + sp.hook("heads", a.value)
    total = 0.0
    try:
        for _ in range(iterations):
            dt, _ = _timed(trial.train_step, trial.device)
            sp.close_backward()
            total += dt
    finally:
        for h in hooks:
            h.remove()
        for obj, name, value in saved:
            if value is _MISSING:
                delattr(obj, name)  # the instance attribute shadowed a method
            else:
                setattr(obj, name, value)
    secs = {k: sp.secs.get(k, 0.0) for k in COMPONENTS if k != "other"}
    secs["other"] = max(0.0, total - sum(secs.values()))
    return {k: {"s": v / iterations, "pct": 100 * v / total} for k, v in secs.items()}


# ----------------------------------------------------------------------------- the renderer


def bench_renderer(trial, repeats: int) -> dict[str, float]:
    """Our Renderer vs all-pairs composites of the same strokes, forward + backward."""
    import torch

    from trainables.render import composite, naive_stroke_maps

    r, dev, cfg = trial.agents.renderer, trial.device, trial.cfg
    g = torch.Generator(dev).manual_seed(0)
    strokes = torch.rand(
        cfg.optim.batch_size, cfg.game.strokes_per_step, 6, generator=g, device=dev
    )
    canvas = torch.zeros(strokes.shape[0], 1, r.size, r.size, device=dev)

    def run(draw):
        x = strokes.clone().requires_grad_(True)
        out = draw(canvas, x)
        out.sum().backward()
        return out.detach()

    ours = lambda c, x: r(c, x)  # noqa: E731
    allpairs = lambda c, x: composite(c, x, r.size, r.sigma, r.samples, allpairs_stroke_maps)  # noqa: E731
    segments = lambda c, x: composite(c, x, r.size, r.sigma, r.samples, naive_stroke_maps)  # noqa: E731
    t = {
        k: _median_time(lambda f=f: run(f), dev, repeats)
        for k, f in (("ours", ours), ("allpairs", allpairs), ("segments", segments))
    }
    out = {k: run(f) for k, f in (("ours", ours), ("allpairs", allpairs), ("segments", segments))}

    def fwd(draw):
        with torch.no_grad():
            return draw(canvas, strokes)

    t_fwd = {
        k: _median_time(lambda f=f: fwd(f), dev, repeats)
        for k, f in (("ours", ours), ("segments", segments))
    }
    return {
        "ours_s": t["ours"],
        "allpairs_s": t["allpairs"],
        "segments_s": t["segments"],
        # the straightforward renderer: all-pairs pixel-to-segment distances
        "ratio": t["segments"] / t["ours"],
        "ratio_forward": t_fwd["segments"] / t_fwd["ours"],
        "ratio_allpairs_samples": t["allpairs"] / t["ours"],
        "max_abs_diff_allpairs": (out["ours"] - out["allpairs"]).abs().max().item(),
        "max_abs_diff_segments": (out["ours"] - out["segments"]).abs().max().item(),
    }


# ----------------------------------------------------------------------------- the whole bench


def _flops(fn) -> int:
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


def _rss_mb() -> float:
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
    return rss / 1e6 if sys.platform == "darwin" else rss / 1024


def _device_name(device) -> str:
    import os

    import torch

    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    name = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    return f"{name} ({os.cpu_count()} cores, {torch.get_num_threads()} torch threads)"


def _cuda_peak_mb(device, reset: bool = False) -> float | None:
    import torch

    if device.type != "cuda":
        return None
    peak = torch.cuda.max_memory_allocated(device) / 2**20
    if reset:
        torch.cuda.reset_peak_memory_stats(device)
    return peak


def _time_steps(trial, repeats: int) -> tuple[list[tuple], list[float], list[dict], list[int]]:
    """Time ``repeats`` train_steps: (state before each, seconds, outputs, steps drawn)."""
    states, times, outs, drawn = [], [], [], []
    for _ in range(repeats):
        states.append(_snapshot(trial))
        with _count_sender_calls(trial) as n:
            dt, out = _timed(trial.train_step, trial.device)
        times.append(dt)
        outs.append(out)
        drawn.append(n[0])
    return states, times, outs, drawn


def compare_straightforward(trial, images, states: list[tuple], outs: list[dict]) -> dict[str, Any]:
    """From each state, our train_step and the straightforward one, timed back to back.

    ``outs``: our train_step's results when ``states`` were first timed; replaying them from
    the restored states must give the same losses (the snapshot holds everything).
    """
    dev = trial.device
    _restore(trial, states[0])
    straightforward_step(trial, images)  # warm-up
    _cuda_peak_mb(dev, reset=True)
    ours_t, ref_t, diffs, ref_peak = [], [], {"actor_loss": 0.0, "value_loss": 0.0}, 0.0
    per_step, replay = [], 0.0
    for s, first in zip(states, outs):
        _restore(trial, s)
        with _count_sender_calls(trial) as drawn:
            t_o, o = _timed(trial.train_step, dev)
        _restore(trial, s)
        _cuda_peak_mb(dev, reset=True)
        t_r, r = _timed(lambda: straightforward_step(trial, images), dev)
        ref_peak = max(ref_peak, _cuda_peak_mb(dev) or 0.0)
        ours_t.append(t_o)
        ref_t.append(t_r)
        replay = max(replay, *(abs(o[k] - first[k]) for k in diffs))
        per_step.append((t_r / trial.cfg.steps) / (t_o / drawn[0]))
        for k in diffs:
            diffs[k] = max(diffs[k], abs(o[k] - r[k]))
    _restore(trial, states[0])
    ref_flops = _flops(lambda: straightforward_step(trial, images))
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
    from trainables.config import validate

    rows, cuda = [], trial.device.type == "cuda"
    for c in canvases:
        base = replace(cfg, agent=replace(cfg.agent, canvas_size=c))
        validate(base)
        t = trial if c == cfg.agent.canvas_size else _make_trial(base, backbone)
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


def bench(cfg, preset: str, repeats: int, batches, canvases, log=None) -> dict[str, Any]:
    """Every measurement of the module docstring, as one JSON-ready dict."""
    import torch

    from trainables.agents import to_tensor_images
    from trainables.data import load_dataset
    from trainables.trainable import resolve_device

    log = log or (lambda msg: print(f"bench: {msg}", file=sys.stderr, flush=True))
    dev, notes = resolve_device(cfg.device), []
    res: dict[str, Any] = {
        "preset": preset,
        "device": dev.type,
        "device_name": _device_name(dev),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "repeats": repeats,
        "config": cfg.to_flat(),
    }
    log(f"matmul peak on {res['device_name']}")
    res["peak_flops"], res["peak_flops_how"] = peak_matmul_flops(dev)
    backbone = _load_backbone(cfg, notes)
    res["backbone"] = backbone.name
    ds = load_dataset(cfg.data, size=cfg.agent.canvas_size)
    trial = _make_trial(cfg, backbone, ds)
    cuda = dev.type == "cuda"
    log(f"ours: {1 + cuda} warm-up + {repeats} train_steps")
    for _ in range(1 + cuda):
        trial.train_step()
    _cuda_peak_mb(dev, reset=True)
    states, times, outs, drawn = _time_steps(trial, repeats)
    end_state = _snapshot(trial)
    res["iter_time_s"] = statistics.median(times)
    res["iters_per_s"] = 1 / res["iter_time_s"]
    res["steps_drawn"] = statistics.median(drawn)
    gen = torch.Generator().manual_seed(cfg.seed + 12345)
    batch = trial._batch("seen", cfg.optim.batch_size, gen)
    t_eval = _median_time(lambda: trial.play(batch), dev, repeats)
    res["eval_games_per_s"] = cfg.optim.batch_size / t_eval
    res["cuda_max_memory_mb"] = _cuda_peak_mb(dev)
    res["peak_rss_mb_ours"] = _rss_mb()
    log("split of an iteration")
    res["split"] = measure_split(trial, min(repeats, 3))
    log("FLOPs")
    fl = []
    for s in states[: min(repeats, 3)]:
        _restore(trial, s)
        fl.append(_flops(trial.train_step))
    res["flops_per_iter"] = statistics.median(fl)
    res["achieved_flops"] = statistics.median(f / t for f, t in zip(fl, times))
    res["achieved_pct_of_peak"] = 100 * res["achieved_flops"] / res["peak_flops"]
    log(f"straightforward implementation: 1 warm-up + {repeats} pairs")
    sf = compare_straightforward(trial, to_tensor_images(ds.seen.images, dev), states, outs)
    res["straightforward"] = sf
    res["ratio_vs_straightforward"] = sf["ratio"]
    res["loss_max_abs_diff"] = max(sf["loss_diff"].values())
    res["peak_rss_mb_straightforward"] = _rss_mb()
    log("renderer alone")
    _restore(trial, end_state)
    rd = bench_renderer(trial, max(3, repeats))
    res["renderer"], res["renderer_ratio"] = rd, rd["ratio"]
    if batches and canvases:
        log(f"scaling: batch {batches} x canvas {canvases}")
        res["scaling"] = scaling(cfg, backbone, trial, batches, canvases, repeats)
    res["peak_rss_mb"] = _rss_mb()
    notes += [
        "ratio_vs_straightforward = straightforward / ours iteration time, median of pairs "
        "timed back to back from identical states (same weights, batch, noise)",
        "straightforward: f_R re-run every step on the M context images, C_t and C_{t+1} for "
        "the receiver and again (plus the sender image) for the value net; all-pairs renderer "
        "of our intensity formula; all T steps drawn (ours stops once every game ended, on CPU)",
        "loss_max_abs_diff: actor and value losses of the two implementations on the same "
        "iterations; the loss maths (trainables.surrogate) is shared, the rollouts are not",
        "renderer_ratio: render.naive_stroke_maps (all-pairs pixel-to-segment distances) / our "
        "separable Renderer, forward + backward (ratio_forward: forward only); "
        "ratio_allpairs_samples: all-pairs pixel x sample Gaussians (our formula); (distance to "
        "nearest segment, a slightly different image) / ours",
        "flops: FlopCounterMode (matmul/conv only, elementwise ops not counted); achieved = "
        "median over iterations of flops / time of that same iteration",
        "split: forward by timers, backward attributed by autograd markers (approximate); "
        "'other' = the rest (losses, Python, checks)",
    ]
    if not cuda:
        notes.append("CPU: float32; bf16 autocast and channels_last apply on CUDA only")
    res["notes"] = notes
    return res


# ----------------------------------------------------------------------------- report and CLI


def format_report(r: dict[str, Any]) -> str:
    sf, rd = r["straightforward"], r["renderer"]
    c = r["config"]
    lines = [
        f"sketchsweep bench: preset {r['preset']} on {r['device']} ({r['device_name']}), "
        f"torch {r['torch']}, {r['repeats']} repeats",
        f"config: canvas {c['canvas_size']}, batch {c['batch_size']}, backbone {r['backbone']}, "
        f"sender_width {c['sender_width']}, curve_samples {c['curve_samples']}, "
        f"setting {c['setting']}",
        "",
        f"ours: {r['iters_per_s']:.3f} it/s ({r['iter_time_s'] * 1e3:.0f} ms/iteration, "
        f"median {r['steps_drawn']:g} sender steps drawn); evaluation "
        f"{r['eval_games_per_s']:.1f} games/s",
        "split of one iteration:",
    ]
    lines += [f"  {k:<10} {v['s'] * 1e3:9.1f} ms  {v['pct']:5.1f} %" for k, v in r["split"].items()]
    lines += [
        "",
        f"straightforward (reference-style) iteration: {sf['iter_time_s'] * 1e3:.0f} ms "
        f"vs ours {sf['ours_iter_time_s'] * 1e3:.0f} ms on the same iterations",
        f"  speed ratio ours / straightforward: {r['ratio_vs_straightforward']:.2f}x "
        f"({sf['ratio_per_step_drawn']:.2f}x per sender step drawn: the straightforward one "
        "draws all T steps)",
        f"  loss max |diff|: actor {sf['loss_diff']['actor_loss']:.2e}, "
        f"value {sf['loss_diff']['value_loss']:.2e}",
        f"renderer alone (fwd+bwd): ours {rd['ours_s'] * 1e3:.2f} ms, all-pairs pixel-to-segment "
        f"{rd['segments_s'] * 1e3:.2f} ms -> {rd['ratio']:.1f}x (forward only "
        f"{rd['ratio_forward']:.1f}x; max |diff| {rd['max_abs_diff_segments']:.2f}: distance to "
        f"the polyline vs our sum of Gaussians); all-pairs pixel x sample (our formula) "
        f"{rd['allpairs_s'] * 1e3:.2f} ms -> {rd['ratio_allpairs_samples']:.1f}x (max |diff| "
        f"{rd['max_abs_diff_allpairs']:.1e})",
        "",
        f"FLOPs per iteration: ours {r['flops_per_iter'] / 1e9:.1f} GFLOP, straightforward "
        f"{sf['flops_per_iter'] / 1e9:.1f} GFLOP",
        f"achieved {r['achieved_flops'] / 1e9:.2f} GFLOP/s = {r['achieved_pct_of_peak']:.1f} % "
        f"of the measured peak {r['peak_flops'] / 1e12:.3f} TFLOP/s ({r['peak_flops_how']})",
    ]
    if r.get("scaling"):
        lines += [
            "",
            "scaling (median iteration time):",
            "  canvas  batch  ms/iteration  steps drawn  ms per game-step  repeats",
        ]
        lines += [
            f"  {s['canvas']:>6}  {s['batch']:>5}  {s['iter_time_s'] * 1e3:12.0f}  "
            f"{s['steps_drawn']:>11g}  {s['ms_per_game_step']:16.2f}  {s['repeats']:>7}"
            for s in r["scaling"]
        ]
    lines += [
        "",
        f"peak RSS {r['peak_rss_mb']:.0f} MB (after ours alone {r['peak_rss_mb_ours']:.0f} MB, "
        f"after the straightforward part {r['peak_rss_mb_straightforward']:.0f} MB)",
    ]
    if r["cuda_max_memory_mb"] is not None:
        lines.append(
            f"CUDA max allocated: ours {r['cuda_max_memory_mb']:.0f} MB, "
            f"straightforward {sf['cuda_max_memory_mb']:.0f} MB"
        )
    lines += ["", "notes:"] + [f"  - {n}" for n in r["notes"]]
    return "\n".join(lines)


def _ints(text: str, flag: str) -> list[int]:
    from trainables.errors import UserError

    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UserError(f"{flag} {text!r}: use comma-separated integers, e.g. 16,32") from None


def add_parser(subparsers) -> None:
    q = subparsers.add_parser(
        "bench", help="time a training iteration, its split, and a straightforward version"
    )
    q.add_argument(
        "--device",
        choices=("auto", "cpu", "cuda"),
        default="auto",
        help="device (default: cuda if present)",
    )
    q.add_argument("--preset", default="quick", help="config preset (default quick)")
    q.add_argument("--json", action="store_true", help="print one JSON object")
    q.add_argument("--repeats", type=int, help="timed repeats (default 3 on CPU, 10 on CUDA)")
    q.add_argument("--threads", type=int, help="torch CPU threads (default 1)")
    q.add_argument("--set", action="append", metavar="KEY=VALUE", help="any config field")
    q.add_argument(
        "--scale-batches",
        default=SCALE_BATCHES,
        help=f"batch sizes of the scaling table (default {SCALE_BATCHES}; '' = none)",
    )
    q.add_argument(
        "--scale-canvases",
        default=SCALE_CANVASES,
        help=f"canvas sizes of the scaling table (default {SCALE_CANVASES})",
    )
    q.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from sketchsweep.cli import parse_sets
    from trainables.config import make_config
    from trainables.errors import UserError

    sets = parse_sets(args.set)
    if args.threads is not None and "threads" in sets:
        raise UserError("--set threads=... and --threads both given: use one")
    sets.setdefault("threads", args.threads or 1)
    if args.device == "cuda" and not torch.cuda.is_available():
        raise UserError("--device cuda: no CUDA device is visible here; use --device cpu")
    sets.setdefault(
        "device",
        "cuda"
        if args.device == "auto" and torch.cuda.is_available()
        else ("cpu" if args.device == "auto" else args.device),
    )
    cfg = make_config(args.preset, **sets)
    repeats = args.repeats or (10 if cfg.device == "cuda" else 3)
    if repeats < 1:
        raise UserError(f"--repeats {repeats}: use at least 1")
    batches = _ints(args.scale_batches, "--scale-batches")
    canvases = _ints(args.scale_canvases, "--scale-canvases")
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        result = bench(cfg, args.preset, repeats, batches, canvases)
    finally:
        torch.set_num_threads(threads)  # main() runs in-process (tests)
    print(json.dumps(result) if args.json else format_report(result), flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``sketchsweep bench`` in-process (tests): returns the exit code."""
    from trainables.errors import UserError

    parser = argparse.ArgumentParser(prog="sketchsweep")
    add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["bench", *(sys.argv[1:] if argv is None else argv)])
    try:
        return run(args)
    except UserError as e:
        print(f"error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2

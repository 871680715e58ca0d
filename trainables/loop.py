"""Run one trial to its last iteration: Algorithm 1's outer loop of SPEC section 3.

``run_trial`` drives a ``Trial`` (trial.py): it trains, validates, plays the fixed test
games, and hands metrics, evaluations, canvases, recorded games and checkpoints to its list of
sinks (``trainables.results.sink``: storage, Tune's reports, loggers, ...); it resumes
bit-for-bit from a checkpoint's bytes. Nothing here knows of files or Ray.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from trainables.config import TrialConfig
from trainables.data import test_games
from trainables.record import record_games
from trainables.results.columns import METRIC_COLUMNS, SPLITS
from trainables.results.sink import Sink, Sinks
from trainables.trial import Trial, resolve_device


def _ident(cfg: TrialConfig) -> dict[str, Any]:
    return {
        "trial": cfg.name,
        "setting": cfg.game.setting,
        "seed": cfg.seed,
        "gamma": cfg.game.gamma,
        **cfg.point,  # a searched trial's sampled values: columns of its rows
    }


def run_trial(
    cfg: TrialConfig,
    sinks: Sequence[Sink],
    state: bytes | None = None,
    sender_init: bytes | None = None,
    dataset=None,
) -> dict[str, float]:
    """Train to ``cfg.optim.iterations``, resuming from ``state``, handing every event to each
    of ``sinks`` in order (closed at the end); returns the last metrics."""

    if cfg.threads and resolve_device(cfg.device).type == "cpu":
        torch.set_num_threads(cfg.threads)
    trial = Trial(cfg, sender_init=sender_init, dataset=dataset)
    if state is not None:
        trial.load_bytes(state)
    sink = Sinks(sinks)
    sink.start(trial.iteration, cfg.to_flat())
    ident = _ident(cfg)
    last: dict[str, float] = {}
    buffer: list[dict] = []
    try:
        m = cfg.game.num_choices
        games = {s: test_games(trial.ds, s, num_choices=m) for s in SPLITS}
        if trial.iteration == 0:
            sink.progress(0, "testing")
            evaluate(trial, games, sink, ident)
            if cfg.keep_eval_checkpoints:  # the pair before any game: the pretrained sender
                sink.checkpoint(trial.state_bytes(), 0, {"iteration": 0})
        while trial.iteration < cfg.optim.iterations:
            row = dict.fromkeys(METRIC_COLUMNS, math.nan)
            row.update(trial.train_step())
            i = trial.iteration
            validated = i % cfg.val_every == 0 or i == cfg.optim.iterations
            if validated:
                row.update(trial.validate())
            buffer.append({**ident, "iteration": i, **row})
            last.update({k: v for k, v in row.items() if not math.isnan(v)})
            tested = cfg.evaluates_at(i)
            if tested:
                sink.progress(i, "testing")
                last.update(evaluate(trial, games, sink, ident))
            # A kept evaluation point's checkpoint comes with its metrics flushed, as every
            # checkpoint does: a resume from it must find the rows before it written.
            if i % cfg.flush_every == 0 or i == cfg.optim.iterations or (
                tested and cfg.keep_eval_checkpoints
            ):
                sink.metrics(buffer)
                buffer = []
                sink.checkpoint(trial.state_bytes(), i, {"iteration": i, **last})
            if validated and sink.validation is not None:
                sink.metrics(buffer)
                buffer = []
                sink.validation(i, {**ident, "iteration": i, **row})
            sink.progress(i, "training")
    finally:
        try:
            if buffer:  # keep the rows up to a failure
                sink.metrics(buffer)
        finally:
            sink.close()
    return {"iteration": trial.iteration, **last}


def evaluate(
    trial: Trial, games, sink: Sink, ident: dict, images: bool | None = None
) -> dict[str, float]:
    """Play the fixed test games ``games`` (split -> games) greedy and hand the sink their
    evals, the seen games' canvases and the recorded games (their images where ``images``,
    default at iteration 0 only); returns ``test_<split>_acc`` of each split."""
    rows, arrays = trial.test(games)
    i = trial.iteration
    sink.evals([{**ident, "iteration": i, **r} for r in rows])
    meta = {
        "dataset": trial.cfg.data.dataset,
        **ident,
        "iteration": i,
        "canvas_size": trial.cfg.renderer.canvas_size,
        "backbone": trial.cfg.receiver.backbone,
    }
    if arrays:  # the seen games' canvases (an evaluation on other classes has none)
        sink.canvases(i, {**arrays, "meta": np.asarray(json.dumps(meta))})
    sink.games(i, record_games(trial, games, {**ident, "iteration": i}, images))
    return {f"test_{r['split']}_acc": r["acc"] for r in rows}

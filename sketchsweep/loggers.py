"""Opt-in loggers of a sweep (grid.yaml ``loggers: [tensorboard]``), beside the Parquet results.

A trial's Sink is wrapped (``LoggedSink``) so that every metrics row, test result and recorded
game the trial hands to storage also goes to each logger, in the trial's worker. TensorBoard
writes, under ``<experiment>/<trial>/tensorboard/``, one scalar per metrics column and
iteration, the test accuracies at evaluation points, and a few games as image strips (the
canvas after each step). A resumed trial drops its events after its checkpoint (purge_step),
as storage drops its rows.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

import cv2
import numpy as np

from trainables.columns import METRIC_COLUMNS
from trainables.errors import UserError

LOGGERS = ("tensorboard",)
STRIPS = 3
"""Games of the seen split drawn as image strips at each evaluation point."""


def check_loggers(loggers: tuple[str, ...], storage: str) -> None:
    """A UserError naming the fix unless every logger can run with ``storage``."""
    if "tensorboard" in loggers:
        try:
            import tensorboardX  # noqa: F401
        except ImportError:
            raise UserError(
                "loggers: tensorboard needs tensorboardX: pip install tensorboardX"
            ) from None
        if "://" in storage:
            raise UserError(
                f"loggers: tensorboard writes local event files, not to {storage}: use a local "
                "or NFS storage, or remove tensorboard from loggers"
            )


def _decode(png: bytes) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)


def strip(row: dict[str, Any]) -> np.ndarray:
    """uint8 [H, steps * (W + 2) - 2]: a recorded game's canvases side by side, grey gaps."""
    canvases = [_decode(c) for c in row["canvases"]]
    h = canvases[0].shape[0]
    gap = np.full((h, 2), 128, np.uint8)
    parts = [p for c in canvases for p in (c, gap)][:-1]
    return np.concatenate(parts, axis=1)


class TensorBoard:
    """Event files of one trial (tensorboardX); steps are the trial's iterations."""

    def __init__(self, folder: str, start: int) -> None:
        from tensorboardX import SummaryWriter

        # purge_step: events at or after it, from a run that died after its checkpoint, go.
        # The file name holds the second it was made; a suffix in nanoseconds keeps a retry
        # within that second from overwriting the earlier file, and sorts after it.
        self.writer = SummaryWriter(
            folder, purge_step=start + 1 if start else None, filename_suffix=f".{time.time_ns()}"
        )

    def metrics(self, rows: list[dict[str, Any]]) -> None:
        for r in rows:
            for col in METRIC_COLUMNS:
                v = r.get(col)
                if isinstance(v, (int, float)) and math.isfinite(v):
                    self.writer.add_scalar(col, v, int(r["iteration"]))
        self.writer.flush()

    def evals(self, rows: list[dict[str, Any]]) -> None:
        for r in rows:
            for col in ("acc", "steps"):
                self.writer.add_scalar(f"test/{r['split']}_{col}", r[col], int(r["iteration"]))
        self.writer.flush()

    def games(self, iteration: int, rows: list[dict[str, Any]]) -> None:
        seen = [r for r in rows if r["split"] == "seen"][:STRIPS]
        for r in seen:
            tag = f"games/seen_{r['game']}_{r['class_name']}"
            self.writer.add_image(tag, strip(r), iteration, dataformats="HW")
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()


class LoggedSink:
    """``sink`` (the trial's storage), with what it is given also handed to ``loggers``."""

    def __init__(self, sink: Any, loggers: tuple[str, ...], trial_dir: str) -> None:
        self.sink, self.names, self.trial_dir = sink, loggers, trial_dir
        self.loggers: list[Any] = []

    def start(self, iteration: int, config: dict) -> None:
        self.sink.start(iteration, config)
        self.close()
        if "tensorboard" in self.names:
            folder = os.path.join(self.trial_dir, "tensorboard")
            self.loggers.append(TensorBoard(folder, iteration))

    def metrics(self, rows: list[dict]) -> None:
        self.sink.metrics(rows)
        for lg in self.loggers:
            lg.metrics(rows)

    def evals(self, rows: list[dict]) -> None:
        self.sink.evals(rows)
        for lg in self.loggers:
            lg.evals(rows)

    def canvases(self, iteration: int, arrays: dict) -> None:
        self.sink.canvases(iteration, arrays)

    def games(self, iteration: int, rows: list[dict]) -> None:
        self.sink.games(iteration, rows)
        for lg in self.loggers:
            lg.games(iteration, rows)

    def checkpoint(self, state: bytes, iteration: int, last: dict) -> None:
        self.sink.checkpoint(state, iteration, last)

    def close(self) -> None:
        for lg in self.loggers:
            lg.close()
        self.loggers = []

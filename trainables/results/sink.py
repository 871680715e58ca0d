"""What a trial hands its results to: a list of sinks, each independent of the others, as
EGG's trainer hands its events to a list of callbacks.

``trainables.loop.run_trial(cfg, sinks)`` hands every event to each sink of the list, in the
list's order (``Sinks``); a sink overrides the events it uses and does nothing on the others.
The caller composes the list: results storage (``storage.ParquetSink``), Tune's reports
(``sketchsweep.launch.TuneSink``), TensorBoard (``sketchsweep.loggers.TensorBoard``), the lines
of ``sketchsweep trial`` (``sketchsweep.heartbeat.PrintingSink``). Storage comes first where a
later sink reports what it stored (a Tune checkpoint names a stored state).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only: this module stays free of imports
    import numpy as np


class Sink:
    """One receiver of a trial's events; each does nothing here."""

    validation: Callable[[int, dict], None] | None = None
    """Set by a sink that ranks each validation (a search's, whose scheduler may stop the trial
    at any validation): the loop then hands the sinks the metrics rows up to each validation
    point, then calls ``validation(iteration, row)``, so that the trial may end there with every
    row stored."""

    def start(self, iteration: int, config: dict) -> None:
        """The trial starts at ``iteration`` (0, or the checkpoint it resumes from) with this
        flat config; whatever an earlier run handed over after ``iteration`` is void."""

    def progress(self, iteration: int, doing: str) -> None:
        """Where the trial is, for progress lines (nothing to store): ``doing`` is 'testing'
        before the fixed test games, 'training' after each training iteration."""

    def metrics(self, rows: list[dict]) -> None:
        """Metrics rows of consecutive iterations."""

    def evals(self, rows: list[dict]) -> None:
        """The fixed test games' results of an evaluation point, a row per split."""

    def canvases(self, iteration: int, arrays: dict[str, np.ndarray]) -> None:
        """The seen split's canvases at the evaluation point ``iteration``."""

    def games(self, iteration: int, rows: list[dict]) -> None:
        """The recorded games of the evaluation point ``iteration``."""

    def checkpoint(self, state: bytes, iteration: int, last: dict) -> None:
        """The trial's state after ``iteration`` and its latest metrics ``last``; every metrics
        row up to ``iteration`` was handed over before."""

    def close(self) -> None:
        """The trial has ended, finished or failed."""


class Sinks(Sink):
    """A list of sinks as one: each event handed to each sink in the list's order."""

    def __init__(self, sinks: Sequence[Sink]) -> None:
        self.sinks = tuple(sinks)
        self._ranks = [s.validation for s in self.sinks if s.validation is not None]
        if self._ranks:
            self.validation = self._validation

    def _validation(self, iteration: int, row: dict) -> None:
        for rank in self._ranks:
            rank(iteration, row)

    def start(self, iteration: int, config: dict) -> None:
        for s in self.sinks:
            s.start(iteration, config)

    def progress(self, iteration: int, doing: str) -> None:
        for s in self.sinks:
            s.progress(iteration, doing)

    def metrics(self, rows: list[dict]) -> None:
        for s in self.sinks:
            s.metrics(rows)

    def evals(self, rows: list[dict]) -> None:
        for s in self.sinks:
            s.evals(rows)

    def canvases(self, iteration: int, arrays: dict[str, np.ndarray]) -> None:
        for s in self.sinks:
            s.canvases(iteration, arrays)

    def games(self, iteration: int, rows: list[dict]) -> None:
        for s in self.sinks:
            s.games(iteration, rows)

    def checkpoint(self, state: bytes, iteration: int, last: dict) -> None:
        for s in self.sinks:
            s.checkpoint(state, iteration, last)

    def close(self) -> None:
        for s in self.sinks:
            s.close()

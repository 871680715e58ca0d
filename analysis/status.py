"""Where each trial of an experiment stands, from the experiment's own files: finished,
failed, stopped, not finished or never started, and the iteration it reached.

Nothing in a results folder says whether a process still writes to it, so no trial is called
running: one short of its iterations that Tune did not stop or fail is "not finished" (stopped,
or running if its launch still is), with the time it last wrote its rows.
"""

from __future__ import annotations

import math

import pandas as pd

from analysis import sweepstate
from analysis.load import Results

FINISHED, FAILED, STOPPED, NOT_FINISHED, NEVER, UNKNOWN = (
    "finished", "failed", "stopped", "not finished", "never started", "no config",
)  # fmt: skip
STATUSES = (FINISHED, FAILED, STOPPED, NOT_FINISHED, NEVER, UNKNOWN)
STATUS_COLUMNS = ["trial", "status", "iteration", "iterations", "written", "error"]
_STOPPED = ("TERMINATED", "PAUSED")
"""Tune's statuses of a trial its driver stopped itself (a Ctrl-C, the end of a launch)."""


def trial_status(results: Results) -> pd.DataFrame:
    """A row per trial the experiment knows of (its metrics, evaluations, configs, Tune's
    state, grid.json), in launch order where grid.json gives one: ``status`` (one of
    STATUSES), ``iteration`` reached (0 before any), ``iterations`` asked for (None if
    unknown), ``written`` (when its metrics last were, seconds since the epoch, NaN before
    any) and ``error`` (a failed trial's cause)."""
    path = results.path
    tune = sweepstate.tune_trials(path)
    planned, grid_its = sweepstate.grid_plan(path)
    written = sweepstate.last_written(path)
    reached = results.metrics.groupby("trial")["iteration"].max()
    started = set(reached.index) | set(results.evals["trial"]) | set(results.configs)
    names = list(dict.fromkeys([*planned, *sorted(started | set(tune))]))
    rows = []
    for name in names:
        t = tune.get(name)
        begun = name in started or (
            t is not None and (t.iteration is not None or t.status == "RUNNING")
        )
        its = results.configs.get(name, {}).get("iterations")
        its = its if its is not None else (t.iterations if t else None) or grid_its
        it = int(reached.get(name, 0))
        rows.append(
            {
                "trial": name,
                "status": _status(begun, it, its, t),
                "iteration": it,
                "iterations": its,
                "written": written.get(name, math.nan),
                "error": t.error if t else "",
            }
        )
    return pd.DataFrame(rows, columns=STATUS_COLUMNS)


def _status(started: bool, it: int, its: int | None, t: sweepstate.TuneTrial | None) -> str:
    if its is not None and it >= its:
        return FINISHED
    if t is not None and t.status == "ERROR":
        return FAILED
    if not started:
        return NEVER
    if its is None:
        return UNKNOWN
    if t is not None and t.status in _STOPPED:
        return STOPPED
    return NOT_FINISHED


def untrained(results: Results) -> list[str]:
    """Trials tested only at iteration 0, before any training: evaluations or sketches there
    and at no later point."""
    last = results.evals.groupby("trial")["iteration"].max().to_dict()
    for trial in results.sketch_trials():
        points = results.sketch_points(trial)
        if points:
            last[trial] = max(last.get(trial, 0), points[-1])
    return sorted(t for t, it in last.items() if it == 0)

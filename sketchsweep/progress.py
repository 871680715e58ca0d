"""Plain-line progress of a sweep, quiet enough for a log file (a Tune callback).

A line when a trial starts, finishes or fails, and a table of every trial at most every
``every`` seconds while results come in. Tune's own tables are switched off (verbose=0).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

from ray import tune


def flat_trial_name(flat: dict[str, Any]) -> str:
    """The trial name (docs/layout.md) from a flat config."""
    return f"{flat['setting']}_s{flat['seed']}_g{float(flat['gamma']):g}"


def _fmt(v: Any, spec: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return format(v, spec)


class Progress(tune.Callback):
    """Prints trial status changes and, at most every ``every`` s, a table of all trials."""

    def __init__(self, every: float = 30.0) -> None:
        self.every = every
        self.rows: dict[str, dict[str, Any]] = {}
        self._last_table = 0.0

    def __getstate__(self) -> dict[str, Any]:  # pickled into Tune's state: start afresh
        return {"every": self.every, "rows": {}, "_last_table": 0.0}

    def _row(self, trial: Any) -> dict[str, Any]:
        name = flat_trial_name(trial.config["trial"])
        return self.rows.setdefault(name, {"status": "PENDING", "iteration": 0})

    def _say(self, msg: str) -> None:
        print(f"{time.strftime('%H:%M:%S')} {msg}", flush=True)

    def _status(self, trial: Any, status: str, extra: str = "") -> None:
        row = self._row(trial)
        if row["status"] != status:
            row["status"] = status
            self._say(f"{flat_trial_name(trial.config['trial'])} {status}{extra}")

    def on_trial_start(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._status(trial, "RUNNING")

    def on_trial_restore(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._status(trial, "RUNNING", " (resumed from its last checkpoint)")

    def on_trial_recover(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._status(trial, "RETRYING", f" from its last checkpoint after: {_error(trial)}")

    def on_trial_result(
        self, iteration: int, trials: list, trial: Any, result: dict, **info: Any
    ) -> None:
        row = self._row(trial)
        row.update({k: result.get(k) for k in ("iteration", "val_acc", "val_steps")})
        self._status(trial, "RUNNING")
        if time.monotonic() - self._last_table >= self.every:
            self.table(trials)

    def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._status(trial, "DONE")

    def on_trial_error(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        where = f" (traceback in {trial.path}/error.txt)" if getattr(trial, "path", None) else ""
        self._status(trial, "FAILED", f": {_error(trial)}{where}")

    def table(self, trials: list) -> None:
        self._last_table = time.monotonic()
        for t in trials:
            self._row(t)
        counts: dict[str, int] = {}
        for r in self.rows.values():
            counts[r["status"]] = counts.get(r["status"], 0) + 1
        self._say("trials: " + ", ".join(f"{n} {s.lower()}" for s, n in sorted(counts.items())))
        print(f"  {'trial':<28} {'status':<9} {'iter':>7} {'val_acc':>8} {'steps':>6}")
        for name, r in sorted(self.rows.items()):
            print(
                f"  {name:<28} {r['status']:<9} {_fmt(r.get('iteration'), 'd'):>7} "
                f"{_fmt(r.get('val_acc'), '.3f'):>8} {_fmt(r.get('val_steps'), '.2f'):>6}",
                flush=True,
            )


def _error(trial: Any) -> str:
    """The cause of the trial's latest failure, from the error file Tune has just written."""
    try:
        with open(trial.error_file) as f:
            return first_line(f.read())
    except Exception:  # an unreadable error file must not stop the sweep
        return "(see the trial's error.txt)"


class QuietTune(logging.Filter):
    """Drops Tune's log records that the progress lines and the summary already say."""

    DROP = ("Trial task failed for trial", "Failed to fetch metrics for", "Trials did not complete")
    LOGGERS = (
        "ray.tune.execution.tune_controller",
        "ray.tune.analysis.experiment_analysis",
        "ray.tune.tune",
    )

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith(self.DROP)


def first_line(error: Any) -> str:
    """The line of a (Ray-wrapped) trial error that names the cause."""
    if error is None:
        return ""
    lines = [ln.strip() for ln in str(error).strip().splitlines() if ln.strip()]
    # Ray appends the original exception as the last line ("ValueError: ..."): prefer it.
    return lines[-1] if lines else type(error).__name__

"""Plain-line progress of a sweep, quiet enough for a log file (a Tune callback).

A line when a trial starts, finishes or fails, and a table of every trial at most every
``every`` seconds (``$SKETCHSWEEP_PROGRESS_EVERY`` overrides it) while results come in: each
trial's iteration out of its total, iterations per second and time left, and in its head the
sweep's elapsed time and time left. Tune's own tables are switched off (verbose=0).
"""

from __future__ import annotations

import logging
import math
import os
import shlex
import time
from typing import Any

from ray import tune

from sketchsweep.fmt import duration
from trainables.columns import flat_trial_name


def _fmt(v: Any, spec: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return format(v, spec)


def rate(row: dict[str, Any], result: dict[str, Any]) -> float | None:
    """Iterations per second of a trial since its first result in this run (setup excluded),
    or, at that first result, since it (re)started (setup included); None if unknown."""
    it, t = result.get("iteration"), result.get("time_since_restore")
    if it is None or t is None:
        return None
    start = result.get("start_iteration")
    restarted = row.get("start") != start or t < row.get("t", t)  # per-row reports come too
    row["t"], row["start"] = t, start
    if result.get("iterations_since_restore") == 1 or "first" not in row or restarted:
        row["first"] = (it, t)
        done, took = (it - start, t) if start is not None else (0, 0.0)
    else:
        done, took = it - row["first"][0], t - row["first"][1]
        if done <= 0:  # one result so far
            return row.get("rate")
    return done / took if done > 0 and took > 0 else None


class Progress(tune.Callback):
    """Prints trial status changes and, at most every ``every`` s, a table of all trials."""

    def __init__(self, every: float = 30.0) -> None:
        self.every = every
        self.rows: dict[str, dict[str, Any]] = {}
        self._last_table = 0.0
        self._t0: float | None = None

    def __getstate__(self) -> dict[str, Any]:  # pickled into Tune's state: start afresh
        return {"every": self.every}

    def __setstate__(self, state: dict[str, Any]) -> None:  # also a Progress of older code
        self.__init__(state.get("every", 30.0))

    def _row(self, trial: Any) -> dict[str, Any]:
        if self._t0 is None:
            self._t0 = time.monotonic()
        flat = trial.config["trial"]
        row = self.rows.setdefault(flat_trial_name(flat), {"status": "PENDING", "iteration": 0})
        row.setdefault("total", flat.get("iterations"))
        return row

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
        if "start_iteration" not in result:  # a per-iteration report for W&B or MLflow
            return
        row = self._row(trial)
        row["rate"] = rate(row, result)
        row.update({k: result.get(k) for k in ("iteration", "val_acc", "val_steps")})
        self._status(trial, "RUNNING")
        every = float(os.environ.get("SKETCHSWEEP_PROGRESS_EVERY", self.every))
        if time.monotonic() - self._last_table >= every:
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
        elapsed = time.monotonic() - (self._t0 or time.monotonic())
        self._say(
            "trials: "
            + ", ".join(f"{n} {s.lower()}" for s, n in sorted(counts.items()))
            + f"; elapsed {duration(elapsed)}, ETA {duration(self.eta())}"
        )
        print(
            f"  {'trial':<28} {'status':<9} {'iter':>11} {'it/s':>7} {'ETA':>7} "
            f"{'val_acc':>8} {'steps':>6}"
        )
        for name, r in sorted(self.rows.items()):
            it = f"{_fmt(r.get('iteration'), 'd')}/{_fmt(r.get('total'), 'd')}"
            eta = _left(r) / r["rate"] if r["status"] == "RUNNING" and r.get("rate") else None
            print(
                f"  {name:<28} {r['status']:<9} {it:>11} {_fmt(r.get('rate'), '.2f'):>7} "
                f"{duration(eta):>7} {_fmt(r.get('val_acc'), '.3f'):>8} "
                f"{_fmt(r.get('val_steps'), '.2f'):>6}",
                flush=True,
            )

    def eta(self) -> float | None:
        """Seconds until every trial still running or pending is done, at the summed speed of
        the running ones (None while no speed is known)."""
        speed = sum(r.get("rate") or 0 for r in self.rows.values() if r["status"] == "RUNNING")
        left = sum(_left(r) for r in self.rows.values() if r["status"] not in ("DONE", "FAILED"))
        if left == 0:
            return 0.0
        return left / speed if speed > 0 else None


def _left(row: dict[str, Any]) -> int:
    """Iterations a trial has still to run (0 if its total is unknown)."""
    total = row.get("total")
    return max(0, total - (row.get("iteration") or 0)) if total is not None else 0


def _error(trial: Any) -> str:
    """The cause of the trial's latest failure, from the error file Tune has just written."""
    try:
        with open(trial.error_file) as f:
            return first_line(f.read())
    except Exception:  # an unreadable error file must not stop the sweep
        return "(see the trial's error.txt)"


class QuietTune(logging.Filter):
    """Drops Tune's log records that the progress lines and the summary already say."""

    DROP = (
        "Trial task failed for trial",
        "Failed to fetch metrics for",
        "Trials did not complete",
        "Experiment has been interrupted",  # its Tuner.restore(...) hint: the summary says how
    )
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


def resume_command(grid_path: str, address: str | None, storage: str | None) -> str:
    """The command line that resumes this launch (the same one)."""
    argv = ["python", "-m", "sketchsweep", "launch", grid_path]
    argv += ["--address", address] if address else []
    argv += ["--storage", storage] if storage else []
    return shlex.join(argv)


def summarise(results: Any, resume: str | None = None) -> int:
    """Print each trial's outcome and wall time (Tune's time_total_s),
    and, unless all finished, ``resume`` as the last line; 0 if all finished."""
    rows = []
    # ERROR from Tune fails a trial; DONE needs all its iterations (a restored trial's last
    # result may lack done=True, and after a Ctrl-C Tune may call a stopped trial TERMINATED).
    trials = getattr(getattr(results, "_experiment_analysis", None), "trials", None)
    statuses = [t.status for t in trials] if trials is not None else [None] * len(results)
    for i, (r, tune_status) in enumerate(zip(results, statuses)):
        # A trial stopped (Ctrl-C) before it started has no result, so r.config is None:
        # its config is still on Tune's trial.
        config = r.config or (trials[i].config if trials is not None else None) or {}
        name = flat_trial_name(config["trial"]) if "trial" in config else f"trial {i}"
        m = r.metrics or {}
        total = config.get("trial", {}).get("iterations")
        finished = m.get("done") or (total is not None and m.get("iteration") == total)
        if r.error is not None or tune_status == "ERROR":
            status = "FAILED"
        elif finished and tune_status in ("TERMINATED", None):
            status = "DONE"
        else:
            status = "UNFINISHED"
        rows.append((name, status, m, r.error, total))
    ok = sum(r[1] == "DONE" for r in rows)
    print(f"summary: {ok}/{len(rows)} trials finished", flush=True)
    for name, status, m, err, total in sorted(rows, key=lambda r: r[0]):
        val = m.get("val_acc")
        val_s = f"{val:.3f}" if isinstance(val, (int, float)) else "-"
        it = f"{m.get('iteration', '-')}/{total if total is not None else '-'}"
        line = (
            f"  {name:<28} {status:<10} iter {it:>11} val_acc {val_s}"
            f" wall {duration(m.get('time_total_s')):>7}"
        )
        if err is not None:
            line += f"  error: {first_line(err)}"
        print(line, flush=True)
    if ok < len(rows) and resume:
        print(f"to resume (finished trials are kept): {resume}", flush=True)
    return 0 if ok == len(rows) else 1

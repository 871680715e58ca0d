"""Plain-line progress of a sweep, quiet enough for a log file, and never silent for long.

``Heartbeat`` (sketchsweep.heartbeat, Ray-free as ``trial`` uses it too, and re-exported
here): while a launch is alive it prints a line at least every ``HEARTBEAT_S`` (30 s;
``$SKETCHSWEEP_HEARTBEAT_S`` overrides it): what the launch is doing whenever nothing else
was said for that long (starting Ray, pretraining a sender, ...). ``Progress`` (a Tune
callback): a line when a trial starts, finishes or fails, or starts its iteration-0 test
games, and a table of every trial every ``every`` seconds (``$SKETCHSWEEP_PROGRESS_EVERY``
overrides it) while Tune runs: each trial's iteration out of its total, its speed over its
latest ``WINDOW`` reports and its time left at that speed, and in its head the sweep's elapsed
time and time left (``schedule``: the unfinished trials over the slots the cluster has, at the
speeds measured per setting). Tune's own tables are switched off (verbose=0).
"""

from __future__ import annotations

import heapq
import logging
import math
import os
import shlex
import statistics
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import ray
from ray import tune

from analysis.sweepstate import first_line
from sketchsweep import heartbeat
from sketchsweep.fmt import duration
from sketchsweep.heartbeat import HEARTBEAT_S, Heartbeat, doing, heartbeat_s, say  # noqa: F401
from trainables.results.columns import flat_trial_name

WINDOW = 10
"""A trial's speed is measured over its latest this many reports (about a minute of it)."""
PRIOR_IT_PER_S = 0.5
"""The speed assumed for a setting while no trial of any setting has measured one: between the
quick start's complete (0.27 it/s) and one-step (0.71 it/s) trials on one CPU core each
(docs/results/data/quick/RUNS.md); once some setting has, the median of the measured
settings' speeds stands in for the others. An ETA that uses either starts with ~."""


def _fmt(v: Any, spec: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return format(v, spec)


def schedule(running: list[float], waiting: list[float], slots: int) -> float:
    """Seconds until the last trial ends: ``running`` (each one's seconds left) hold a slot
    each, ``waiting`` (each one's whole time) start in their order as slots free up, on
    ``slots`` slots (at least as many as run now)."""
    free = sorted(running) + [0.0] * max(0, max(slots, 1) - len(running))
    heapq.heapify(free)
    for took in waiting:
        heapq.heappush(free, heapq.heappop(free) + took)
    return max(free, default=0.0)


def _median(xs: list[float]) -> float | None:
    return statistics.median(xs) if xs else None


# A trial Tune restored from an earlier launch: finished or not yet run again.
_RESTORED = {"TERMINATED": "DONE"}


class Progress(tune.Callback):
    """Prints trial status changes and, every ``every`` s, a table of all trials.

    ``slots`` (trials that can run at once) is, unless given, what the cluster's live nodes
    hold of the trials' resources, or as many as have run at once; ``clock`` (tests) times
    the driver's side (a trial's start-up); a trial's speed is from its own reports' times."""

    def __init__(
        self,
        every: float = 30.0,
        slots: int | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.every, self.slots, self.clock = every, slots, clock
        self.rows: dict[str, dict[str, Any]] = {}
        # Seconds from a trial's start (its "starting" report: its worker up, its state loaded)
        # to its first iteration (its iteration-0 tests): a worker's own start is left out, as
        # Tune reuses workers for the trials that wait.
        self.setups: list[float] = []
        self.most_running = 0
        self._last_table = -math.inf
        self._t0: float | None = None

    def __getstate__(self) -> dict[str, Any]:  # pickled into Tune's state: start afresh
        return {"every": self.every}

    def __setstate__(self, state: dict[str, Any]) -> None:  # also a Progress of older code
        self.__init__(state.get("every", 30.0))

    def setup(self, **info: Any) -> None:
        doing("running the trials", tell=False)

    def _every(self) -> float:
        return float(os.environ.get("SKETCHSWEEP_PROGRESS_EVERY", self.every))

    def _sync(self, trials: list) -> None:
        """A row for every trial, in Tune's order (the order pending trials start in)."""
        for t in trials:
            self._row(t)

    def _row(self, trial: Any) -> dict[str, Any]:
        if self._t0 is None:
            self._t0 = self.clock()
        flat = trial.config["trial"]
        name = flat_trial_name(flat)
        row = self.rows.get(name)
        if row is None:  # a trial of an earlier launch shows where it got to
            last = getattr(trial, "last_result", None) or {}
            total, it = flat.get("iterations"), last.get("iteration") or 0
            status = _RESTORED.get(getattr(trial, "status", None), "PENDING")
            if status == "DONE" and it != total:
                status = "STOPPED" if early_stop(trial) is not None else "PENDING"
            row = self.rows[name] = {
                "status": status,
                "iteration": it,
                "total": total,
                "setting": flat.get("setting"),
                "samples": deque(maxlen=WINDOW + 1),
                "val_acc": last.get("val_acc"),
                "val_steps": last.get("val_steps"),
            }
        return row

    def _say(self, msg: str, *more: str) -> None:
        say(msg, *more)

    def _status(self, trial: Any, status: str, extra: str = "") -> None:
        row = self._row(trial)
        if row["status"] != status:
            row["status"] = status
            self._say(f"{flat_trial_name(trial.config['trial'])} {status}{extra}")
        running = sum(r["status"] == "RUNNING" for r in self.rows.values())
        self.most_running = max(self.most_running, running)

    def _started(self, trials: list, trial: Any, status: str, extra: str = "") -> None:
        self._sync(trials)
        row = self._row(trial)
        row.update(started=self.clock(), trained=False)
        row.pop("ready", None)
        self._status(trial, status, extra)

    def on_trial_start(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._started(trials, trial, "RUNNING")

    def on_trial_restore(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._started(trials, trial, "RUNNING", " (resumed from its last checkpoint)")

    def on_trial_recover(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._sync(trials)
        self._status(trial, "RETRYING", f" from its last checkpoint after: {_error(trial)}")

    def on_trial_result(
        self, iteration: int, trials: list, trial: Any, result: dict, **info: Any
    ) -> None:
        if "start_iteration" not in result:  # a per-iteration report for W&B or MLflow
            return
        self._sync(trials)
        row = self._row(trial)
        self.measure(row, result)
        for k in ("val_acc", "val_steps"):
            if k in result:  # a trial's progress reports carry no metrics
                row[k] = result[k]
        if result.get("iteration") is not None:
            row["iteration"] = result["iteration"]
        doing = result.get("doing")
        if doing == "testing" and row["iteration"] == 0 and row.get("doing") != doing:
            name = flat_trial_name(trial.config["trial"])
            self._say(f"{name}: playing the iteration-0 test games")
        row["doing"] = doing
        if "started" not in row:  # its start came before this Progress (a restored driver)
            row.update(started=self.clock(), trained=False)
        self._status(trial, "RUNNING")
        if self.clock() - self._last_table >= self._every():
            self.table(trials)

    def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        it = early_stop(trial)
        if it is None:
            self._status(trial, "DONE")
        else:
            self._status(trial, "STOPPED", f" early by the scheduler at iteration {it}")

    def on_trial_error(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        where = f" (traceback in {trial.path}/error.txt)" if getattr(trial, "path", None) else ""
        self._status(trial, "FAILED", f": {_error(trial)}{where}")

    def on_step_end(self, iteration: int, trials: list, **info: Any) -> None:
        """A table every ``every`` s even when no result comes (a trial starting up, testing),
        and, if tables are to come that often, just before the heartbeat would have to say
        that the trials run."""
        now, every, hb = self.clock(), self._every(), heartbeat.current()
        due = (
            hb is not None
            and every <= hb.every
            and hb.silence() >= hb.every - min(1.0, hb.every / 10)
        )
        if now - self._last_table >= max(every, 1.0) or due:
            self.table(trials)

    def measure(self, row: dict[str, Any], result: dict[str, Any]) -> None:
        """Update a trial's speed from a result: iterations per second (``time_since_restore``,
        the trial's own clock) over its latest ``WINDOW`` reports of training in this run of it;
        its start-up (iteration-0 tests included) is not counted, but timed for the ETA."""
        it, t = result.get("iteration"), result.get("time_since_restore")
        if it is None or t is None:
            return
        samples = row["samples"]
        start = result.get("start_iteration")
        if start != row.get("start") or t < row.get("t", t):  # the trial (re)started
            samples.clear()
            row["rate"] = None
        row["t"], row["start"] = t, start
        if result.get("doing") in ("starting", "testing") and it == start:
            if result.get("doing") == "starting":
                row["ready"] = self.clock()
            return
        if not row.get("trained"):
            row["trained"] = True
            since = row.get("ready", row.get("started"))
            if since is not None:
                self.setups.append(self.clock() - since)
        if samples and samples[-1][1] == it:
            samples.pop()  # the same iteration again (a checkpoint's report, the last one)
        samples.append((t, it))
        (t0, i0), (t1, i1) = samples[0], samples[-1]
        if i1 > i0 and t1 > t0:
            row["rate"] = (i1 - i0) / (t1 - t0)

    def speed(self, setting: Any) -> tuple[float, bool]:
        """Iterations per second of a trial of ``setting`` that has measured none yet: the
        median of its setting's measured trials, else (guessed: True) the median of the
        measured settings, else ``PRIOR_IT_PER_S``."""
        by: dict[Any, list[float]] = {}
        for r in self.rows.values():
            if r.get("rate"):
                by.setdefault(r.get("setting"), []).append(r["rate"])
        if setting in by:
            return statistics.median(by[setting]), False
        known = [statistics.median(v) for v in by.values()]
        return (_median(known) or PRIOR_IT_PER_S), True

    def left_s(self, row: dict[str, Any], now: float) -> tuple[float, bool]:
        """Seconds a trial still needs (a waiting one: its start-up too), and whether a guessed
        speed is in it."""
        rate, guessed = row.get("rate"), False
        if not rate:
            rate, guessed = self.speed(row.get("setting"))
        setup = _median(self.setups) or 0.0
        if row["status"] == "RUNNING":
            if not row.get("trained"):
                setup = max(0.0, setup - (now - row.get("ready", row.get("started", now))))
            else:
                setup = 0.0
        return setup + _left(row) / rate, guessed

    def capacity(self, trials: list) -> int:
        """Trials the cluster's live nodes hold at once (0 if unknown)."""
        try:
            asked = trials[0].placement_group_factory.required_resources
            need = {k: v for k, v in asked.items() if v > 0}
            nodes = [n["Resources"] for n in ray.nodes() if n.get("Alive")]
            return sum(min(int(n.get(k, 0) // v) for k, v in need.items()) for n in nodes)
        except Exception:  # no Ray started (tests), or a Tune without these fields
            return 0

    def eta(self, trials: list | None = None) -> tuple[float | None, bool]:
        """Seconds until every trial is done, and whether a guessed speed is in it: the
        running trials' time left, then the waiting ones (retried first, then Tune's order)
        on the first slot to free up (``schedule``)."""
        now = self.clock()
        running, waiting, guessed = [], [], False
        for status in ("RUNNING", "RETRYING", "PENDING"):
            for r in self.rows.values():
                if r["status"] != status or (status != "RUNNING" and _left(r) == 0):
                    continue
                s, g = self.left_s(r, now)
                guessed |= g
                (running if status == "RUNNING" else waiting).append(s)
        if not running and not waiting:
            return 0.0, False
        slots = self.slots or max(self.capacity(trials or []), self.most_running, 1)
        return schedule(running, waiting, slots), guessed

    def table(self, trials: list) -> None:
        self._last_table = now = self.clock()
        self._sync(trials)
        counts: dict[str, int] = {}
        for r in self.rows.values():
            counts[r["status"]] = counts.get(r["status"], 0) + 1
        elapsed = now - (self._t0 if self._t0 is not None else now)
        eta, guessed = self.eta(trials)
        head = (
            "trials: "
            + ", ".join(f"{n} {s.lower()}" for s, n in sorted(counts.items()))
            + f"; elapsed {duration(elapsed)}, ETA {'~' if guessed else ''}{duration(eta)}"
        )
        lines = [
            f"  {'trial':<28} {'status':<9} {'iter':>11} {'it/s':>7} {'ETA':>7} "
            f"{'val_acc':>8} {'steps':>6}"
        ]
        for name, r in sorted(self.rows.items()):
            it = f"{_fmt(r.get('iteration'), 'd')}/{_fmt(r.get('total'), 'd')}"
            left = "-"
            if r["status"] == "RUNNING":
                s, g = self.left_s(r, now)
                left = duration(s) if r.get("rate") else "~" + duration(s)
            lines.append(
                f"  {name:<28} {r['status']:<9} {it:>11} {_fmt(r.get('rate'), '.2f'):>7} "
                f"{left:>7} {_fmt(r.get('val_acc'), '.3f'):>8} "
                f"{_fmt(r.get('val_steps'), '.2f'):>6}"
            )
        self._say(head, *lines)


def early_stop(trial: Any) -> int | None:
    """The iteration at which a search's scheduler stopped ``trial`` (a Tune Trial) before
    its last, or None: Tune marks the result it stopped on ``done``."""
    last = getattr(trial, "last_result", None) or {}
    total = (getattr(trial, "config", None) or {}).get("trial", {}).get("iterations")
    it = last.get("iteration")
    if last.get("done") and it is not None and total is not None and it < total:
        return int(it)
    return None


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


def resume_command(grid_path: str, address: str | None, storage: str | None) -> str:
    """The command line that resumes this launch (the same one)."""
    argv = ["python", "-m", "sketchsweep", "launch", grid_path]
    argv += ["--address", address] if address else []
    argv += ["--storage", storage] if storage else []
    return shlex.join(argv)


def summarise(results: Any, resume: str | None = None, trials_due: int | None = None) -> int:
    """Print each trial's outcome and wall time (Tune's time_total_s),
    and, unless all finished, ``resume`` as the last line; 0 if all finished (or, in a
    search, were stopped early by its scheduler: STOPPED). ``trials_due``: the trials to run,
    if Tune has not made them all yet (a search makes each as its searcher draws it)."""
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
        stopped = trials is not None and early_stop(trials[i]) is not None
        if r.error is not None or tune_status == "ERROR":
            status = "FAILED"
        elif stopped and tune_status == "TERMINATED":
            status = "STOPPED"
        elif finished and tune_status in ("TERMINATED", None):
            status = "DONE"
        else:
            status = "UNFINISHED"
        rows.append((name, status, m, r.error, total))
    ok = sum(r[1] == "DONE" for r in rows)
    early = sum(r[1] == "STOPPED" for r in rows)
    due = max(trials_due or 0, len(rows))
    also = f", {early} stopped early by the scheduler" if early else ""
    also += f" ({due - len(rows)} not drawn yet)" if due > len(rows) else ""
    print(f"summary: {ok}/{due} trials finished{also}", flush=True)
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
    if ok + early < due and resume:
        print(f"to resume (finished trials are kept): {resume}", flush=True)
    return 0 if ok + early == due else 1

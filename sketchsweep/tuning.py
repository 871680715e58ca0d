"""What a launch hands Ray Tune besides the trainable: a search's searcher and scheduler
(sketchsweep.search has the block), the marks of trials a scheduler stopped early, and the
result file that Tune's own readers (``ExperimentAnalysis``, ``Tuner.restore(...)
.get_results()``) read.

A search runs every point its searcher draws once per setting x seed x gamma of the grid:
``Crossed``, Tune's ``Repeater`` whose repeats are those crossings, hands each trial its
whole flat config (``config["trial"]``, as a grid's trials have it) and the searcher the mean
of their results. ``random`` is ``RandomPoints``, Tune's distributions drawn as
``BasicVariantGenerator`` draws them but as a ``Searcher``, so that the same ``Crossed``
wraps it and Tune saves its generator with the experiment (a relaunch draws on where it
stopped). A point drawn before is not run twice: crossed with the same seeds it would be the
same trials under the same names (``BasicVariantGenerator(constant_grid_search=True)``, the
grid-crossing random search of Tune, would draw it again).
"""

from __future__ import annotations

import json
import pickle
from typing import Any

import numpy as np
from ray import tune
from ray.tune.logger import JsonLoggerCallback
from ray.tune.search import Repeater, Searcher
from ray.tune.search.repeater import _TrialGroup

from sketchsweep.progress import early_stop
from sketchsweep.search import Search
from trainables.config import coerce
from trainables.results.columns import flat_trial_name
from trainables.results.files import write_atomic
from trainables.results.storage import join

DRAWS = 20
"""Draws of a new point before a search whose space is used up ends."""
STOPPED = "stopped"
"""``stopped/<trial>.json`` in the experiment: a trial the scheduler stopped early (layout)."""


def _plain(v: Any) -> Any:
    """A numpy scalar as the Python value (JSON, the config's types)."""
    return v.item() if isinstance(v, np.generic) else v


class RandomPoints(Searcher):
    """Each point drawn at random from Tune's domains (``config["point"]``), with a numpy
    generator seeded by the search's ``seed``, saved and restored with the experiment."""

    def __init__(self, seed: int = 0) -> None:
        super().__init__()
        self.rng = np.random.default_rng(seed)
        self.domains: dict[str, Any] = {}

    def set_search_properties(self, metric, mode, config, **spec) -> bool:
        self._metric, self._mode = metric, mode
        self.domains = dict(config.get("point", {}))
        return True

    def suggest(self, trial_id: str) -> dict:
        return {"point": {k: d.sample(random_state=self.rng) for k, d in self.domains.items()}}

    def on_trial_complete(self, trial_id: str, result=None, error: bool = False) -> None:
        pass

    def save(self, checkpoint_path: str) -> None:
        with open(checkpoint_path, "wb") as f:
            pickle.dump(self.__dict__, f)

    def restore(self, checkpoint_path: str) -> None:
        with open(checkpoint_path, "rb") as f:
            self.__dict__.update(pickle.load(f))


class Crossed(Repeater):
    """Tune's Repeater, each point of ``searcher`` run once per flat config of ``crosses``
    (a grid trial before a point is drawn): the trial's config is ``{"point": ..., "trial":
    the cross with the point and its ``searched`` names}``. A point equal to an earlier one
    is drawn again (the searcher told that its draw failed), DRAWS times, then the search
    ends. Its state is Repeater's, which Tune's SearchGenerator saves with the experiment."""

    def __init__(self, searcher: Searcher, crosses: list[dict], searched: str) -> None:
        super().__init__(searcher, repeat=len(crosses), set_index=False)
        self.crosses, self.searched = crosses, searched
        self.drawn: set[str] = set()
        self.inner: dict[str, str] = {}  # a group's first trial -> its id in the searcher

    def _fresh(self, trial_id: str) -> Any:
        for k in range(DRAWS):
            inner = trial_id if k == 0 else f"{trial_id}~{k}"
            config = self.searcher.suggest(inner)
            if not isinstance(config, dict):
                return config  # None: not now; FINISHED
            point = {n: coerce(n, _plain(v)) for n, v in config["point"].items()}
            key = json.dumps(point, sort_keys=True)
            if key not in self.drawn:
                self.drawn.add(key)
                self.inner[trial_id] = inner
                return point
            self.searcher.on_trial_complete(inner, error=True)
        return Searcher.FINISHED

    def suggest(self, trial_id: str) -> Any:
        group = self._current_group
        if group is None or group.full():
            point = self._fresh(trial_id)
            if not isinstance(point, dict):
                return point
            group = self._current_group = _TrialGroup(trial_id, point, max_trials=self.repeat)
            self._groups.append(group)
        else:
            group.add(trial_id)
        self._trial_id_to_group[trial_id] = group
        cross = self.crosses[group.count() - 1]
        point = dict(group.config)
        return {"point": point, "trial": {**cross, **point, "searched": self.searched}}

    def on_trial_complete(self, trial_id: str, result: dict | None = None, **kwargs) -> None:
        group = self._trial_id_to_group.get(trial_id)
        if group is None:
            return
        metric = self.searcher.metric
        score = result.get(metric, np.nan) if result and metric else np.nan
        group.report(trial_id, score)
        if group.finished_reporting():
            scores = [x for x in group.scores() if x == x]  # a failed trial's is NaN
            mean = float(np.mean(scores)) if scores else np.nan
            inner = self.inner.get(group.primary_trial_id, group.primary_trial_id)
            self.searcher.on_trial_complete(inner, result={metric: mean}, **kwargs)


def searcher(search: Search, crosses: list[dict]) -> Crossed:
    """The search's algorithm (its package imported), wrapped in Crossed."""
    if search.algorithm == "optuna":
        from ray.tune.search.optuna import OptunaSearch  # optional: the optuna extra

        inner = OptunaSearch(seed=search.seed)
    elif search.algorithm == "hyperopt":
        from ray.tune.search.hyperopt import HyperOptSearch  # optional: the hyperopt extra

        inner = HyperOptSearch(random_state_seed=search.seed)
    else:
        inner = RandomPoints(search.seed)
    return Crossed(inner, crosses, search.searched)


def scheduler(search: Search, iterations: int, val_every: int) -> Any:
    """asha or median on the trials' own ``iteration``, or Tune's FIFO; the metric and mode
    come from TuneConfig."""
    grace = search.grace_period or val_every
    if search.scheduler == "asha":
        return tune.schedulers.ASHAScheduler(
            time_attr="iteration",
            max_t=iterations,
            grace_period=grace,
            reduction_factor=search.reduction_factor,
        )
    if search.scheduler == "median":
        return tune.schedulers.MedianStoppingRule(time_attr="iteration", grace_period=grace)
    return tune.schedulers.FIFOScheduler()


def tune_setup(search: Search, trials: list) -> dict[str, Any]:
    """The Tuner's param_space and TuneConfig keywords of a search over ``trials`` (the
    grid's trials before a point is drawn)."""
    crosses = [c.to_flat() for c in trials]
    return {
        "param_space": {"point": {k: d.tune() for k, d in search.space.items()}},
        "search_alg": searcher(search, crosses),
        "scheduler": scheduler(
            search,
            max(c.optim.iterations for c in trials),
            min(c.val_every for c in trials),
        ),
        "num_samples": search.num_samples * len(crosses),
        "metric": search.metric,
        "mode": search.mode if search.metric else None,
    }


def dry_points(search: Search, trials: list) -> list[dict]:
    """The flat configs a launch's random search will run, in order (its searcher run dry);
    for another algorithm, whose points depend on results, the crosses of each point with
    the point left out."""
    crosses = [c.to_flat() for c in trials]
    if search.algorithm != "random":
        return [dict(c) for _ in range(search.num_samples) for c in crosses]
    alg = searcher(search, crosses)
    alg.set_search_properties(None, None, {"point": {k: d.tune() for k, d in search.space.items()}})
    out = []
    for i in range(search.num_samples * len(crosses)):
        config = alg.suggest(f"dry_{i}")
        if not isinstance(config, dict):
            break
        out.append(config["trial"])
    return out


class StopMarks(tune.Callback):
    """Writes ``stopped/<trial>.json`` ({"iteration", "metric": value}) into the experiment
    when the scheduler stops a trial before its last iteration: its rows are 1..iteration."""

    def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        it = early_stop(trial)
        if it is None:
            return
        storage = trial.storage
        name = flat_trial_name(trial.config["trial"])
        last = trial.last_result
        mark = {"iteration": it, **{k: last[k] for k in ("val_acc", "escape") if k in last}}
        path = join(storage.experiment_fs_path, STOPPED, f"{name}.json")
        write_atomic(path, json.dumps(mark).encode(), fs=storage.storage_filesystem)


class ResultFile(JsonLoggerCallback):
    """Tune's result.json of each trial (what ExperimentAnalysis and ResultGrid read), with
    the reports that carry its metrics: its checkpoints, its validations in a search, its
    end; not the progress reports between them, nor the per-iteration ones of W&B and MLflow
    (the Parquet has every row)."""

    def log_trial_result(self, iteration: int, trial: Any, result: dict) -> None:
        if "doing" in result or "start_iteration" not in result:
            return
        super().log_trial_result(iteration, trial, result)

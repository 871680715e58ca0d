"""A sweep's grid file: settings x seeds x gammas of one preset, checked whole before launch.

```yaml
name: quick            # experiment folder <storage>/<name>
storage: results       # local folder (relative to the working directory) or s3://, gs:// URI
settings: [complete, one-step]
seeds: [0, 1]
gammas: [0.85]         # default [0.85]
preset: quick          # trainables.config.PRESETS
dataset: emoji40       # bundled name or a folder
overrides: {iterations: 3000}   # any flat TrialConfig field but setting, seed, gamma, dataset
resources: {cpu: 1, gpu: 0}     # per trial; threads defaults to the cpu count
max_failures: 1        # retries of a failed trial (from its last checkpoint)
loggers: [tensorboard] # opt-in loggers beside the Parquet results (sketchsweep.loggers)
search: {...}          # optional: distributions over config fields, crossed with the above
```

With ``search:`` (sketchsweep.search) each sampled point runs once per setting x seed x gamma.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any

import yaml

from sketchsweep.loggers import LOGGERS
from sketchsweep.search import Search
from sketchsweep.search import parse as parse_search
from trainables.config import (
    SENDER_SPEC_FIELDS,
    TrialConfig,
    check,
    coerce,
    field_names,
    make_config,
    unknown_fields,
)
from trainables.errors import UserError, unknown_names
from trainables.results.columns import flat_trial_name
from trainables.results.files import is_uri

BUNDLED_DATASETS = ("emoji40",)
_AXES = ("setting", "seed", "gamma", "dataset")
_DEFAULTS: dict[str, Any] = {
    "storage": "results",
    "gammas": [0.85],
    "preset": "quick",
    "dataset": "emoji40",
    "overrides": {},
    "resources": {"cpu": 1, "gpu": 0},
    "max_failures": 1,
    "loggers": [],
    "search": None,
}
_REQUIRED = ("name", "settings", "seeds")
ALLOWED = (*_REQUIRED, *_DEFAULTS)


class GridError(UserError):
    """A grid file that cannot be run; the message names the file, the key and the fix."""


def dataset_path(dataset: str) -> str:
    """A dataset as trials see it, whatever the command: a bundled name or a URI as it is, a
    folder as an absolute path (a trial may run in another working directory)."""
    if not dataset or dataset in BUNDLED_DATASETS or is_uri(dataset):
        return dataset  # '' too: checks.check_dataset refuses it
    return os.path.abspath(os.path.expanduser(dataset))


@dataclass(frozen=True)
class Grid:
    name: str
    """Experiment name: the folder <storage>/<name>."""
    storage: str
    """Local folder or URI holding the experiment folder."""
    settings: tuple[str, ...]
    """Settings of SPEC section 4."""
    seeds: tuple[int, ...]
    """Trial seeds."""
    gammas: tuple[float, ...]
    """Discounts, each in (0, 1]."""
    preset: str = "quick"
    """Preset of trainables.config the overrides apply to."""
    dataset: str = "emoji40"
    """Bundled dataset name or a dataset folder."""
    overrides: dict[str, Any] = field(default_factory=dict)
    """Flat TrialConfig fields set in every trial, coerced to their types."""
    resources: dict[str, float] = field(default_factory=lambda: {"cpu": 1.0, "gpu": 0.0})
    """Per-trial Ray resources {cpu, gpu}."""
    max_failures: int = 1
    """Retries of a failed trial from its last checkpoint."""
    loggers: tuple[str, ...] = ()
    """Opt-in loggers (sketchsweep.loggers.LOGGERS); not part of what defines the trials."""
    search: Search | None = None
    """Distributions over config fields (sketchsweep.search), each point crossed with the
    settings x seeds x gammas; None: the grid alone."""
    path: str = field(default="", compare=False)
    """The file this grid was read from (for messages)."""

    @property
    def dataset_path(self) -> str:
        """The dataset as trials see it (``dataset_path``)."""
        return dataset_path(self.dataset)

    def trials(self) -> list[TrialConfig]:
        """One config per setting x seed x gamma, in that order (in a search: before a point
        is drawn, each field of the space at its preset or override value)."""
        over = dict(self.overrides)
        over.setdefault("threads", max(1, int(self.resources["cpu"])))
        return [
            make_config(
                self.preset, **over, setting=s, seed=seed, gamma=g, dataset=self.dataset_path
            )
            for s in self.settings
            for seed in self.seeds
            for g in self.gammas
        ]

    def sender_trials(self) -> list[TrialConfig]:
        """One trial per sender a launch pretrains: ``trials()``, and in a search each with
        every combination of the drawn fields that decide the sender, those fields its
        ``searched`` (so it is named as ``sender_name`` names its searched trials')."""
        if self.search is None:
            return self.trials()
        points = self.search.sender_points(SENDER_SPEC_FIELDS)
        flats = [{**c.to_flat(), **p, "searched": ",".join(p)} for c in self.trials() for p in points]
        return [make_config("paper", **f) for f in flats]

    def normalised(self) -> dict[str, Any]:
        """What defines the experiment's trials, as JSON-able values (stored as grid.json)."""
        search = {"search": self.search.normalised()} if self.search else {}
        return {
            "name": self.name,
            "settings": list(self.settings),
            "seeds": list(self.seeds),
            "gammas": list(self.gammas),
            "preset": self.preset,
            "dataset": self.dataset,
            "overrides": dict(sorted(self.overrides.items())),
            "resources": dict(sorted(self.resources.items())),
            "max_failures": self.max_failures,
            **search,
        }


def diff(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """Human-readable differences of two normalised grids, e.g. 'seeds: [0, 1] -> [0, 1, 2]'."""
    out = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += [f"{key}.{line}" for line in diff(a, b)]
        elif a != b:
            out.append(f"{key}: {_show(a)} -> {_show(b)}")
    return out


def _show(v: Any) -> str:
    return "(unset)" if v is None else json.dumps(v)


def load(path: str) -> Grid:
    """The grid in ``path``, every trial's config built and checked; GridError otherwise."""
    try:
        with open(path) as f:
            raw = yaml.safe_load(f)
    except FileNotFoundError:
        raise GridError(f"{path}: no such grid file: check the path (see examples/)") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else path
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise GridError(f"{where}: YAML syntax error: {problem}: fix the YAML there") from None
    return parse(raw, path)


def parse(raw: Any, path: str = "<grid>") -> Grid:
    """A Grid from the mapping of a grid file (``path`` names it in messages)."""

    def bad(msg: str) -> GridError:
        return GridError(f"{path}: {msg}")

    if not isinstance(raw, dict):
        raise bad("a grid file must be a mapping of keys (name, settings, seeds, ...)")
    unknown = sorted(set(map(str, raw)) - set(ALLOWED))
    if unknown:
        raise bad(unknown_names("key", unknown, ALLOWED))
    missing = [k for k in _REQUIRED if k not in raw]
    if missing:
        raise bad(f"missing key(s) {', '.join(missing)}: add them (examples/ has grids to copy)")
    g = {**_DEFAULTS, **raw}

    name = g["name"]
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", name):
        raise bad(f"name {name!r} must be a word of letters, digits, '.', '_' or '-'")
    for key in ("storage", "preset", "dataset"):
        if not isinstance(g[key], str) or not g[key]:
            raise bad(f"{key} must be a non-empty string, got {g[key]!r}")
    axes = {}
    for key, one in (("settings", "setting"), ("seeds", "seed"), ("gammas", "gamma")):
        axes[key] = _list_of(g[key], key, path)
        try:  # each value refused as `trial --setting/--seed/--gamma` refuses it
            for x in axes[key]:
                check(one, x)
        except UserError as e:
            raise bad(str(e)) from None
    overrides = _overrides(g["overrides"], path)
    resources = _resources(g["resources"], path)
    mf = g["max_failures"]
    if isinstance(mf, bool) or not isinstance(mf, int) or mf < -1:
        raise bad(f"max_failures must be an integer >= 0 (or -1: retry forever), got {mf!r}")

    grid = Grid(
        name=name,
        storage=g["storage"],
        settings=tuple(axes["settings"]),
        seeds=tuple(axes["seeds"]),
        gammas=tuple(float(x) for x in axes["gammas"]),
        preset=g["preset"],
        dataset=g["dataset"],
        overrides=overrides,
        resources=resources,
        max_failures=mf,
        loggers=_loggers(g["loggers"], path),
        search=_search(g["search"], g["preset"], overrides, path),
        path=path,
    )
    try:
        trials = grid.trials()
    except UserError as e:
        raise bad(str(e)) from None
    try:
        check_batch(trials[0])  # every trial has the same data and batch fields
    except UserError as e:
        raise bad(f"overrides: {e}") from None
    names = [c.name for c in trials]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise bad(f"gammas: trial names collide ({', '.join(dupes)}): use distinct gammas")
    return grid


def sender_name(cfg: TrialConfig) -> str:
    """The name of the trial of ``Grid.sender_trials`` whose sender ``cfg`` gets: its own, or
    for a searched trial its cross's with only the drawn fields that decide the sender."""
    flat = cfg.to_flat()
    drawn = [n for n in cfg.point if n in SENDER_SPEC_FIELDS]
    return flat_trial_name({**flat, "searched": ",".join(drawn)})


def check_batch(cfg: TrialConfig) -> None:
    """UserError if a training batch cannot be filled from the seen split without reusing a
    sender image: batch_size must be at most train_classes x seen_per_class."""
    d, b = cfg.data, cfg.optim.batch_size
    seen = d.train_classes * d.seen_per_class
    if b > seen:
        raise UserError(
            f"batch_size {b} is larger than the seen split ({d.train_classes} train_classes x "
            f"{d.seen_per_class} seen_per_class = {seen} images): use batch_size <= {seen}"
        )


def _list_of(v: Any, key: str, path: str) -> list[Any]:
    if not isinstance(v, list) or not v:
        raise GridError(f"{path}: {key} must be a non-empty list, got {v!r}")
    seen = set()
    for x in v:
        if not isinstance(x, (str, int, float)):
            raise GridError(f"{path}: {key}: {x!r} is not a single value: list plain values")
        if x in seen:
            raise GridError(f"{path}: {key}: {x!r} is listed twice: list it once")
        seen.add(x)
    return v


def _search(v: Any, preset: str, overrides: dict[str, Any], path: str) -> Search | None:
    """The grid's search block, every value its space can draw checked as an override."""
    if v is None:
        return None
    space = v.get("space") if isinstance(v, dict) else None
    both = [k for k in space if k in overrides] if isinstance(space, dict) else []
    if both:
        raise GridError(f"{path}: search: space: {both[0]} is also in overrides: keep one")

    def check_value(name: str, value: Any) -> None:
        check_batch(make_config(preset, **{**overrides, name: value}))

    try:
        return parse_search(v, check_value, SENDER_SPEC_FIELDS)
    except UserError as e:
        raise GridError(f"{path}: {e}") from None


def _loggers(v: Any, path: str) -> tuple[str, ...]:
    known = ", ".join(LOGGERS)
    if not isinstance(v, list):
        raise GridError(f"{path}: loggers must be a list like [tensorboard], got {v!r}")
    for x in v:
        if x not in LOGGERS:
            raise GridError(f"{path}: loggers: unknown logger {x!r}: use {known} or none")
    if len(set(v)) < len(v):
        raise GridError(f"{path}: loggers: a logger is listed twice in {v!r}")
    return tuple(v)


def _overrides(v: Any, path: str) -> dict[str, Any]:
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise GridError(f"{path}: overrides must be a mapping of config fields, got {v!r}")
    known = set(field_names())
    out = {}
    for k, x in v.items():
        if k in _AXES or k == "searched":
            axis = {"dataset": "dataset", "searched": "search"}.get(k, f"{k}s")
            raise GridError(f"{path}: overrides: {k} is set by the grid key {axis!r}, not here")
        if k not in known:
            raise GridError(f"{path}: overrides: {unknown_fields([k])}")
        try:
            out[k] = coerce(k, x)
            check(k, out[k])
        except UserError as e:
            raise GridError(f"{path}: overrides: {e}") from None
    return out


def _resources(v: Any, path: str) -> dict[str, float]:
    if not isinstance(v, dict):
        raise GridError(f"{path}: resources must be a mapping like {{cpu: 1, gpu: 0}}, got {v!r}")
    out = {"cpu": 1.0, "gpu": 0.0}
    unknown = sorted(set(map(str, v)) - set(out))
    if unknown:
        raise GridError(f"{path}: resources: {unknown_names('key', unknown, list(out))}")
    for k, x in v.items():
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise GridError(f"{path}: resources: {k} {x!r} is not a number: give a count, e.g. 1")
        if x < 0:
            raise GridError(f"{path}: resources: {k} {x!r} is negative: use 0 or more")
        out[k] = float(x)
    if out["cpu"] == 0 and out["gpu"] == 0:
        raise GridError(f"{path}: resources: a trial needs some cpu or gpu: set cpu: 1")
    return out

"""A grid's ``search:`` block: distributions over config fields, sampled by a Ray Tune
searcher; each point runs every setting x seed x gamma of the grid, and a Tune scheduler may
stop a trial early. Read and checked whole here, without Ray (the Tune objects:
sketchsweep.tuning).

```yaml
search:
  space:                      # any flat config field but the grid's axes and data fields
    lr: {loguniform: [1.0e-4, 1.0e-3]}
    batch_size: {choice: [32, 64]}
    wait_bias: {uniform: [-4, 0]}
  num_samples: 12             # points; each is crossed with settings x seeds x gammas
  algorithm: random           # random, optuna or hyperopt (extras of the same names)
  scheduler: asha             # asha, median or none
  metric: val_acc             # a metrics column, or a derived score (DERIVED)
  mode: max
  grace_period: 20            # iterations before the scheduler may stop a trial
  reduction_factor: 3         # asha: keeps the best third at each rung
  seed: 0                     # the searcher's
```

Every value a distribution can draw is checked as a grid override is (the field's domain, a
batch the seen split can fill) before Ray starts.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

from trainables.config import DataConfig, field_names, field_type, unknown_fields
from trainables.errors import UserError, unknown_names
from trainables.results.columns import METRIC_COLUMNS

BOUNDS = {"uniform": 2, "loguniform": 2, "randint": 2, "quniform": 3}
"""The distributions over an interval and how many numbers each takes (lo, hi[, q]), as
Tune's functions of the same names take them; ``choice`` takes a list of values."""
DISTRIBUTIONS = ("choice", *BOUNDS)
ALGORITHMS = {"random": None, "optuna": "optuna", "hyperopt": "hyperopt"}
"""Each searcher and the package (and extra of this project) it needs."""
SCHEDULERS = ("asha", "median", "none")
DERIVED = {
    "escape": "the best validation accuracy so far minus a guess's break-even 0.5: above 0 "
    "once the receiver has escaped the race into waiting (the probes' 'above 0.5')",
}
"""Scores reported to Tune beside the metrics columns, for a search's ``metric``."""
BREAK_EVEN = 0.5
_KEYS = ("space", "num_samples", "algorithm", "scheduler", "metric", "mode", "grace_period",
         "reduction_factor", "seed")  # fmt: skip
_NOT_SAMPLED = {
    "setting": "the grid key 'settings'",
    "seed": "the grid key 'seeds' (crossed with every point)",
    "gamma": "the grid key 'gammas'",
    "searched": "the search itself",
}
MAX_SENDERS = 8
"""The most pretrained senders the sampled sender fields may ask for (each pretrained before
the trials)."""


def escape(best_val_acc: float) -> float:
    """DERIVED's ``escape`` of a trial whose best validation accuracy so far is this."""
    return best_val_acc - BREAK_EVEN


class SearchError(UserError):
    """A search block that cannot be run: the message names the key and the fix."""


@dataclass(frozen=True)
class Dist:
    """One field's distribution: ``kind`` of DISTRIBUTIONS and its ``args`` (bounds, or the
    choices)."""

    kind: str
    args: tuple

    def tune(self) -> Any:
        """Tune's domain (ray.tune.choice, uniform, ...)."""
        from ray import tune  # lazy: ray, kept off --help (grid.py imports this)

        if self.kind == "choice":
            return tune.choice(list(self.args))
        return getattr(tune, self.kind)(*self.args)

    @property
    def finite(self) -> bool:
        return self.kind in ("choice", "randint")

    def values(self) -> list:
        """``choice``'s and ``randint``'s every value; else the ends of what can be drawn
        (uniform and loguniform: lo and hi, drawn up to but not quite; quniform: the first and
        last multiple of q between them)."""
        if self.kind == "choice":
            return list(self.args)
        lo, hi = self.args[:2]
        if self.kind == "randint":
            return list(range(int(lo), int(hi)))
        if self.kind == "quniform":
            q = self.args[2]
            return [math.ceil(lo / q) * q, math.floor(hi / q) * q]
        return [lo, hi]


@dataclass(frozen=True)
class Search:
    space: dict[str, Dist]
    """Field -> distribution, in the file's order."""
    num_samples: int
    """Points drawn; each runs once per setting x seed x gamma."""
    algorithm: str = "random"
    """A key of ALGORITHMS."""
    scheduler: str = "none"
    """One of SCHEDULERS."""
    metric: str | None = None
    """The metrics column (or DERIVED score) the searcher and the scheduler rank by."""
    mode: str = "max"
    """'max' or 'min'."""
    grace_period: int | None = None
    """Iterations a trial runs before the scheduler may stop it (default: its val_every)."""
    reduction_factor: int = 3
    """asha's: 1 / reduction_factor of the trials pass each rung."""
    seed: int = 0
    """The searcher's seed: the same file draws the same points."""

    @property
    def searched(self) -> str:
        """The ``searched`` config field of every sampled trial."""
        return ",".join(self.space)

    def normalised(self) -> dict[str, Any]:
        return {
            "space": {k: {d.kind: list(d.args)} for k, d in self.space.items()},
            "num_samples": self.num_samples,
            "algorithm": self.algorithm,
            "scheduler": self.scheduler,
            "metric": self.metric,
            "mode": self.mode,
            "grace_period": self.grace_period,
            "reduction_factor": self.reduction_factor,
            "seed": self.seed,
        }

    def sender_points(self, sender_fields: tuple[str, ...]) -> list[dict[str, Any]]:
        """Every combination of the sampled fields among ``sender_fields`` (those that decide
        the pretrained sender, all finite): the senders to pretrain before the trials."""
        names = [k for k in self.space if k in sender_fields]
        combos = itertools.product(*(self.space[k].values() for k in names))
        return [dict(zip(names, c)) for c in combos]


def _int(v: Any, key: str, lo: int = 0) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise SearchError(f"search: {key} must be an integer >= {lo}, got {v!r}")
    return v


def _number(v: Any, where: str) -> float:
    """A YAML number, or a string of one (YAML 1.1 reads ``1e-4`` as a string)."""
    if isinstance(v, str):
        try:
            v = float(v)
        except ValueError:
            pass
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SearchError(f"search: space: {where}: {v!r} is not a number")
    return v


def parse(raw: Any, check_value, sender_fields: tuple[str, ...] = ()) -> Search:
    """The Search of a grid's ``search:`` mapping; ``check_value(name, value)`` raises a
    UserError for a value of field ``name`` that a grid's trials could not run with (the
    field's domain, a batch too large for the seen split); ``sender_fields`` decide the
    pretrained sender, made before the trials, so only a few values of theirs may be drawn.
    SearchError otherwise."""
    if not isinstance(raw, dict):
        raise SearchError(f"search must be a mapping (space, num_samples, ...), got {raw!r}")
    unknown = sorted(set(map(str, raw)) - set(_KEYS))
    if unknown:
        raise SearchError(f"search: {unknown_names('key', unknown, _KEYS)}")
    if "space" not in raw or "num_samples" not in raw:
        raise SearchError("search: needs space (field: {distribution: [...]}) and num_samples")
    space = _space(raw["space"], check_value)
    _check_senders(space, sender_fields)
    algorithm = raw.get("algorithm", "random")
    if algorithm not in ALGORITHMS:
        raise SearchError(
            f"search: unknown algorithm {algorithm!r}: use one of {', '.join(ALGORITHMS)}"
        )
    _check_package(algorithm)
    scheduler, metric = raw.get("scheduler", "none"), raw.get("metric")
    if scheduler not in SCHEDULERS:
        raise SearchError(
            f"search: unknown scheduler {scheduler!r}: use one of {', '.join(SCHEDULERS)}"
        )
    if metric is None and (scheduler != "none" or algorithm != "random"):
        what = f"scheduler {scheduler}" if scheduler != "none" else f"algorithm {algorithm}"
        raise SearchError(f"search: {what} needs a metric to rank trials by, e.g. metric: val_acc")
    if metric is not None and metric not in (*METRIC_COLUMNS, *DERIVED):
        raise SearchError(
            f"search: metric {metric!r} is not a metrics column: use one of "
            f"{', '.join([*METRIC_COLUMNS, *DERIVED])}"
        )
    mode = raw.get("mode", "max")
    if mode not in ("max", "min"):
        raise SearchError(f"search: mode must be max or min, got {mode!r}")
    grace = raw.get("grace_period")
    num_samples = _int(raw["num_samples"], "num_samples", 1)
    if all(d.finite for d in space.values()):
        points = math.prod(len(d.values()) for d in space.values())
        if num_samples > points:
            raise SearchError(
                f"search: num_samples {num_samples} is more than the {points} points of its "
                "space: draw fewer, or widen the space"
            )
    return Search(
        space=space,
        num_samples=num_samples,
        algorithm=algorithm,
        scheduler=scheduler,
        metric=metric,
        mode=mode,
        grace_period=None if grace is None else _int(grace, "grace_period", 1),
        reduction_factor=_int(raw.get("reduction_factor", 3), "reduction_factor", 2),
        seed=_int(raw.get("seed", 0), "seed"),
    )


def _check_package(algorithm: str) -> None:
    package = ALGORITHMS[algorithm]
    if package is None:
        return
    try:
        __import__(package)
    except ImportError:
        raise SearchError(
            f"search: algorithm {algorithm} needs the {package} package: "
            f'pip install -e ".[{package}]" (or pip install {package})'
        ) from None


def _check_senders(space: dict[str, Dist], sender_fields: tuple[str, ...]) -> None:
    drawn = [k for k in space if k in sender_fields]
    for name in drawn:
        if not space[name].finite:
            raise SearchError(
                f"search: space: {name} decides the pretrained sender, pretrained before the "
                "trials: draw it with choice or randint"
            )
    n = math.prod(len(space[k].values()) for k in drawn)
    if n > MAX_SENDERS:
        raise SearchError(
            f"search: space: {', '.join(drawn)} would need {n} pretrained senders (at most "
            f"{MAX_SENDERS}): offer fewer values"
        )


def _space(v: Any, check_value) -> dict[str, Dist]:
    if not isinstance(v, dict) or not v:
        raise SearchError(
            "search: space must map config fields to distributions, e.g. "
            "{lr: {loguniform: [1.0e-4, 1.0e-3]}}"
        )
    known = [n for n in field_names() if n not in _NOT_SAMPLED]
    data = {f for f in DataConfig.__dataclass_fields__}
    out = {}
    for name, spec in v.items():
        if name in _NOT_SAMPLED:
            raise SearchError(f"search: space: {name} is set by {_NOT_SAMPLED[name]}, not here")
        if name not in known:
            raise SearchError(f"search: space: {unknown_fields([name], known)}")
        if name in data:
            raise SearchError(
                f"search: space: {name} is a data field, one for the whole grid: set it in "
                "overrides"
            )
        d = out[name] = _dist(name, spec)
        for value in d.values():
            try:
                _check_drawn(d, name, value, check_value)
            except UserError as e:
                raise SearchError(
                    f"search: space: {name} {{{d.kind}: {list(d.args)}}} can draw {value!r}: {e}"
                ) from None
    return out


def _check_drawn(d: Dist, name: str, value: Any, check_value) -> None:
    """``check_value`` of a value ``d`` can draw; uniform's and loguniform's ``hi`` is only
    approached, so a field whose domain excludes it takes the number just below it."""
    try:
        check_value(name, value)
    except UserError:
        if d.kind not in ("uniform", "loguniform") or value != d.args[1]:
            raise
        try:
            check_value(name, math.nextafter(value, -math.inf))
        except UserError:
            pass
        else:
            return
        raise


def _dist(name: str, spec: Any) -> Dist:
    example = f"e.g. {name}: {{uniform: [0.1, 0.5]}} or {{choice: [a, b]}}"
    if not isinstance(spec, dict) or len(spec) != 1:
        raise SearchError(f"search: space: {name} must be one distribution, {example}")
    ((kind, args),) = spec.items()
    if kind not in DISTRIBUTIONS:
        raise SearchError(
            f"search: space: {name}: unknown distribution {kind!r}: use one of "
            f"{', '.join(DISTRIBUTIONS)}"
        )
    if not isinstance(args, list) or not args:
        raise SearchError(f"search: space: {name}: {kind} takes a list, {example}")
    typ = field_type(name)
    if kind == "choice":
        if len(set(map(repr, args))) < len(args):
            raise SearchError(f"search: space: {name}: a choice is listed twice in {args!r}")
        return Dist(kind, tuple(args))
    if typ in (str, bool):
        raise SearchError(f"search: space: {name} is not a number: use choice")
    where = f"{name} {kind}"
    if len(args) != BOUNDS[kind]:
        shape = "[lo, hi, q]" if kind == "quniform" else "[lo, hi]"
        raise SearchError(f"search: space: {where} takes {shape}, got {args!r}")
    nums = tuple(_number(a, where) for a in args)
    lo, hi = nums[:2]
    if not lo < hi:
        raise SearchError(f"search: space: {where}: bounds in the wrong order ({lo:g} >= {hi:g})")
    if kind == "loguniform" and lo <= 0:
        raise SearchError(f"search: space: {where}: bounds must be > 0, got {lo:g}")
    if kind == "randint" and not all(float(x).is_integer() for x in nums):
        raise SearchError(f"search: space: {where} takes integer bounds, got {args!r}")
    if kind == "quniform" and nums[2] <= 0:
        raise SearchError(f"search: space: {where}: q must be > 0, got {nums[2]:g}")
    if typ is int and kind in ("uniform", "loguniform"):
        raise SearchError(f"search: space: {name} is an integer: use randint, quniform or choice")
    if typ is int and kind == "quniform" and not all(float(x).is_integer() for x in nums):
        raise SearchError(f"search: space: {where} of an integer takes integer lo, hi and q")
    if kind == "randint" or typ is int:
        nums = tuple(int(x) for x in nums)
    d = Dist(kind, nums)
    if kind == "quniform" and d.values()[0] > d.values()[1]:
        raise SearchError(f"search: space: {where}: no multiple of q between the bounds")
    return d

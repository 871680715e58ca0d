"""Run a grid's trials on Ray Tune, on this machine or a cluster, and resume it when relaunched.

Everything that can be checked is checked before a trial starts, and by a dry run
(checks.py): the grid (grid.py), storage reachable and writable, dataset present and large
enough for the splits, grid unchanged since the first launch, each trial's resources on some
node; a dry run on a machine that could not run the trials (examples/paper.yaml's GPUs on a
laptop) lists them and warns. A local instance listens on loopback only. Senders are pretrained
once per distinct sender in the driver and handed to trials as bytes. Each trial hands its
results to a list of sinks: a ParquetSink stores them, a TuneSink reports to Tune at
checkpoints and, between them, where the trial is (its iteration, every ``REPORT_S``; metrics
and results unchanged), and the grid's TensorBoard logger writes its events. The launch is
never silent for longer than ``progress.HEARTBEAT_S`` (README, "Watching a sweep"). Relaunching
restores the Tune experiment: finished trials are not rerun, unfinished and failed ones
continue from their last checkpoint (README, "What happens when things fail").
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import pyarrow.fs as pafs
import ray
from ray import tune
from ray._private import ray_constants

from sketchsweep.checks import (
    check_data,
    check_dataset,
    check_resources,
    check_storage,
    check_unchanged,
    cluster_resources,
    local_resources,
)
from sketchsweep.grid import Grid, GridError, load, sender_name
from sketchsweep.loggers import TUNE_LOGGERS, check_loggers, trial_loggers, tune_callbacks
from sketchsweep.progress import (
    Heartbeat,
    Progress,
    QuietTune,
    doing,
    resume_command,
    say,
    summarise,
)
from sketchsweep.runner import run_stored
from sketchsweep.search import escape
from sketchsweep.tuning import ResultFile, StopMarks, dry_points, tune_setup
from trainables.config import from_flat
from trainables.data import load_dataset
from trainables.errors import UserError
from trainables.results.columns import METRIC_COLUMNS, flat_trial_name
from trainables.results.files import is_uri, write_atomic
from trainables.results.sink import Sink
from trainables.results.storage import (
    KEEP_CHECKPOINTS,
    ParquetSink,
    join,
    read_parts,
    resolve,
)

# Tune's own files stay small: no CSV/TensorBoard loggers, and its result.json only of the
# reports with metrics (tuning.ResultFile): our Parquet has every row. A search's progress
# reports carry no metric, which Tune's strict check would refuse (search.py checks the name).
TUNE_ENV = {
    "TUNE_DISABLE_AUTO_CALLBACK_LOGGERS": "1",
    "TUNE_DISABLE_STRICT_METRIC_CHECKING": "1",
    "RAY_AIR_NEW_OUTPUT": "0",
    # Tune snapshots its state at every num_to_keep checkpoints of a trial, by design here.
    "TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S": "0",
}
LOOPBACK = "127.0.0.1"
LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
REPORT_S = 5.0
"""A trial tells the driver its iteration at least this often between checkpoints (a report
without a checkpoint or metrics), and at once when it starts or starts its test games."""
TUNE_MARKER = "checkpoint.json"
"""What a Tune checkpoint holds: {"iteration": i, "sha256": ...} of the state stored in the
experiment's checkpoints/ (sketchsweep.runner); Tune keeps its bookkeeping, not the state."""
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def launch(
    grid_path: str,
    address: str | None = None,
    storage: str | None = None,
    dry_run: bool = False,
    *,
    _run_trial: Callable | None = None,
) -> int:
    """Run (or resume) the grid in ``grid_path``; 0 if every trial finished, else 1. A line at
    least every ``progress.HEARTBEAT_S`` until the summary.

    ``_run_trial`` replaces trainables.loop.run_trial (tests)."""
    with Heartbeat() as hb:
        return _launch(hb, grid_path, address, storage, dry_run, _run_trial)


def _launch(
    hb: Heartbeat,
    grid_path: str,
    address: str | None,
    storage: str | None,
    dry_run: bool,
    _run_trial: Callable | None,
) -> int:
    hb.doing("checking the grid, its storage and its dataset", tell=False)
    grid = load(grid_path)
    trials = grid.trials()
    storage_arg, storage = storage, storage or grid.storage
    if not is_uri(storage):
        storage = os.path.abspath(os.path.expanduser(storage))
    exp_dir = join(storage, grid.name)
    check_storage(storage)
    try:
        check_loggers(grid.loggers, storage, exp_dir)
    except UserError as e:
        raise GridError(f"{grid.path}: {e}") from None
    check_unchanged(exp_dir, grid)
    try:
        check_dataset(grid.dataset_path)
        check_data(trials)
    except UserError as e:
        raise GridError(f"{grid.path}: {e}") from None
    if dry_run:
        return dry_run_resources(grid, trials, address)

    tmp = tempfile.mkdtemp(prefix="sks-ray-")
    saved_env = {
        k: os.environ.get(k) for k in [*TUNE_ENV, *LOOPBACK_ENV, "RAY_TMPDIR", "PYTHONPATH"]
    }
    try:
        os.environ.update(TUNE_ENV, RAY_TMPDIR=tmp)
        where = (
            f"joining the Ray cluster at {address}" if address else "starting a local Ray instance"
        )
        hb.doing(where)
        init_ray(address, tmp)
        check_resources(grid.resources, cluster_resources())
        warn_local_storage(storage)
        senders, sender_of = pretrain(grid.sender_trials())
        record_grid(exp_dir, grid, grid_path)
        hb.doing("starting Tune", tell=False)
        results = run_tuner(grid, trials, storage, exp_dir, senders, sender_of, _run_trial)
        hb.stop()  # the summary is the last thing said
        total = len(trials) * (grid.search.num_samples if grid.search else 1)
        return summarise(results, resume_command(grid_path, address, storage_arg), total)
    finally:
        ray.shutdown()
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        shutil.rmtree(tmp, ignore_errors=True)


def dry_run_resources(grid: Grid, trials: list, address: str | None) -> int:
    """The dry run's last check, the resources, then the trials: a cluster (``address``) that
    cannot hold a trial is an error; this machine, with a warning after the list, is not (a
    grid meant for a cluster is dry-run on a laptop)."""
    if address is not None:  # the cluster's nodes: join it, look, leave
        try:
            init_ray(address, None)
            check_resources(grid.resources, cluster_resources())
        finally:
            ray.shutdown()
        print_trials(grid, trials)
        return 0
    here = local_resources()
    try:
        check_resources(grid.resources, [here])
        problem = False
    except UserError:
        problem = True
    print_trials(grid, trials)
    if problem:
        res = grid.resources
        sys.stdout.flush()
        print(
            f"warning: this machine ({here['CPU']:g} CPUs, {here['GPU']:g} GPUs) cannot run "
            f"these trials (each asks {res['cpu']:g} cpu + {res['gpu']:g} gpu): launch them "
            "with --address on a cluster that can, or lower resources in the grid",
            file=sys.stderr,
            flush=True,
        )
    return 0


def print_trials(grid: Grid, trials: list) -> None:
    """The trials a launch runs (of a search: its points, as its random searcher draws them,
    or, for a searcher that draws from results, each point's trials to come)."""
    res = grid.resources
    flats = [c.to_flat() for c in trials]
    if grid.search is not None:
        flats = dry_points(grid.search, trials)
    s = grid.search
    what = "" if s is None else f" ({s.num_samples} points of a {s.algorithm} search)"
    print(
        f"{grid.name}: {len(flats)} trials{what}, preset {grid.preset}, dataset "
        f"{grid.dataset}, each {res['cpu']:g} cpu + {res['gpu']:g} gpu"
    )
    point = "" if s is None else " " + " ".join(f"{k:>10}" for k in s.space)
    print(f"  {'trial':<28} {'setting':<13} {'seed':>4} {'gamma':>6} {'iterations':>10}{point}")
    for f in flats:
        name = flat_trial_name(f) if s is None or f.get("searched") else "(drawn as results come)"
        values = "" if s is None else " " + " ".join(f"{_cell(f, k):>10}" for k in s.space)
        print(
            f"  {name:<28} {f['setting']:<13} {f['seed']:>4} {f['gamma']:>6g} "
            f"{f['iterations']:>10}{values}"
        )


def _cell(flat: dict, key: str) -> str:
    if not flat.get("searched"):
        return "?"
    v = flat[key]
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def record_grid(exp_dir: str, grid: Grid, grid_path: str) -> None:
    """grid.yaml (as given) and grid.json (normalised), at the first launch only."""
    fs, root = resolve(exp_dir)
    if fs.get_file_info(join(root, "grid.json")).type != pafs.FileType.NotFound:
        return
    with open(grid_path, "rb") as f:
        write_atomic(join(root, "grid.yaml"), f.read(), fs=fs)
    data = json.dumps(grid.normalised(), indent=1).encode()
    write_atomic(join(root, "grid.json"), data, fs=fs)


def init_ray(address: str | None, tmp: str | None) -> None:
    """Start a local Ray instance bound to loopback (``address`` None) or join a cluster."""
    if address is None:
        paths = [_ROOT, *filter(None, [os.environ.get("PYTHONPATH")])]
        os.environ["PYTHONPATH"] = os.pathsep.join(paths)  # workers import this project
        with loopback_only():
            ray.init(
                num_cpus=os.cpu_count(),
                _temp_dir=tmp,
                _node_ip_address=LOOPBACK,
                log_to_driver=False,
                logging_level=logging.WARNING,
                include_dashboard=False,
            )
        return
    try:
        ray.init(
            address=address,
            log_to_driver=address.startswith("ray://"),
            logging_level=logging.WARNING,
        )
    except ConnectionError as e:
        hint = ""
        if not os.environ.get("RAY_AUTH_MODE"):
            hint = " (a cluster with token authentication needs RAY_AUTH_MODE=token here)"
        raise UserError(f"cannot connect to the Ray cluster at {address}: {e}{hint}") from None


@contextlib.contextmanager
def loopback_only():
    """Ray's node address is this machine's loopback while inside, so that a local instance's
    servers (GCS, raylet, workers) listen on 127.0.0.1 only.

    ray.init replaces a loopback ``_node_ip_address`` by the address other machines reach
    unless Ray runs as on macOS and Windows, where local clusters stay on loopback:
    RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 (read when ray is imported; set here for Ray's
    processes, and in this process's Ray constants, which read it once)."""
    os.environ.update(LOOPBACK_ENV)
    before = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = before


def warn_local_storage(storage: str) -> None:
    if not is_uri(storage) and len([n for n in ray.nodes() if n.get("Alive")]) > 1:
        print(
            f"warning: storage {storage} is a local path on a multi-node cluster: every node "
            "must see it (NFS), else use s3:// or gs://",
            file=sys.stderr,
        )


def pretrain(trials: list) -> tuple[dict[str, bytes], dict[str, str]]:
    """Pretrained sender bytes by content hash, and each trial's hash: one lookup (pretraining
    on a cache miss) per distinct sender (``pretrain.sender_key``), in the driver, before any
    trial starts; it says which sender it gets, and waits for another process's pretraining of
    the same one aloud."""
    from trainables import pretrain as pt  # lazy: torch, kept off a dry run

    datasets: dict[Any, Any] = {}
    keys: dict[str, tuple[str, Any]] = {}
    for cfg in trials:
        where = (cfg.data, cfg.renderer.canvas_size)
        if where not in datasets:
            doing(f"loading the dataset {cfg.data.dataset}", tell=False)
            datasets[where] = load_dataset(cfg.data, size=cfg.renderer.canvas_size)
        keys[cfg.name] = (pt.sender_key(cfg.sender_spec, datasets[where]), where)
    senders: dict[str, bytes] = {}
    sender_of: dict[str, str] = {}
    by_key: dict[str, str] = {}
    for cfg in trials:
        key, where = keys[cfg.name]
        if key not in by_key:
            n = sum(k == key for k, _ in keys.values())
            many = f"{n} trials" if n > 1 else "1 trial"
            say(f"sender {key} for {many}: from the cache, else pretrained now")
            doing(f"pretraining sender {key}, its bar on stderr", tell=False)
            data = pt.pretrained_sender(cfg, progress=True, dataset=datasets[where], log=say)
            by_key[key] = hashlib.sha256(data).hexdigest()
            senders.setdefault(by_key[key], data)
        sender_of[cfg.name] = by_key[key]
    return senders, sender_of


def _scalars(row: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in row.items() if isinstance(v, (int, float, str, bool))}


def _finite(row: dict[str, Any]) -> dict[str, Any]:
    """A metrics row as a per-iteration report: its numbers, NaN (not measured) left out, and
    no ``start_iteration`` (what tells the progress table that it is no checkpoint)."""
    return {
        k: v
        for k, v in _scalars(row).items()
        if not (isinstance(v, float) and not math.isfinite(v))
    }


class TuneSink(Sink):
    """What Tune is told of a trial: its checkpoints (a marker naming the iteration; the state
    itself is stored in the experiment's checkpoints/ by the ParquetSink before this one in
    the trial's sinks), each checkpoint's report carrying ``start_iteration``, where this run
    of the trial began (for its speed).
    With ``every_row`` (the driver's W&B or MLflow loggers are on), every metrics row is
    reported too, just before the checkpoint that follows it, so Tune's callbacks see each
    iteration; without it, only the checkpoints are, and between them where the trial is
    (``progress``): its ``iteration`` (restored or 0) when it starts, before its test games,
    and at least every ``REPORT_S`` (no checkpoint, no metrics: nothing stored changes). With
    ``every_row`` those are left out, so that the loggers' steps stay the iterations.
    With ``search``, each validation is reported to the search's scheduler with its escape
    score, from the best ``val_acc`` so far, the rows stored before a resume (under
    ``exp_dir``, read, never written) included."""

    def __init__(
        self, exp_dir: str, trial: str, every_row: bool = False, search: bool = False
    ) -> None:
        self.exp_dir, self.trial, self.every_row = exp_dir, trial, every_row
        self.pending: list[dict[str, Any]] = []  # rows to report at the next checkpoint
        self.row: dict[str, Any] = {}  # the last metrics row handed over
        self.best = -math.inf  # the best val_acc so far (the search's escape)
        self.reported: dict[str, Any] = {}  # the last checkpoint's report
        self.start_iteration = 0
        self.doing: str | None = None  # what the last progress report said, and when
        self.told = -math.inf
        # A search's scheduler ranks each validation: the loop reports them (Sink).
        self.validation = self._validation if search else None

    def start(self, iteration: int, config: dict[str, Any]) -> None:
        self.start_iteration, self.pending = iteration, []
        if self.validation is not None:  # the rows before a resume, as the trial saw them
            stored = read_parts(self.exp_dir, trial=self.trial)
            its, val = stored["iteration"].to_pylist(), stored["val_acc"].to_pylist()
            before = [v for i, v in zip(its, val) if i <= iteration and v is not None and v == v]
            self.best = max(before, default=-math.inf)
        self.progress(iteration, "starting")

    def progress(self, iteration: int, doing: str) -> None:
        """Report ``doing`` at ``iteration`` if it is new or the last report is REPORT_S old."""
        now = time.monotonic()
        if self.every_row or (doing == self.doing and now - self.told < REPORT_S):
            return
        self.doing, self.told = doing, now
        tune.report(
            {"iteration": iteration, "start_iteration": self.start_iteration, "doing": doing}
        )

    def metrics(self, rows: list[dict[str, Any]]) -> None:
        if self.every_row:
            self.pending += rows
        for r in rows:
            val = r.get("val_acc", math.nan)
            self.best = max(self.best, val) if val == val else self.best
        self.row = rows[-1] if rows else self.row

    def _measured(self, iteration: int) -> dict[str, Any]:
        """A search's report of ``iteration``: the metrics measured then (and the escape score
        where validated), so that a scheduler sees each validation once."""
        row = _finite(self.row) if self.row.get("iteration") == iteration else {}
        if "val_acc" in row:
            row["escape"] = escape(self.best)
        return row

    def _validation(self, iteration: int, row: dict[str, Any]) -> None:
        """Report a validation to the search's scheduler, unless the checkpoint at this
        iteration has (every row up to it is stored: a stop here loses none)."""
        if self.reported.get("iteration") == iteration:
            return
        self.told = time.monotonic()
        report = {**self._measured(iteration), "start_iteration": self.start_iteration}
        tune.report({**report, "iteration": iteration})

    def checkpoint(self, state: bytes, iteration: int, last: dict[str, Any]) -> None:
        rows, self.pending = [r for r in self.pending if r["iteration"] < iteration], []
        for row in rows:
            tune.report(_finite(row))
        metrics = _scalars(last)
        if self.validation is not None:  # no metric of an earlier iteration again
            metrics = {k: v for k, v in metrics.items() if k not in METRIC_COLUMNS}
            metrics.update(self._measured(iteration))
        metrics["iteration"] = iteration
        metrics["start_iteration"] = self.start_iteration
        self.reported = metrics
        meta = {"iteration": iteration, "sha256": hashlib.sha256(state).hexdigest()}
        with tempfile.TemporaryDirectory(prefix="sks-ckpt-") as d:
            with open(os.path.join(d, TUNE_MARKER), "w") as f:
                json.dump(meta, f)
            tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(d))
        self.told = time.monotonic()


def train_trial(
    config: dict,
    exp_dir: str,
    senders: dict,
    sender_of: dict,
    run_trial: Callable | None = None,
    loggers: tuple[str, ...] = (),
) -> None:
    """The Tune function trainable: one trial through ``runner.run_stored`` (resumed from the
    experiment's own checkpoint, whatever Tune restored), its progress reported to Tune."""
    import torch  # lazy: torch, kept off a dry run

    cfg = from_flat(config["trial"])
    torch.set_num_threads(cfg.threads)
    name = cfg.name
    every_row = any(x in TUNE_LOGGERS for x in loggers)
    reports = TuneSink(exp_dir, name, every_row=every_row, search="point" in config)
    # Storage first: what Tune is told of (a checkpoint's state) is stored by then.
    sinks = [ParquetSink(exp_dir, name), reports, *trial_loggers(loggers, join(exp_dir, name))]
    sender = senders[sender_of[sender_name(cfg)]]
    summary = run_stored(cfg, exp_dir, sinks, sender, run_trial)
    tune.report({**reports.reported, **_scalars(summary or {})})


def _dirname(trial: Any) -> str:
    return flat_trial_name(trial.config["trial"])


@contextlib.contextmanager
def _quiet_tune():
    """Tune's chatty loggers filtered (sketchsweep.progress.QuietTune) while inside."""
    quiet = QuietTune()
    loggers = [logging.getLogger(name) for name in QuietTune.LOGGERS]
    for lg in loggers:
        lg.addFilter(quiet)
    try:
        yield
    finally:
        for lg in loggers:
            lg.removeFilter(quiet)


def _tuner(grid: Grid, trials: list, storage: str, exp_dir: str, trainable: Any) -> Any:
    """A new Tuner of the grid: its trials, or its search's (tuning.tune_setup)."""
    marks = [StopMarks()] if grid.search else []
    run_config = tune.RunConfig(
        name=grid.name,
        storage_path=storage,
        failure_config=tune.FailureConfig(max_failures=grid.max_failures),
        checkpoint_config=tune.CheckpointConfig(num_to_keep=KEEP_CHECKPOINTS),
        callbacks=[Progress(), ResultFile(), *marks,
                   *tune_callbacks(grid.loggers, grid.name, exp_dir)],  # fmt: skip
        verbose=0,
    )
    names = {"trial_dirname_creator": _dirname, "trial_name_creator": _dirname}
    if grid.search is None:
        space = {"trial": tune.grid_search([c.to_flat() for c in trials])}
        search: dict[str, Any] = {}
    else:
        search = tune_setup(grid.search, trials)
        space = search.pop("param_space")
    return tune.Tuner(
        trainable,
        param_space=space,
        tune_config=tune.TuneConfig(
            **names,
            **search,
            reuse_actors=True,  # a worker runs trial after trial: torch imported once
        ),
        run_config=run_config,
    )


def run_tuner(
    grid: Grid,
    trials: list,
    storage: str,
    exp_dir: str,
    senders: dict,
    sender_of: dict,
    run_trial: Callable | None,
) -> Any:
    with _quiet_tune():
        fn = tune.with_parameters(
            train_trial,
            exp_dir=exp_dir,
            senders=senders,
            sender_of=sender_of,
            run_trial=run_trial,
            loggers=grid.loggers,
        )
        trainable = tune.with_resources(fn, dict(grid.resources))
        if tune.Tuner.can_restore(exp_dir):
            say(f"resuming {exp_dir}: finished trials are kept, the others continue")
            tuner = tune.Tuner.restore(
                exp_dir, trainable, resume_unfinished=True, resume_errored=True
            )
        else:
            tuner = _tuner(grid, trials, storage, exp_dir, trainable)
        n = len(trials) * (grid.search.num_samples if grid.search else 1)
        say(f"running {n} trials of {grid.name} into {exp_dir}")
        return tuner.fit()

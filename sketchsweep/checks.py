"""What the commands check before they run, each check one function whichever command asks:
storage reachable and writable, a dataset present (and large enough, for a launch), a data
command's ``--set`` fields; for a launch (and its dry run) also the grid unchanged since the
first launch and each trial's resources on some node. Each failure is a UserError of one line
naming the problem and the fix; a value's own domain is ``trainables.config``'s to check.
"""

from __future__ import annotations

import dataclasses
import json
import os
import uuid
from typing import Any

import pyarrow.fs as pafs

from sketchsweep.grid import BUNDLED_DATASETS, Grid, GridError, dataset_path, diff
from trainables.config import DataConfig, field_names, unknown_fields
from trainables.data import SPLITS, load_dataset, test_games
from trainables.errors import UserError
from trainables.layouts import dataset_problem
from trainables.results.files import is_uri
from trainables.results.storage import join, resolve
from trainables.results.storage_error import bucket_missing, storage_error


def check_storage(storage: str) -> None:
    """Reach ``storage`` and write and delete a probe file there; a one-line UserError that
    says which of reaching it, the credentials, the bucket or writing failed."""
    remote, missing = is_uri(storage), False
    try:
        fs, root = resolve(storage)
        if remote:  # reach the endpoint with these credentials, then find the bucket
            fs.get_file_info(pafs.FileSelector(root, allow_not_found=True))
            bucket = fs.get_file_info(root.split("/", 1)[0])
            missing = bucket.type == pafs.FileType.NotFound
    except Exception as e:
        raise UserError(storage_error(storage, e, write=False)) from None
    if missing:
        raise UserError(f"storage {storage}: {bucket_missing(storage)}")
    try:
        _probe(fs, root)
    except Exception as e:
        raise UserError(storage_error(storage, e, write=True)) from None


def _probe(fs: pafs.FileSystem, root: str) -> None:
    """Write and delete a probe file under ``root``; local folders it had to create are
    removed again (a dry run leaves nothing behind)."""
    created = []
    if isinstance(fs, pafs.LocalFileSystem):
        d = root
        while not os.path.exists(d):
            created.append(d)
            d = os.path.dirname(d)
        fs.create_dir(root, recursive=True)
    probe = join(root, f".sketchsweep-probe-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    with fs.open_output_stream(probe) as out:
        out.write(b"ok")
    fs.delete_file(probe)
    for d in created:
        try:
            os.rmdir(d)
        except OSError:  # another writer has put something there since
            break


def check_dataset_uri(uri: str) -> None:
    """Reach a dataset in object storage and find files there (each node then mirrors it,
    ``trainables.mirror``); a one-line UserError naming what failed and the fix."""
    try:
        fs, root = resolve(uri.rstrip("/"))
        infos = fs.get_file_info(pafs.FileSelector(root, recursive=True, allow_not_found=True))
        local = isinstance(fs, pafs.LocalFileSystem)  # file://: no bucket
        bucket = None if local else fs.get_file_info(root.split("/", 1)[0])
    except Exception as e:
        raise UserError(storage_error(uri, e, write=False, what="dataset")) from None
    if bucket is not None and bucket.type == pafs.FileType.NotFound:
        raise UserError(f"dataset {uri}: {bucket_missing(uri)}")
    if not any(i.type == pafs.FileType.File for i in infos):
        raise UserError(f"dataset {uri} holds no files: upload the dataset folder there first")


def check_dataset(dataset: str) -> None:
    """The one check of a dataset every command makes before it reads one: a bundled name, a
    URI whose files can be reached (``check_dataset_uri``) or a folder (refused, as
    ``layouts.dataset_problem`` words it, by its absolute path: ``grid.dataset_path``)."""
    if not dataset:
        raise UserError("dataset is empty: set it to a folder, a URI or emoji40 (bundled)")
    if dataset in BUNDLED_DATASETS:
        return
    if is_uri(dataset):
        check_dataset_uri(dataset)
        return
    problem = dataset_problem(dataset_path(dataset))
    if problem:
        raise UserError(problem)


SPLIT_FIELDS = [f.name for f in dataclasses.fields(DataConfig) if f.name != "dataset"]
"""The data fields a data command's ``--set`` may change (its dataset is ``--dataset``)."""


def check_split_sets(sets: dict[str, Any]) -> None:
    """UserError unless every key of ``sets`` (``data`` or ``evaluate``'s ``--set``) is one
    of SPLIT_FIELDS; an unknown one is refused as ``trial --set`` refuses it."""
    for key in sets:
        if key == "dataset":
            raise UserError("--set dataset=...: give the dataset with --dataset")
        if key not in field_names():
            raise UserError(unknown_fields([key]))
        if key not in SPLIT_FIELDS:
            raise UserError(f"--set {key}: not a data field: use one of {', '.join(SPLIT_FIELDS)}")


def check_data(trials: list) -> None:
    """Load the dataset as the trials will (they share one data config) and plan its test
    games: a folder with too few classes or images is a UserError before Ray starts."""
    cfg = trials[0]
    ds = load_dataset(cfg.data, size=cfg.renderer.canvas_size)
    for split in SPLITS:
        test_games(ds, split)


def check_unchanged(exp_dir: str, grid: Grid) -> None:
    """Refuse to run a grid that differs from the one this experiment was started with."""
    fs, root = resolve(exp_dir)
    try:
        with fs.open_input_stream(join(root, "grid.json")) as f:
            old = json.loads(f.read())
    except FileNotFoundError:
        return
    changes = diff(old, grid.normalised())
    if changes:
        raise GridError(
            f"{grid.path}: the experiment {exp_dir} was started with a different "
            f"grid ({'; '.join(changes)}): restore its grid.yaml or use a new name"
        )


def local_resources() -> dict[str, float]:
    """What the local Ray instance of ``launch`` will have: every core, and the GPUs Ray's own
    detection finds (within CUDA_VISIBLE_DEVICES), found without starting Ray."""
    gpus = 0
    try:
        from ray._private import accelerators  # lazy: ray, kept off --help

        manager = accelerators.get_accelerator_manager_for_resource("GPU")
        gpus = manager.get_current_node_num_accelerators()
        visible = manager.get_current_process_visible_accelerator_ids()
        if visible is not None:
            gpus = min(gpus, len(visible))
    except Exception:  # no accelerator support in this Ray: no GPUs
        gpus = 0
    return {"CPU": float(os.cpu_count() or 1), "GPU": float(gpus)}


def cluster_resources() -> list[dict[str, float]]:
    """Resources of each node of the connected Ray cluster, alive or one the autoscaler may
    start."""
    import ray  # lazy: ray, kept off --help

    nodes = [n["Resources"] for n in ray.nodes() if n.get("Alive")]
    try:
        cfg = ray._private.state.state.get_cluster_config()
        groups = [dict(g.resources) for g in cfg.node_group_configs if g.max_count] if cfg else []
    except Exception:  # no autoscaler state on a local instance
        groups = []
    return nodes + groups


def check_resources(need: dict[str, float], candidates: list[dict[str, float]]) -> None:
    """UserError unless one of the ``candidates`` nodes fits one trial."""

    def fits(r: dict) -> bool:
        return r.get("CPU", 0) >= need["cpu"] and r.get("GPU", 0) >= need["gpu"]

    if any(fits(r) for r in candidates):
        return
    for key, unit in (("gpu", "GPU"), ("cpu", "CPU")):
        best = max((r.get(unit, 0) for r in candidates), default=0)
        if need[key] > best:
            raise UserError(
                f"no node has {need[key]:g} {unit}s; the cluster's largest node has "
                f"{best:g}: lower resources.{key} in the grid"
            )
    raise UserError(
        f"no node has both {need['cpu']:g} CPUs and {need['gpu']:g} GPUs: "
        "lower the grid's resources"
    )

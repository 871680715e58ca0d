"""What a launch checks before any trial starts (and a dry run checks too): storage reachable and
writable, dataset present and large enough, grid unchanged since the first launch, each trial's
resources on some node. Each failure is a UserError of one line naming the problem and the fix.
"""

from __future__ import annotations

import json
import os
import re
import uuid

import pyarrow.fs as pafs

from sketchsweep.grid import BUNDLED_DATASETS, Grid, GridError, diff
from sketchsweep.storage import join, resolve
from trainables.errors import UserError
from trainables.layouts import dataset_problem
from trainables.mirror import is_uri

_CODE = re.compile(r"AWS Error ([A-Z_]+)")
_DENIED = ("ACCESS_DENIED", "INVALID_ACCESS_KEY_ID", "SIGNATURE_DOES_NOT_MATCH", "FORBIDDEN")
_CREDENTIALS = (
    "set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY (or AWS_PROFILE) to a key that may use it"
)


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def storage_error(uri: str, e: BaseException, write: bool, what: str = "storage") -> str:
    """One line naming ``uri`` (results ``storage`` or a ``dataset``), what went wrong with it
    and the fix, from a pyarrow error met while reading (``write`` False) or writing it."""
    msg = _first_line(e)
    m = _CODE.search(msg)
    code = m.group(1) if m else ""
    if code == "NETWORK_CONNECTION" or "Could not connect" in msg or "resolve host" in msg:
        endpoint = os.environ.get("AWS_ENDPOINT_URL") or "the provider's default endpoint"
        return (
            f"{what} {uri}: cannot reach {endpoint}: start the server or fix AWS_ENDPOINT_URL "
            "(unset it for AWS itself)"
        )
    if code in ("NO_SUCH_BUCKET",) or re.search(r"Bucket '[^']*' not found", msg):
        return f"{what} {uri}: {_bucket_missing(uri)}"
    if code in _DENIED:
        if write:
            return (
                f"storage {uri} is read-only for these credentials ({code}): use a prefix "
                "they may write (s3:PutObject and s3:DeleteObject), or other credentials"
            )
        return f"{what} {uri}: the credentials were refused ({code}): {_CREDENTIALS}"
    if write:
        return f"{what} {uri} is not writable: {msg}: use a folder this user may write to"
    return f"{what} {uri} is not readable: {msg}: check the path and its permissions"


def _bucket_missing(uri: str) -> str:
    bucket = uri.split("://", 1)[1].split("/", 1)[0]
    return f"bucket {bucket} does not exist: create it or fix the bucket's name in the URI"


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
        raise UserError(f"storage {storage}: {_bucket_missing(storage)}")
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
        raise UserError(f"dataset {uri}: {_bucket_missing(uri)}")
    if not any(i.type == pafs.FileType.File for i in infos):
        raise UserError(f"dataset {uri} holds no files: upload the dataset folder there first")


def check_dataset(grid: Grid) -> None:
    path = grid.dataset_path
    if path in BUNDLED_DATASETS:
        return
    if is_uri(path):
        check_dataset_uri(path)
        return
    problem = dataset_problem(path)
    if problem:
        raise GridError(f"{grid.path}: {problem}")


def check_data(trials: list) -> None:
    """Load the dataset as the trials will (they share one data config) and plan its test
    games: a folder with too few classes or images is a UserError before Ray starts."""
    from trainables.data import SPLITS, load_dataset, test_games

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
        from ray._private import accelerators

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
    import ray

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

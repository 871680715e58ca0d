"""Opt-in loggers of a sweep (grid.yaml ``loggers: [tensorboard, wandb, mlflow]``), beside the
Parquet results.

TensorBoard runs in the trial's worker, one of the trial's sinks (``trial_loggers``): it gets
every metrics row, test result and recorded game the trial hands to storage too. It writes,
under ``<experiment>/<trial>/tensorboard/``, one scalar per metrics column and iteration, the
test accuracies at evaluation points, and a few games as image strips (the canvas after each
step). A resumed trial drops its events after its checkpoint (purge_step),
as storage drops its rows.

W&B and MLflow are Ray Tune's own callbacks, in the driver (``tune_callbacks``). With either
on, a trial reports every metrics row to Tune (``launch.TuneSink``), so they get a point per
iteration, keyed by Tune's ``training_iteration`` and carrying the trial's ``iteration``.
W&B runs offline (a run folder under the experiment) unless ``WANDB_API_KEY`` or
``WANDB_MODE`` says otherwise; MLflow writes a local file store under the experiment unless
``MLFLOW_TRACKING_URI`` names another store or a server.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from trainables.errors import UserError
from trainables.results.columns import METRIC_COLUMNS
from trainables.results.files import is_uri
from trainables.results.sink import Sink

LOGGERS = ("tensorboard", "wandb", "mlflow")
TUNE_LOGGERS = ("wandb", "mlflow")
"""The loggers that are Tune callbacks in the driver (the others run in the trials)."""
MLFLOW_PROBE_S = 5
"""How long the launch check waits for an MLflow server before it refuses the grid."""
STRIPS = 3
"""Games of the seen split drawn as image strips at each evaluation point."""


def check_loggers(loggers: tuple[str, ...], storage: str, exp_dir: str = "") -> None:
    """A UserError naming the fix unless every logger can run with ``storage`` (the grid's;
    ``exp_dir``: the experiment's folder or URI in it)."""
    for name in TUNE_LOGGERS:  # each is its package's name, and the extra that installs it
        if name in loggers:
            try:
                __import__(name)
            except ImportError:
                raise UserError(
                    f"loggers: {name} needs the {name} package: pip install 'sketchsweep[{name}]'"
                ) from None
    if "mlflow" in loggers:
        _check_mlflow(mlflow_uri(exp_dir or storage))
    if "tensorboard" in loggers:
        try:
            import tensorboardX  # noqa: F401  (optional: only the tensorboard logger)
        except ImportError:
            raise UserError(
                "loggers: tensorboard needs tensorboardX: pip install tensorboardX"
            ) from None
        if is_uri(storage):
            raise UserError(
                f"loggers: tensorboard writes local event files, not to {storage}: use a local "
                "or NFS storage, or remove tensorboard from loggers"
            )


def local_folder(exp_dir: str) -> str:
    """Where the driver's loggers write files: the experiment's folder when it is local, else
    the working directory (W&B's and MLflow's own default)."""
    return os.getcwd() if is_uri(exp_dir) else os.path.abspath(exp_dir)


def mlflow_uri(exp_dir: str) -> str:
    """``MLFLOW_TRACKING_URI``, else a file store ``mlruns/`` beside the experiment's results."""
    return os.environ.get("MLFLOW_TRACKING_URI") or Path(local_folder(exp_dir), "mlruns").as_uri()


def wandb_mode() -> str:
    """``WANDB_MODE`` if set, else online with an API key and offline without one."""
    return os.environ.get("WANDB_MODE") or (
        "online" if os.environ.get("WANDB_API_KEY") else "offline"
    )


def _check_mlflow(uri: str) -> None:
    scheme = uri.split(":", 1)[0] if ":" in uri else "file"
    if scheme in ("http", "https"):
        import urllib.request

        try:
            urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=MLFLOW_PROBE_S).close()
        except OSError as e:
            raise UserError(
                f"loggers: mlflow cannot reach {uri} ({_reason(e)}): start the server or fix "
                "MLFLOW_TRACKING_URI"
            ) from None
    elif scheme == "file":
        folder = Path(uri.removeprefix("file://") if uri.startswith("file://") else uri)
        parent = next((p for p in [folder, *folder.parents] if p.exists()), folder)
        if not os.access(parent, os.W_OK):
            raise UserError(
                f"loggers: mlflow cannot write its file store {folder}: set MLFLOW_TRACKING_URI "
                "to a writable folder or a server"
            )
    elif scheme not in ("sqlite", "postgresql", "mysql", "databricks"):
        raise UserError(
            f"loggers: mlflow tracking URI {uri!r} is not one MLflow knows: use a folder, "
            "file://, sqlite:///, http(s):// or databricks"
        )


def _reason(e: BaseException) -> str:
    return str(getattr(e, "reason", "") or e).strip().splitlines()[0]


def tune_callbacks(loggers: tuple[str, ...], name: str, exp_dir: str) -> list:
    """Ray Tune's W&B and MLflow callbacks for the grid ``name`` (the W&B project and the
    MLflow experiment), their files under ``local_folder(exp_dir)``."""
    callbacks: list = []
    if "wandb" in loggers:
        os.environ.setdefault("WANDB_SILENT", "true")
        mode = os.environ["WANDB_MODE"] = wandb_mode()  # else Tune's callback asks for a key
        callbacks.append(
            _wandb_callback()(
                project=os.environ.get("WANDB_PROJECT") or name,
                dir=local_folder(exp_dir),
                mode=mode,
                excludes=["start_iteration"],
            )
        )
    if "mlflow" in loggers:
        from ray.air.integrations.mlflow import MLflowLoggerCallback  # lazy: ray, off --help

        uri = mlflow_uri(exp_dir)
        if uri.startswith("file:"):  # MLflow 3 keeps its file store only on request
            os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
        callbacks.append(MLflowLoggerCallback(tracking_uri=uri, experiment_name=name))
    return callbacks


def _wandb_callback() -> type:
    """Tune's WandbLoggerCallback, whose logging actor also waits for W&B's own service to
    write the run out (``wandb.teardown``) before Tune kills the actor: with wandb 0.31,
    ``finish`` returns first, and the last trial's offline run file was left empty."""
    from ray.air.integrations.wandb import WandbLoggerCallback, _WandbLoggingActor  # lazy: ray

    class _Actor(_WandbLoggingActor):
        def run(self) -> None:
            try:
                super().run()
            finally:
                self._wandb.teardown()

    class Callback(WandbLoggerCallback):
        _logger_actor_cls = _Actor

    return Callback


def _decode(png: bytes) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)


def strip(row: dict[str, Any]) -> np.ndarray:
    """uint8 [H, steps * (W + 2) - 2]: a recorded game's canvases side by side, grey gaps."""
    canvases = [_decode(c) for c in row["canvases"]]
    h = canvases[0].shape[0]
    gap = np.full((h, 2), 128, np.uint8)
    parts = [p for c in canvases for p in (c, gap)][:-1]
    return np.concatenate(parts, axis=1)


class TensorBoard(Sink):
    """A trial's sink writing event files under ``folder`` (tensorboardX); steps are the
    trial's iterations."""

    def __init__(self, folder: str) -> None:
        self.folder = folder
        self.writer: Any = None

    def start(self, iteration: int, config: dict) -> None:
        from tensorboardX import SummaryWriter  # optional: only the tensorboard logger

        self.close()
        # purge_step: events at or after it, from a run that died after its checkpoint, go.
        # The file name holds the second it was made; a suffix in nanoseconds keeps a retry
        # within that second from overwriting the earlier file, and sorts after it.
        self.writer = SummaryWriter(
            self.folder,
            purge_step=iteration + 1 if iteration else None,
            filename_suffix=f".{time.time_ns()}",
        )

    def metrics(self, rows: list[dict[str, Any]]) -> None:
        for r in rows:
            for col in METRIC_COLUMNS:
                v = r.get(col)
                if isinstance(v, (int, float)) and math.isfinite(v):
                    self.writer.add_scalar(col, v, int(r["iteration"]))
        self.writer.flush()

    def evals(self, rows: list[dict[str, Any]]) -> None:
        for r in rows:
            for col in ("acc", "steps"):
                self.writer.add_scalar(f"test/{r['split']}_{col}", r[col], int(r["iteration"]))
        self.writer.flush()

    def games(self, iteration: int, rows: list[dict[str, Any]]) -> None:
        seen = [r for r in rows if r["split"] == "seen"][:STRIPS]
        for r in seen:
            tag = f"games/seen_{r['game']}_{r['class_name']}"
            self.writer.add_image(tag, strip(r), iteration, dataformats="HW")
        self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None


def trial_loggers(loggers: tuple[str, ...], trial_dir: str) -> list[Sink]:
    """The sinks of the grid's ``loggers`` that run in a trial's worker (TensorBoard, under
    ``<trial_dir>/tensorboard/``); W&B and MLflow are the driver's (``tune_callbacks``)."""
    if "tensorboard" in loggers:
        return [TensorBoard(os.path.join(trial_dir, "tensorboard"))]
    return []

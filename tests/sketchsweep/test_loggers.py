"""Opt-in loggers: refused with one line before any trial when they cannot run; TensorBoard's
event files, read back record by record, hold game strips and survive a resume (a sweep's
event files, a scalar for every iteration: test_launch.test_real_trials_on_local_ray); W&B's
offline run files and MLflow's file store, read back, hold every iteration of every trial."""

from __future__ import annotations

import sys

import cv2
import numpy as np
import pytest
from tb_events import read_events
from tensorboardX.proto import event_pb2

from sketchsweep import launch as launch_mod
from sketchsweep.cli import main
from sketchsweep.loggers import TensorBoard


@pytest.mark.parametrize(
    "loggers, storage, says",
    [
        (["tensorboard", "comet"], None, "loggers: unknown logger 'comet': use tensorboard, wandb"),
        ("tensorboard", None, "loggers must be a list like [tensorboard]"),
        (["tensorboard"], "s3://bucket/x", "tensorboard writes local event files, not to s3://"),
    ],
)
def test_bad_loggers_are_one_line_exit_2(
    write_grid, tmp_path, capsys, monkeypatch, loggers, storage, says
):
    monkeypatch.setattr(launch_mod, "check_storage", lambda s: None)  # s3:// is not probed
    path = write_grid(loggers=loggers, storage=storage or str(tmp_path / "results"))
    assert main(["launch", str(path)]) == 2
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1, err
    assert not (tmp_path / "results" / "g").exists()


def _png(img: np.ndarray) -> bytes:
    return cv2.imencode(".png", img)[1].tobytes()


def test_tensorboard_game_strips_and_resume(tmp_path):
    """Game strips as images at an evaluation point; a resume at 4 purges events after 4."""
    canv = [np.full((8, 8), 60 * k, np.uint8) for k in range(1, 4)]
    rows = [
        {"split": s, "game": g, "class_name": f"c{g}", "canvases": [_png(c) for c in canv[:n]]}
        for s, g, n in (("seen", 0, 3), ("seen", 1, 1), ("unseen_class", 0, 2))
    ]
    tb = TensorBoard(str(tmp_path))
    tb.start(0, {})
    tb.metrics([{"iteration": i, "train_acc": i / 10} for i in range(1, 7)])
    tb.games(6, rows)
    tb.close()
    tb.start(4, {})  # resumed from the checkpoint at 4
    tb.metrics([{"iteration": i, "train_acc": 1.0} for i in (5, 6)])
    tb.close()
    events = read_events(tmp_path)
    images = {v.tag: v.image for e in events for v in e.summary.value if v.HasField("image")}
    assert sorted(images) == ["games/seen_0_c0", "games/seen_1_c1"]
    strip = images["games/seen_0_c0"]
    assert (strip.height, strip.width) == (8, 3 * 8 + 2 * 2)
    pixels = cv2.imdecode(np.frombuffer(strip.encoded_image_string, np.uint8), 0)
    assert pixels[0, 0] == 60 and pixels[0, 8] == 128 and pixels[0, -1] == 180
    # the second run purged steps >= 5 of the first: a reader keeps the new values
    purges = [e.step for e in events if e.session_log.status == event_pb2.SessionLog.START]
    assert 5 in purges
    last = {}
    for e in events:
        if e.session_log.status == event_pb2.SessionLog.START:
            last = {k: v for k, v in last.items() if k < e.step}
        for v in e.summary.value:
            if v.tag == "train_acc":
                last[e.step] = v.simple_value
    assert last == pytest.approx({1: 0.1, 2: 0.2, 3: 0.3, 4: 0.4, 5: 1.0, 6: 1.0})


def _no_tune_logger_env(monkeypatch) -> None:
    """None of the loggers' variables set, and any that the launch sets undone afterwards."""
    for var in (
        "WANDB_API_KEY",
        "WANDB_MODE",
        "WANDB_PROJECT",
        "WANDB_DIR",
        "WANDB_SILENT",
        "MLFLOW_TRACKING_URI",
        "MLFLOW_ALLOW_FILE_STORE",
    ):
        monkeypatch.setenv(var, "")
        monkeypatch.delenv(var)


@pytest.mark.parametrize(
    "logger, setup, says",
    [
        (
            "wandb",
            "no-package",
            "loggers: wandb needs the wandb package: pip install 'sketchsweep[wandb]'",
        ),
        (
            "mlflow",
            "no-package",
            "loggers: mlflow needs the mlflow package: pip install 'sketchsweep[mlflow]'",
        ),
        ("mlflow", "unreachable", "loggers: mlflow cannot reach http://127.0.0.1:"),
        ("mlflow", "bad-uri", "loggers: mlflow tracking URI 'nosuch://x' is not one MLflow knows"),
    ],
)
def test_tune_loggers_that_cannot_run_are_one_line(
    write_grid, tmp_path, capsys, monkeypatch, logger, setup, says
):
    from s3_server import free_port

    _no_tune_logger_env(monkeypatch)
    if setup == "no-package":
        monkeypatch.setitem(sys.modules, logger, None)  # import fails as if not installed
    elif setup == "unreachable":
        monkeypatch.setenv("MLFLOW_TRACKING_URI", f"http://127.0.0.1:{free_port()}")
    else:
        monkeypatch.setenv("MLFLOW_TRACKING_URI", "nosuch://x")
    path = write_grid(loggers=[logger])
    for args in (["--dry-run"], []):
        assert main(["launch", str(path), *args]) == 2
        err = capsys.readouterr().err
        assert says in err and err.count("\n") == 1, err
    assert not (tmp_path / "results" / "g").exists()


@pytest.mark.slow
def test_wandb_and_mlflow_hold_every_iteration_of_every_trial(
    fake_launch, write_grid, tmp_path, monkeypatch
):
    """Fake trials (each fails once at iteration 5 and resumes from its checkpoint at 4) with
    W&B offline and MLflow's file store: both read back one point per iteration and trial."""
    from mlflow.tracking import MlflowClient
    from sketchsweep_fakes import FAKE, TINY
    from wandb_records import history, run_name

    _no_tune_logger_env(monkeypatch)
    path = write_grid(seeds=[0, 1], loggers=["wandb", "mlflow"], overrides={**TINY, **FAKE})
    assert fake_launch(path) == 0
    exp = tmp_path / "results" / "g"
    trials = {"complete_s0_g0.85", "complete_s1_g0.85"}

    runs = sorted((exp / "wandb").glob("offline-run-*"))
    assert {run_name(r) for r in runs} == trials, runs
    for run in runs:
        rows = history(run)
        its = [r["iteration"] for r in rows if "train_acc" in r]
        assert its[:6] == [1, 2, 3, 4, 5, 6], its  # then the final report of the trial
        assert all(r["train_acc"] == 0.5 for r in rows if "train_acc" in r)
        vals = {r["iteration"]: r["val_acc"] for r in rows if "val_acc" in r}
        assert vals == {2: 0.4, 4: 0.4, 6: 0.4}  # measured every 2: none made up between
        assert [r["_step"] for r in rows][:6] == its[:6]  # Tune's step is the iteration

    client = MlflowClient(tracking_uri=(exp / "mlruns").as_uri())
    experiment = client.get_experiment_by_name("g")
    found = client.search_runs([experiment.experiment_id])
    assert {r.info.run_name for r in found} == trials
    for r in found:
        points = client.get_metric_history(r.info.run_id, "train_acc")
        assert sorted({p.step for p in points}) == [1, 2, 3, 4, 5, 6, 7], points
        seen = {p.step: p.value for p in client.get_metric_history(r.info.run_id, "iteration")}
        assert {k: v for k, v in seen.items() if k <= 6} == {i: float(i) for i in range(1, 7)}
        assert r.info.status == "FINISHED"

"""Opt-in loggers: refused with one line before any trial when they cannot run; TensorBoard's
event files, read back record by record, hold game strips and survive a resume. (A sweep's
event files, a scalar for every iteration: test_launch.test_real_trials_on_local_ray.)"""

from __future__ import annotations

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
        (["tensorboard", "wandb"], None, "loggers: unknown logger 'wandb': use tensorboard"),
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
    tb = TensorBoard(str(tmp_path), 0)
    tb.metrics([{"iteration": i, "train_acc": i / 10} for i in range(1, 7)])
    tb.games(6, rows)
    tb.close()
    tb = TensorBoard(str(tmp_path), 4)  # resumed from the checkpoint at 4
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

"""Fixtures of the launcher tests: a toy class-folder dataset, tiny configs, grid files, and
launch() with the fake run_trial."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import ray.cloudpickle
import sketchsweep_fakes as fakes
import yaml
from sketchsweep_fakes import TINY

from sketchsweep import launch as launch_mod
from sketchsweep.grid import trial_name


@pytest.fixture(scope="session")
def toy_dataset(tmp_path_factory) -> Path:
    """Six class folders of four 32 px pictures (a coloured square or disc on white)."""
    root = tmp_path_factory.mktemp("toy")
    for k in range(6):
        for i in range(4):
            rng = np.random.default_rng(100 * k + i)
            img = np.full((32, 32, 3), 255, np.uint8)
            colour = tuple(int(c) for c in rng.integers(0, 160, 3))
            c = (int(rng.integers(10, 22)), int(rng.integers(10, 22)))
            if k % 2:
                cv2.circle(img, c, 7, colour, -1)
            else:
                cv2.rectangle(img, (c[0] - 6, c[1] - 6), (c[0] + 6, c[1] + 6), colour, -1)
            (root / f"class{k}").mkdir(exist_ok=True)
            assert cv2.imwrite(str(root / f"class{k}" / f"img{i}.png"), img)
    return root


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    """Pretrained senders and test games go to a cache of this test session."""
    monkeypatch.setenv("SKETCHSWEEP_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))


@pytest.fixture
def write_grid(tmp_path):
    """write_grid(**keys) -> path of a grid file (defaults: a valid tiny grid)."""

    def write(text: str | None = None, **keys) -> Path:
        path = tmp_path / "grid.yaml"
        if text is None:
            grid = {
                "name": "g",
                "storage": str(tmp_path / "results"),
                "settings": ["complete"],
                "seeds": [0],
                "overrides": dict(TINY),
                "resources": {"cpu": 1, "gpu": 0},
            }
            grid.update(keys)
            text = yaml.safe_dump({k: v for k, v in grid.items() if v is not None})
        path.write_text(text)
        return path

    return write


@pytest.fixture
def fake_launch(monkeypatch, tmp_path):
    """launch() with the fake run_trial (pickled by value into the workers), no pretraining
    and no dataset check (the fake trials read no data)."""
    ray.cloudpickle.register_pickle_by_value(fakes)
    monkeypatch.setattr(launch_mod, "check_data", lambda trials: None)
    monkeypatch.setenv("FAKE_FAIL_DIR", str(tmp_path / "failed"))
    monkeypatch.setenv("FAKE_FAIL_AT", "5")
    (tmp_path / "failed").mkdir()
    monkeypatch.setattr(
        launch_mod, "pretrain", lambda trials: ({"x": b""}, {trial_name(c): "x" for c in trials})
    )

    def run(path) -> int:
        return launch_mod.launch(str(path), _run_trial=fakes.run_trial)

    yield run
    ray.cloudpickle.unregister_pickle_by_value(fakes)

"""Fixtures of the launcher tests: a toy class-folder dataset, tiny configs, grid files, and
launch() with the fake run_trial, an S3 server (moto) on loopback."""

from __future__ import annotations

import uuid
from pathlib import Path

import cv2
import numpy as np
import pytest
import ray.cloudpickle
import sketchsweep_fakes as fakes
import yaml
from s3_server import MotoServer
from sketchsweep_fakes import TINY

from sketchsweep import launch as launch_mod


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
    monkeypatch.setattr(launch_mod, "pretrain", fakes.no_pretrain)

    def run(path) -> int:
        return launch_mod.launch(str(path), _run_trial=fakes.run_trial)

    yield run
    ray.cloudpickle.unregister_pickle_by_value(fakes)


@pytest.fixture(scope="session")
def moto_server(tmp_path_factory):
    """moto's standalone S3 server on 127.0.0.1 at a free port for this test session: its
    endpoint URL. Only the process started here is stopped."""
    server = MotoServer(tmp_path_factory.mktemp("moto") / "moto.log")
    try:
        yield server.start()
    finally:
        server.stop()


@pytest.fixture
def s3(moto_server, monkeypatch) -> str:
    """A fresh bucket on the moto server, with AWS_ENDPOINT_URL and credentials set for this
    test: its ``s3://bucket`` URI."""
    import boto3

    for var in ("AWS_PROFILE", "AWS_SESSION_TOKEN", "AWS_ENDPOINT_URL_S3", "AWS_CONFIG_FILE"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("AWS_ENDPOINT_URL", moto_server)
    monkeypatch.setenv("AWS_ACCESS_KEY_ID", "testing")
    monkeypatch.setenv("AWS_SECRET_ACCESS_KEY", "testing")
    monkeypatch.setenv("AWS_DEFAULT_REGION", "us-east-1")
    monkeypatch.setenv("AWS_EC2_METADATA_DISABLED", "true")
    bucket = f"sks-{uuid.uuid4().hex[:10]}"
    boto3.client("s3", endpoint_url=moto_server).create_bucket(Bucket=bucket)
    return f"s3://{bucket}"

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from toydata import make_toy_dataset  # noqa: E402


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    """Every test writes caches (pretrained senders, test games) under one session temp dir."""
    monkeypatch.setenv("SKETCHSWEEP_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))


@pytest.fixture(scope="session")
def toy_dataset(tmp_path_factory) -> Path:
    return make_toy_dataset(tmp_path_factory.mktemp("toy"))


@pytest.fixture(autouse=True)
def _torch_threads():
    """Every test starts at the machine's default torch thread count: an in-process trial
    sets its own (``threads``, 1) and would otherwise leave every later test at 1 thread,
    hiding any result that depends on the count (tests/trainables/test_threads.py)."""
    import torch

    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)

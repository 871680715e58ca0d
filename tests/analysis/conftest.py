"""Fixtures of the analysis tests: a hand-made experiment folder (see analysis_fakes.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from analysis_fakes import make_experiment


@pytest.fixture
def experiment(tmp_path: Path) -> Path:
    return make_experiment(tmp_path / "exp")

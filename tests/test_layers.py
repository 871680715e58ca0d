"""The import contracts of pyproject.toml (docs/architecture.md, "The packages and their
imports") hold for this tree, and an import that breaks one fails the suite: ``lint-imports``
on this tree, and on a copy of it with an import against each contract."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sketchsweep", "analysis", "trainables")
BREAKS = {  # module of the copy -> a line that breaks one contract each
    "trainables/loop.py": "import analysis.load",  # floors: trainables imports analysis
    "trainables/results/storage.py": "import trainables.config",  # results: the science
    "analysis/report.py": "import ray",  # no-ray
    "sketchsweep/fmt.py": "import sketchsweep.progress",  # acyclic: progress imports fmt
}


def lint_imports(root: Path) -> subprocess.CompletedProcess:
    """``lint-imports`` of this environment run on ``root`` (its pyproject.toml and packages)."""
    exe = Path(sys.executable).with_name("lint-imports")
    if not exe.exists():
        pytest.fail(f"no {exe}: pip install -e '.[test]' (import-linter)")
    env = {**os.environ, "PYTHONPATH": str(root), "COLUMNS": "200"}
    cmd = [str(exe), "--no-cache", str(root / "pyproject.toml")]
    return subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=300)


def test_the_import_contracts_hold():
    run = lint_imports(ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "0 broken" in run.stdout


def _python_only(folder: str, names: list[str]) -> list[str]:
    """What copytree leaves out: every file but the modules, and the bytecode."""
    kept = [n for n in names if n.endswith(".py") or Path(folder, n).is_dir()]
    return [n for n in names if n not in kept or n == "__pycache__"]


def test_an_import_against_each_contract_breaks_it(tmp_path):
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    for p in PACKAGES:
        shutil.copytree(ROOT / p, tmp_path / p, ignore=_python_only)
    for module, line in BREAKS.items():
        with open(tmp_path / module, "a") as f:
            f.write(f"\n{line}\n")
    run = lint_imports(tmp_path)
    assert run.returncode == 1, run.stdout + run.stderr
    assert "Contracts: 0 kept, 4 broken." in run.stdout, run.stdout
    culprits = (
        "trainables.loop -> analysis.load",
        "trainables.results.storage -> trainables.config",
        "analysis.report -> ray",
    )
    for culprit in culprits:
        assert culprit in run.stdout, run.stdout

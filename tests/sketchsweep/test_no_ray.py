"""The commands that run without Ray never import it: ``trial``, ``data``, ``ceiling``,
``bench``, ``evaluate`` and ``analyze``, each run in one fresh interpreter, in turn, with
``sys.modules`` read after each."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from sketchsweep_fakes import TINY

SCRIPT = """
import json, sys
from sketchsweep.cli import main
seen = {}
for name, argv in json.loads(sys.argv[1]):
    rc = main(argv)
    seen[name] = [rc, any(m == "ray" or m.startswith("ray.") for m in sys.modules)]
print("RESULT " + json.dumps(seen))
"""


@pytest.mark.slow
def test_commands_without_ray_never_import_it(tmp_path, toy_dataset):
    sets = [a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]
    data = ["--dataset", str(toy_dataset)]
    splits = [a for k in ("train_classes", "unseen_classes", "seen_per_class",
                          "unseen_per_class", "unseen_class_per_class")
              for a in ("--set", f"{k}={TINY[k]}")]
    out = str(tmp_path / "exp")
    commands = [
        ("trial", ["trial", "--setting", "complete", "--seed", "0", "--gamma", "0.85",
                   *data, *sets, "--out", out]),
        ("data info", ["data", "info", *data, *splits]),
        ("data sheet", ["data", "sheet", *data, *splits, "--out", str(tmp_path / "sheet.png")]),
        ("ceiling", ["ceiling", "--updates", "2", *data, *sets]),
        ("bench", ["bench", "--device", "cpu", "--repeats", "1", "--scale-batches", "",
                   "--scale-canvases", "", *sets]),
        ("evaluate", ["evaluate", out, "--out", str(tmp_path / "ev")]),
        ("evaluate --cross", ["evaluate", out, "--cross", "--out", str(tmp_path / "ev")]),
        ("evaluate --newcomer", ["evaluate", out, "--newcomer", "--updates", "2",
                                 "--out", str(tmp_path / "ev")]),
        ("analyze", ["analyze", out, "--out", str(tmp_path / "analysis"),
                     "--evaluations", str(tmp_path / "ev")]),
    ]
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(commands)],
        capture_output=True, text=True, timeout=900, cwd=Path(__file__).parents[2],
    )
    line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
    assert line, proc.stdout[-2000:] + proc.stderr[-2000:]
    seen = json.loads(line[0][len("RESULT "):])
    for name, _ in commands:
        rc, ray = seen[name]
        assert rc == 0, (name, proc.stderr[-2000:])
        assert not ray, f"{name} imported ray"

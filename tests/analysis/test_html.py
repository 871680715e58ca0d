"""report.html: self-contained, every figure and table of report.md, and a game viewer that a
real browser (headless Chromium) runs: images decode, the chosen trial's games are shown, the
slider's point changes the canvases, and a screenshot is not blank."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from analysis_fakes import GAMES_PER_SPLIT, fake_images, fake_vectors, make_experiment

from analysis import cli
from analysis.conventions import pixel_features

HOOKS = {"features_fn": pixel_features, "vectors_fn": fake_vectors, "images_fn": fake_images}
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    """report.html of a fake sweep: 2 settings x 2 seeds, games recorded at 20 and 40."""
    root = tmp_path_factory.mktemp("html")
    exp = make_experiment(
        root / "exp", keys=(("complete", 0.85), ("max-step", 0.85)), seeds=(0, 1), games=True
    )
    assert cli.main([str(exp), "--out", str(root / "out")], **HOOKS) == 0
    return root / "out" / "report.html"


def test_page_is_self_contained_and_holds_the_whole_report(report):
    page = report.read_text()
    md = (report.parent / "report.md").read_text()
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page)  # nothing from a network
    assert "<link" not in page and "@import" not in page
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert len(figures) >= 8 and page.count('<img class="figure" src="data:image/png;base64,') == (
        len(figures)
    )
    tables = [ln for ln in md.splitlines() if ln.startswith("|---")]
    assert page.count("<table>") == len(tables) >= 3
    rows = [ln for ln in md.splitlines() if ln.startswith("| ") and not ln.startswith("| setting")]
    assert len(rows) >= 6
    for ln in rows:  # every row of every table, cell by cell (Table 1's numbers among them)
        cells = [c.strip() for c in ln.strip("|").split("|")]
        assert "<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>" in page, ln


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("Chromium not found: install Debian's chromium package to run this test")
    return exe


def browse(url: str, tmp: Path, *args: str) -> str:
    """Chromium's output (--dump-dom: the DOM after the scripts ran) for ``url``; the browser
    and its helpers run in their own session, killed if they outlive the timeout."""
    profile = tmp / f"profile-{len(list(tmp.glob('profile-*')))}"
    cmd = [_chromium(), *FLAGS, f"--user-data-dir={profile}", "--virtual-time-budget=5000"]
    proc = subprocess.Popen(
        [*cmd, *args, url],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        text=True,
    )
    try:
        out, _ = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 0, out[-2000:]
    return out


def status(dom: str) -> dict[str, str]:
    m = re.search(r'<div id="status"([^>]*)>', dom)
    assert m, dom[-2000:]
    return dict(re.findall(r'data-([a-z]+)="([^"]*)"', m[1]))


def canvases(dom: str) -> list[str]:
    """The canvases of the first panel (the chosen trial), in order."""
    first = dom.split('<div class="panel"')[1]
    return re.findall(r'<img src="(data:image/png;base64,[^"]+)" class="canvas drawing"', first)


def test_viewer_in_headless_chromium(report, tmp_path):
    url = report.as_uri()
    view = "trial=complete_s1_g0.85&split=seen"
    dom0 = browse(f"{url}#{view}&point=0", tmp_path, "--dump-dom")
    s0 = status(dom0)
    n = int(s0["images"])
    assert n > 20 and s0["decoded"] == str(n), s0  # figures and the viewer's: every one
    assert s0["games"] == str(GAMES_PER_SPLIT["seen"]) and s0["iteration"] == "20", s0
    first = dom0.split('<div class="panel"')[1]
    assert first.count('<div class="game"') == GAMES_PER_SPLIT["seen"]
    assert 'data-trial="complete_s1_g0.85"' in dom0

    dom1 = browse(f"{url}#{view}&point=1", tmp_path, "--dump-dom")
    s1 = status(dom1)
    assert s1["iteration"] == "40" and s1["decoded"] == s1["images"], s1
    c0, c1 = canvases(dom0), canvases(dom1)
    assert c0 and c1 and c0 != c1  # the slider's point changes the canvases shown

    dom2 = browse(f"{url}#trial=max-step_s0_g0.85&split=unseen_class", tmp_path, "--dump-dom")
    assert status(dom2)["games"] == str(GAMES_PER_SPLIT["unseen_class"])
    # splits in words; canvases and sketches shown black on white (stored white on black)
    assert ">unseen class</option>" in dom2 and ">unseen_class<" not in dom2
    assert f"{GAMES_PER_SPLIT['unseen_class']} games of unseen class, " in dom2
    assert "img.drawing { filter: invert(1); }" in dom2
    assert dom2.count('class="drawing"') == dom2.count('<div class="game"') > 0  # sketches

    shot = tmp_path / "viewer.png"
    both = f"only=games&{view}&compare=max-step_s0_g0.85&point=1"
    browse(f"{url}#{both}", tmp_path, f"--screenshot={shot}", "--window-size=1280,900")
    img = cv2.imread(str(shot))
    assert img is not None and img.shape == (900, 1280, 3)
    dark = (img.max(axis=2) < 128).mean()
    assert img.std() > 20 and dark > 0.05, (img.std(), dark)  # canvases and text drawn
    if os.environ.get("SKETCHSWEEP_SCREENSHOT"):  # e.g. docs/viewer.png
        shutil.copy(shot, os.environ["SKETCHSWEEP_SCREENSHOT"])
    assert np.isfinite(img.astype(float)).all()

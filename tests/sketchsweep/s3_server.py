"""moto's standalone S3 server as a child process on loopback, and what the storage tests
check with it: a sweep's exact end state, its analysis from s3:// against a local copy's."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pandas as pd
import pyarrow.fs as pafs

from trainables.results.storage import part_names, read_parts


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class MotoServer:
    """``python -m moto.server`` on 127.0.0.1 at a free port, its output in ``log``."""

    def __init__(self, log: Path) -> None:
        self.log = log
        self.proc: subprocess.Popen | None = None
        self.endpoint = ""

    def start(self, timeout: float = 60) -> str:
        """Start the server and wait until it answers: its endpoint URL."""
        port = free_port()
        with open(self.log, "w") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        self.endpoint = f"http://127.0.0.1:{port}"
        deadline = time.time() + timeout
        while True:
            assert self.proc.poll() is None, self.log.read_text()
            try:
                urllib.request.urlopen(f"{self.endpoint}/moto-api/", timeout=2).close()
                return self.endpoint
            except OSError:
                assert time.time() < deadline, f"moto did not start: {self.log.read_text()}"
                time.sleep(0.2)

    def stop(self) -> None:
        """Stop the process started here (and only it)."""
        if self.proc is None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def moto_auth(endpoint: str, free_requests: str) -> None:
    """Have moto check credentials against its IAM after ``free_requests`` more requests
    ("inf": never, its default)."""
    req = urllib.request.Request(
        f"{endpoint}/moto-api/reset-auth",
        data=free_requests.encode(),
        method="POST",
        headers={"Content-Type": "text/plain"},
    )
    urllib.request.urlopen(req, timeout=10).close()


def download(uri: str, dest: Path) -> None:
    """A local copy of everything under ``uri``."""
    fs, root = pafs.FileSystem.from_uri(uri)
    dest.mkdir(parents=True)
    pafs.copy_files(
        root, str(dest), source_filesystem=fs, destination_filesystem=pafs.LocalFileSystem()
    )


ANALYSIS_TABLES = ("table1.csv", "table1.md", "symbolicity.csv", "semanticity.csv")


def assert_same_analysis(exp: str, tmp: Path) -> Path:
    """``analyze exp`` (a URI) writes the same tables and report.md (but for the line naming
    the experiment) as ``analyze`` on a local copy; the folder of the former."""
    from sketchsweep.cli import main

    local = tmp / "copy" / exp.rstrip("/").rsplit("/", 1)[-1]
    download(exp, local)
    assert main(["analyze", exp, "--out", str(tmp / "from_s3")]) == 0
    assert main(["analyze", str(local), "--out", str(tmp / "from_copy")]) == 0
    for name in ANALYSIS_TABLES:
        a, b = (tmp / d / name for d in ("from_s3", "from_copy"))
        assert a.read_text() == b.read_text(), name

    def report(d: str) -> list[str]:
        lines = (tmp / d / "report.md").read_text().splitlines()
        return [ln for ln in lines if not ln.startswith("- experiment: ")]

    assert report("from_s3") == report("from_copy")
    assert f"- experiment: `{exp}`" in (tmp / "from_s3" / "report.md").read_text()
    return tmp / "from_s3"


def assert_exact(exp: str, trials: list[str], iters: int, eval_at: list[int]) -> pd.DataFrame:
    """The end state of a sweep under ``exp`` (a folder or a URI) after any failure: exactly one
    metrics row per (trial, iteration) for iterations 1..iters of each of ``trials``, every
    eval row (three splits at each iteration of ``eval_at``, none twice), and no duplicate
    parts (each trial's metrics parts: disjoint ranges covering 1..iters). The eval rows."""
    m = read_parts(exp).to_pandas()
    got = {t: sorted(g["iteration"]) for t, g in m.groupby("trial")}
    assert got == {t: list(range(1, iters + 1)) for t in trials}
    ev = read_parts(exp, "evals").to_pandas()
    assert not ev.duplicated(["trial", "iteration", "split"]).any()
    splits = ev.groupby(["trial", "iteration"])["split"].apply(sorted).to_dict()
    every = sorted(["seen", "unseen_instance", "unseen_class"])
    assert splits == {(t, i): every for t in trials for i in eval_at}
    for t in trials:
        spans = sorted(
            tuple(int(x) for x in n.split("__")[1][: -len(".parquet")].split("-"))
            for n in part_names(exp)
            if n.split("__")[0] == t
        )
        covered = [i for a, b in spans for i in range(a, b + 1)]
        assert covered == list(range(1, iters + 1)), (t, spans)
    return ev

"""moto's standalone S3 server as a child process on loopback, and what the storage tests
check with it."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pyarrow.fs as pafs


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

"""A sweep's driver as a subprocess in a session of its own, to be killed with everything it
started (Ray's processes included) and relaunched: the reliability and S3 tests' helpers.

Run as a script (``python drivers.py GRID``), it is ``sketchsweep launch GRID`` with the fake
trials of sketchsweep_fakes, no pretraining and no dataset check, as the ``fake_launch``
fixture has it in the test process.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import psutil

ROOT = Path(__file__).parents[2]


def session(sid: int) -> list[psutil.Process]:
    """The live (not zombie) processes of session ``sid``."""
    out = []
    for p in psutil.process_iter():
        try:
            if os.getsid(p.pid) == sid and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except (ProcessLookupError, PermissionError, psutil.Error):
            pass
    return out


@contextlib.contextmanager
def driver(grid: Path, log_path: Path, fake: bool = False) -> Iterator[subprocess.Popen]:
    """``sketchsweep launch grid`` in a subprocess (with the fake trials if ``fake``) while
    inside, its output to ``log_path``, Ray's files under a short folder in /tmp (Ray's socket
    paths must stay short); killed with its process group if still running at the end. It
    inherits this process's environment (an S3 endpoint and credentials, say)."""
    short_tmp = Path(tempfile.mkdtemp(prefix="sks-drv-", dir="/tmp"))
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "TMPDIR": str(short_tmp),
        "RAY_USAGE_STATS_ENABLED": "0",
    }
    command = [__file__] if fake else ["-m", "sketchsweep", "launch"]
    with open(log_path, "w") as log:
        proc = subprocess.Popen(
            [sys.executable, *command, str(grid)],
            cwd=ROOT,
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # the driver and every Ray process it starts: one session
        )
        try:
            yield proc
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            shutil.rmtree(short_tmp, ignore_errors=True)


def wait_until(
    done: Callable[[], object], proc: subprocess.Popen, log_path: Path, timeout: float = 120
) -> None:
    """Poll ``done()`` until it is true, failing (with the driver's log) if the driver exits
    first or ``timeout`` seconds pass."""
    deadline = time.time() + timeout
    while not done():
        assert proc.poll() is None, log_path.read_text()
        assert time.time() < deadline, log_path.read_text()
        time.sleep(0.02)


def kill_driver(proc: subprocess.Popen) -> None:
    """SIGKILL the driver's process group, then any process of its session that left the group
    (only what this driver started), and check that nothing of it is left."""
    tree = psutil.Process(proc.pid).children(recursive=True)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=20)  # (not through psutil: Popen must reap its own child)
    others = {p.pid: p for p in [*tree, *session(proc.pid)] if p.pid != proc.pid}
    for p in others.values():
        try:
            p.send_signal(signal.SIGKILL)
        except psutil.NoSuchProcess:
            pass
    psutil.wait_procs(list(others.values()), timeout=20)
    assert not session(proc.pid)  # nothing of the killed sweep outlives it
    assert proc.returncode == -signal.SIGKILL


def _fake_launch(grid: str) -> int:
    import ray.cloudpickle
    import sketchsweep_fakes as fakes

    from sketchsweep import launch as launch_mod
    from sketchsweep.cli import main

    ray.cloudpickle.register_pickle_by_value(fakes)  # the workers need not import it
    launch_mod.check_data = lambda trials: None
    launch_mod.pretrain = fakes.no_pretrain
    real = launch_mod.launch
    launch_mod.launch = lambda path, **kw: real(path, **kw, _run_trial=fakes.run_trial)
    return main(["launch", grid])


if __name__ == "__main__":
    sys.exit(_fake_launch(sys.argv[1]))

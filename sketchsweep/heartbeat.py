"""Never silent for long: a line at least every ``HEARTBEAT_S`` while a command is alive.

``Heartbeat``: while inside ``with`` (a ``launch``, a ``trial``), a thread prints what the
command is doing whenever nothing else was said for ``heartbeat_s()`` seconds (30;
``$SKETCHSWEEP_HEARTBEAT_S`` overrides it): starting Ray, pretraining a sender, a trial's
test games, ... ``say`` is how the command speaks meanwhile. ``PrintingSink``: the sink through
which ``trial`` says where its trial is. Ray-free: ``trial`` runs without Ray, and this starts
before torch is imported.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

from sketchsweep.fmt import duration
from trainables.cache import LOCK_NEWS_S, lock_news_s
from trainables.results.sink import Sink

HEARTBEAT_S = LOCK_NEWS_S
"""The longest a command stays silent (``$SKETCHSWEEP_HEARTBEAT_S`` overrides it)."""

_current: Heartbeat | None = None


def heartbeat_s() -> float:
    """A command's longest silence: the one setting the sender lock's waiters read too."""
    return lock_news_s()


def _stamp(line: str) -> str:
    return f"{time.strftime('%H:%M:%S')} {line}"


def _write(text: str) -> None:
    """``text`` and a newline to stdout, above any tqdm bar (a sender's pretraining)."""
    bars = getattr(getattr(sys.modules.get("tqdm"), "tqdm", None), "_instances", None)
    if bars:
        sys.modules["tqdm"].tqdm.write(text, file=sys.stdout)
    else:
        sys.stdout.write(text + "\n")
    sys.stdout.flush()


def say(line: str, *more: str) -> None:
    """Print ``line`` timestamped, then ``more`` lines as they are (a table's rows), in one go,
    through the running heartbeat if there is one (it then stays quiet for a while)."""
    hb = _current
    if hb is not None:
        hb.say(line, *more)
    else:
        _write("\n".join([_stamp(line), *more]))


def doing(what: str, tell: bool = True) -> None:
    """The running heartbeat's line from now on (``Heartbeat.doing``); without one, ``what``
    is said if ``tell``."""
    if _current is not None:
        _current.doing(what, tell)
    elif tell:
        say(what)


class Heartbeat:
    """While inside ``with``: a thread that prints ``<time> still <doing> (<how long>)`` each
    time nothing was said for ``every`` seconds (``heartbeat_s()``); ``say`` (this module's
    too) is how the launch speaks meanwhile."""

    def __init__(self, every: float | None = None) -> None:
        self.every = heartbeat_s() if every is None else every
        self.what, self.since = "starting", time.monotonic()
        self.last = time.monotonic()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def say(self, line: str, *more: str) -> None:
        with self._lock:
            _write("\n".join([_stamp(line), *more]))
            self.last = time.monotonic()

    def doing(self, what: str, tell: bool = True) -> None:
        """What the launch does from now on (the thread's line); said at once if ``tell``."""
        self.what, self.since = what, time.monotonic()
        if tell:
            self.say(what)

    def silence(self) -> float:
        return time.monotonic() - self.last

    def _run(self) -> None:
        while not self._stop.wait(min(1.0, self.every / 10)):
            with self._lock:
                now = time.monotonic()
                if now - self.last >= self.every:
                    _write(_stamp(f"still {self.what} ({duration(now - self.since)})"))
                    self.last = now

    def __enter__(self) -> Heartbeat:
        global _current
        self._previous, _current = _current, self
        self.last = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="heartbeat", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """No more lines from the thread (again: nothing); ``say`` prints plainly."""
        global _current
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
            _current = self._previous

    def __exit__(self, *exc: Any) -> None:
        self.stop()


def current() -> Heartbeat | None:
    """The heartbeat running now, if any."""
    return _current


class PrintingSink(Sink):
    """Says where trial ``name`` (of ``total`` iterations) is through the heartbeat ``hb``: a
    line at every checkpoint, and between checkpoints at the last iteration's end that comes
    before the heartbeat's longest silence (the next two could end after it); meanwhile the
    heartbeat's own line names the iteration under way or the test games being played."""

    def __init__(self, name: str, total: int, hb: Heartbeat) -> None:
        self.name, self.total, self.hb = name, total, hb
        self.first: tuple[float, int] | None = None  # (time, iteration): this run's first trained
        self.ended: float | None = None  # when the latest iteration ended (None: testing since)
        self.took = 0.0  # how long the latest iteration took

    def progress(self, iteration: int, doing: str) -> None:
        now, name, hb = time.monotonic(), self.name, self.hb
        if doing == "testing":
            if iteration == 0:
                hb.say(f"{name}: playing the iteration-0 test games")
            hb.doing(f"playing the test games of {name} at iteration {iteration}", tell=False)
            self.ended = None
            return
        if self.first is None:
            self.first = (now, iteration)
        if self.ended is not None:
            self.took = now - self.ended
        self.ended = now
        if hb.silence() + 2 * self.took >= hb.every:  # before the heartbeat would speak
            hb.say(self.line(iteration))
        hb.doing(f"training {name}, on iteration {iteration + 1}/{self.total}", tell=False)

    def checkpoint(self, state: bytes, iteration: int, last: dict) -> None:
        self.hb.say(self.line(iteration, last))

    def line(self, iteration: int, last: dict | None = None) -> str:
        """``<trial> <iteration>/<total> <train_acc ...> (<it/s>, ETA <time left>)``: the
        speed over this run's iterations since its first (its iteration-0 tests left out,
        the later ones in, as they recur)."""
        vals = "".join(
            f" {k} {last[k]:.3f}"
            for k in ("train_acc", "val_acc", "val_steps")
            if isinstance((last or {}).get(k), (int, float))
        )
        speed = "speed not measured yet"
        if self.first is not None and iteration > self.first[1]:
            rate = (iteration - self.first[1]) / max(time.monotonic() - self.first[0], 1e-9)
            speed = f"{rate:.2f} it/s, ETA {duration((self.total - iteration) / rate)}"
        return f"{self.name} {iteration}/{self.total}{vals} ({speed})"

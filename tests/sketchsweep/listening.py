"""Which addresses the processes of a test listen on (psutil)."""

from __future__ import annotations

import threading

import psutil

LOOPBACK = ("127.0.0.1", "::1", "::ffff:127.0.0.1")


class ListenSampler(threading.Thread):
    """Every listening TCP socket of this process and its descendants, sampled until stopped:
    (process name, address, port)."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.stop, self.seen = threading.Event(), set()

    def run(self) -> None:
        me = psutil.Process()
        while not self.stop.is_set():
            for p in [me, *me.children(recursive=True)]:
                try:
                    for c in p.net_connections(kind="tcp"):
                        if c.status == psutil.CONN_LISTEN:
                            self.seen.add((p.name(), c.laddr.ip, c.laddr.port))
                except psutil.Error:
                    pass
            self.stop.wait(1.0)

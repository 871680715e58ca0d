"""The real trainables run_trial, wrapped to record where each attempt ran (Ray's node id), the
sender it was handed, and any pretraining in the worker (there should be none): one JSON file
per event under ``$CLUSTER_LOG``. Pickled by value into the workers (tests only)."""

from __future__ import annotations

import hashlib
import json
import os
import time
import uuid


def _record(kind: str, **fields) -> None:
    folder = os.environ["CLUSTER_LOG"]
    path = os.path.join(folder, f"{kind}-{time.time():.6f}-{uuid.uuid4().hex[:6]}.json")
    with open(path, "w") as f:
        json.dump({"kind": kind, "time": time.time(), **fields}, f)


def run_trial(cfg, sinks, state=None, sender_init=None, dataset=None):
    import ray

    import trainables.pretrain as pt
    from trainables.loop import run_trial as real_run_trial

    name = cfg.name
    _record(
        "attempt",
        trial=name,
        node=ray.get_runtime_context().get_node_id(),
        pid=os.getpid(),
        resumed=state is not None,
        sender_sha=hashlib.sha256(sender_init).hexdigest() if sender_init else None,
    )
    real = pt.pretrained_sender

    def counted(*args, **kwargs):
        _record("worker-pretrain", trial=name, pid=os.getpid())
        return real(*args, **kwargs)

    pt.pretrained_sender = counted
    try:
        return real_run_trial(cfg, sinks, state=state, sender_init=sender_init, dataset=dataset)
    finally:
        pt.pretrained_sender = real

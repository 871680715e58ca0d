"""Object storage on a real S3 server (moto, on loopback): a local-mode sweep writes to s3://
(its Ray processes listening on loopback only) and is restored from there, its driver killed
with SIGKILL mid-sweep is relaunched against the same prefix and ends exact, analysis reads
s3://, and bad storage is refused before any trial starts. The multi-node sweep's analysis
is compared with a local copy's in test_multinode.py."""

from __future__ import annotations

import json
import logging

import boto3
import pandas as pd
import pytest
import ray
import ray.cloudpickle
import sketchsweep_fakes as fakes
from drivers import driver, kill_driver, wait_until
from listening import LOOPBACK, ListenSampler
from s3_server import assert_exact, free_port, moto_auth

from sketchsweep import launch as launch_mod
from sketchsweep.cli import main
from sketchsweep.grid import load
from trainables.results.storage import join, part_names, read_parts, resolve

FAKE = {**fakes.TINY, "iterations": 6, "flush_every": 2, "test_every": 3, "val_every": 2}


@pytest.fixture(autouse=True)
def _no_ray_left():
    yield
    assert not ray.is_initialized()


def frame(exp: str, kind: str = "metrics") -> pd.DataFrame:
    df = read_parts(exp, kind).to_pandas()
    keys = ["trial", "iteration"] + (["split"] if kind == "evals" else [])
    return df.sort_values(keys).reset_index(drop=True)


@pytest.mark.slow
def test_local_sweep_on_s3_listens_on_loopback_and_restores_from_s3(
    s3, write_grid, toy_dataset, monkeypatch, capsys
):
    """Fake trials (sketchsweep_fakes) in local mode, Tune's files and ours on S3."""
    exp = f"{s3}/sweeps/g"
    path = write_grid(
        storage=f"{s3}/sweeps", seeds=[0, 1], dataset=str(toy_dataset), overrides=FAKE
    )
    assert main(["launch", str(path), "--dry-run"]) == 0
    assert part_names(exp) == [] and part_names(exp, "configs") == []  # nothing started
    monkeypatch.setenv("FAKE_SLEEP", "0.3")  # trials of ~2 s: workers up while sampled
    monkeypatch.setattr(launch_mod, "pretrain", fakes.no_pretrain)
    ray.cloudpickle.register_pickle_by_value(fakes)
    sampler = ListenSampler()  # local mode: Ray's processes listen on loopback only
    sampler.start()
    try:
        assert launch_mod.launch(str(path), _run_trial=fakes.run_trial) == 0
    finally:
        sampler.stop.set()
        sampler.join()
        ray.cloudpickle.unregister_pickle_by_value(fakes)
    out = capsys.readouterr().out
    assert "summary: 2/2 trials finished" in out, out
    names = {name for name, _, _ in sampler.seen}
    assert {"gcs_server", "raylet"} <= names and any(n.startswith("ray::") for n in names)
    assert sorted(s for s in sampler.seen if s[1] not in LOOPBACK) == []

    m = frame(exp)
    assert m.groupby("trial")["iteration"].apply(list).to_dict() == {
        "complete_s0_g0.85": [1, 2, 3, 4, 5, 6],
        "complete_s1_g0.85": [1, 2, 3, 4, 5, 6],
    }
    assert len(frame(exp, "evals")) == 2 * 2 * 3  # iterations 3 and 6, three splits
    # The notebook's way: pandas through s3fs, which reads AWS_ENDPOINT_URL too.
    nb = pd.read_parquet(f"{exp}/metrics").sort_values(["trial", "iteration"])
    pd.testing.assert_frame_equal(
        nb.reset_index(drop=True)[m.columns].astype(m.dtypes.to_dict()), m, check_exact=True
    )

    # Relaunched against the same prefix (as after losing the head), Tune restores from S3.
    before = {k: part_names(exp, k) for k in ("metrics", "evals", "configs")}
    ray.cloudpickle.register_pickle_by_value(fakes)
    try:
        assert launch_mod.launch(str(path), _run_trial=fakes.run_trial) == 0
    finally:
        ray.cloudpickle.unregister_pickle_by_value(fakes)
    out = capsys.readouterr().out
    assert f"resuming {exp}: finished trials are kept" in out and "2/2 trials finished" in out
    assert {k: part_names(exp, k) for k in before} == before


def checkpointed(exp: str) -> dict[str, int]:
    """The iteration of each trial's newest checkpoint in Tune's experiment state under ``exp``
    ({} until every trial has one): where a relaunch resumes it."""
    from ray.tune import ExperimentAnalysis

    quiet = logging.getLogger("ray.tune.analysis.experiment_analysis")
    level = quiet.level
    quiet.setLevel(logging.ERROR)  # its warning: no result.json (Tune's loggers are off)
    try:
        trials = ExperimentAnalysis(exp).trials
    except (ValueError, OSError):  # no snapshot yet, or one being replaced
        return {}
    finally:
        quiet.setLevel(level)
    if not all(t.checkpoint for t in trials):
        return {}
    return {str(t): t.last_result["iteration"] for t in trials}  # each report: a checkpoint


@pytest.mark.slow
def test_driver_killed_mid_sweep_on_s3_is_resumed_exactly(
    s3, write_grid, toy_dataset, tmp_path, monkeypatch
):
    """The driver of a sweep to s3:// (fake trials, in a subprocess and a session of its own)
    killed with SIGKILL once some but not all metrics parts are on S3, one of them past the
    checkpoint Tune's state records, then relaunched against the same prefix: Tune restores
    from S3, and the end state holds exactly one metrics row per (trial, iteration), every eval
    row and no duplicate part."""
    exp = f"{s3}/sweeps/g"
    iters = 12  # a part every 2 iterations: 6 a trial
    path = write_grid(
        storage=f"{s3}/sweeps",
        seeds=[0, 1],
        dataset=str(toy_dataset),
        overrides={**FAKE, "iterations": iters},
    )
    trials = [c.name for c in load(str(path)).trials()]
    monkeypatch.setenv("FAKE_SLEEP", "0.3")  # trials of ~4 s

    def ahead() -> list[str]:
        """Once Tune's state on S3 holds a checkpoint of each trial: the trials with a metrics
        part past it (a relaunch must drop and write again), if any."""
        at = checkpointed(exp)
        names = [n.split("__")[0] for n in part_names(exp)]
        return [t for t in trials if at and 2 * names.count(t) > at[t]]  # parts of 2 rows

    log = tmp_path / "killed.log"
    with driver(path, log, fake=True) as proc:
        wait_until(ahead, proc, log)
        kill_driver(proc)  # nothing of the killed sweep outlives it
    written, at, behind = part_names(exp), checkpointed(exp), ahead()
    assert behind and len(written) < len(trials) * iters // 2, written  # killed mid-sweep
    fs, root = resolve(exp)
    first = {
        n: fs.get_file_info(join(root, "metrics", n)).mtime
        for n in written
        if n.endswith("__0000001-0000002.parquet")
    }

    log = tmp_path / "relaunched.log"
    with driver(path, log, fake=True) as proc:
        rc = proc.wait(timeout=180)
    out = log.read_text()
    assert rc == 0 and f"resuming {exp}" in out and "summary: 2/2 trials finished" in out, out
    kept = [n for n, t in first.items() if fs.get_file_info(join(root, "metrics", n)).mtime == t]
    print(
        f"killed after {len(written)} parts, Tune's checkpoints on S3 at {at}, parts past them: "
        f"{behind}; resumed from a checkpoint (parts 1-2 kept): {kept}"
    )
    assert len(kept) == len(trials)  # not started over: continued from checkpoints on S3
    assert_exact(exp, trials, iters, [3, 6, 9, 12])


def test_analyze_s3_writes_a_local_folder_by_default(s3, tmp_path, monkeypatch, capsys):
    from trainables.results.storage import ParquetSink

    sink = ParquetSink(f"{s3}/p/tiny", "complete_s0_g0.85")
    sink.start(0, {"setting": "complete", "seed": 0, "gamma": 0.85, "iterations": 2})
    sink.metrics([{"iteration": i, "val_acc": 0.25 * i, "train_acc": 0.5} for i in (1, 2)])
    monkeypatch.chdir(tmp_path)
    assert main(["analyze", f"{s3}/p/tiny"]) == 0
    assert (tmp_path / "tiny-analysis" / "report.md").is_file()
    assert "- experiment: `s3://" in (tmp_path / "tiny-analysis" / "report.md").read_text()
    assert main(["analyze", f"{s3}/p/nothing"]) == 2
    assert f"experiment folder {s3}/p/nothing does not exist" in capsys.readouterr().err


def _users(endpoint: str) -> dict[str, tuple[str, str]]:
    """IAM users of moto: 'rw' may do anything on S3, 'ro' only read."""
    iam = boto3.client("iam", endpoint_url=endpoint)
    keys = {}
    for user, actions in (("rw", ["s3:*"]), ("ro", ["s3:Get*", "s3:List*", "s3:HeadBucket"])):
        try:
            iam.create_user(UserName=user)
        except iam.exceptions.EntityAlreadyExistsException:
            pass
        policy = {
            "Version": "2012-10-17",
            "Statement": [{"Effect": "Allow", "Action": actions, "Resource": "*"}],
        }
        iam.put_user_policy(UserName=user, PolicyName="s3", PolicyDocument=json.dumps(policy))
        key = iam.create_access_key(UserName=user)["AccessKey"]
        keys[user] = (key["AccessKeyId"], key["SecretAccessKey"])
    return keys


BAD = {
    "unreachable": "cannot reach http://127.0.0.1:{port}: start the server or fix AWS_ENDPOINT_URL",
    "missing-bucket": "bucket no-such-bucket does not exist: create it or fix the bucket's name",
    "wrong-credentials": "the credentials were refused (SIGNATURE_DOES_NOT_MATCH): set "
    "AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY",
    "read-only": "is read-only for these credentials (ACCESS_DENIED): use a prefix they may write",
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_storage_is_refused_before_any_trial(
    case, s3, moto_server, write_grid, toy_dataset, monkeypatch, capsys
):
    storage = f"{s3}/sweeps"
    port = free_port()
    if case == "unreachable":
        monkeypatch.setenv("AWS_ENDPOINT_URL", f"http://127.0.0.1:{port}")
    elif case == "missing-bucket":
        storage = "s3://no-such-bucket/sweeps"
    else:
        keys = _users(moto_server)
        key_id, secret = keys["rw" if case == "wrong-credentials" else "ro"]
        monkeypatch.setenv("AWS_ACCESS_KEY_ID", key_id)
        monkeypatch.setenv(
            "AWS_SECRET_ACCESS_KEY", "wrong" if case == "wrong-credentials" else secret
        )
        moto_auth(moto_server, "0")
    try:
        path = write_grid(storage=storage, dataset=str(toy_dataset))
        for args in (["--dry-run"], []) if case != "unreachable" else ([],):
            assert main(["launch", str(path), *args]) == 2
            err = capsys.readouterr().err
            assert err.startswith(f"error: storage {storage}"), err
            assert BAD[case].format(port=port) in err and err.count("\n") == 1, err
            assert not ray.is_initialized()
    finally:
        if case in ("wrong-credentials", "read-only"):
            moto_auth(moto_server, "inf")
    if case == "read-only":
        assert part_names(f"{storage}/g") == [] and part_names(f"{storage}/g", "configs") == []


def test_a_dataset_on_s3_is_mirrored_for_data_info_and_the_dry_run(
    s3, toy_dataset, write_grid, tmp_path, monkeypatch, capsys
):
    """``data info`` and ``launch --dry-run`` read a dataset from s3:// (through its local
    mirror, trainables.mirror) as they read the same folder on disk."""
    import boto3

    bucket = s3.split("://", 1)[1]
    client = boto3.client("s3")  # AWS_ENDPOINT_URL: the moto server
    for f in sorted(toy_dataset.rglob("*.png")):
        client.upload_file(str(f), bucket, f"data/toy/{f.relative_to(toy_dataset).as_posix()}")
    uri = f"{s3}/data/toy"
    sets = ["--set", "train_classes=3", "--set", "unseen_classes=3", "--set", "seen_per_class=1"]
    sets += ["--set", "unseen_per_class=1", "--set", "unseen_class_per_class=2"]

    def info(dataset: str) -> dict:
        assert main(["data", "info", "--dataset", dataset, "--json", *sets]) == 0, (
            capsys.readouterr()
        )
        return json.loads(capsys.readouterr().out)

    local, remote = info(str(toy_dataset)), info(uri)
    assert (remote["root"], remote["name"]) == (uri, "toy")
    drop = ("root", "name", "test_games")
    assert {k: v for k, v in remote.items() if k not in drop} == {
        k: v for k, v in local.items() if k not in drop
    }  # the same fingerprint: the same pretrained sender and test games as the folder's

    path = write_grid(storage=str(tmp_path / "results"), dataset=uri)
    assert main(["launch", str(path), "--dry-run"]) == 0, capsys.readouterr().err
    assert not ray.is_initialized()

    for dataset, line in (
        (f"{s3}/data/none", f"dataset {s3}/data/none holds no files: upload the dataset"),
        ("s3://no-such-bucket/toy", "bucket no-such-bucket does not exist: create it"),
    ):
        assert main(["data", "info", "--dataset", dataset]) == 2
        err = capsys.readouterr().err
        assert line in err and err.count("\n") == 1, err
    monkeypatch.setenv("AWS_ENDPOINT_URL", f"http://127.0.0.1:{free_port()}")
    assert main(["launch", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert f"dataset {uri}: cannot reach http://127.0.0.1:" in err and err.count("\n") == 1, err

"""``sketchsweep evaluate`` on a finished toy sweep: its pairs replayed on their own data (the
same numbers as their own evals), on a dataset of the same classes in another layout and on
one of other classes (unseen-class games only), at a kept checkpoint, cross-played and taught
to a newcomer; what analyze and pandas read of it; and the errors, one line, exit 2.

The sweep is three ``sketchsweep trial`` runs into one folder (the layout a launch writes,
without Ray's start-up): complete seeds 0 (keeping every evaluation point's checkpoint) and
1, and sender-fixed seed 0, on a tiny emoji40-style (manifest) dataset.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from sketchsweep_fakes import TINY

from analysis import cli as analysis_cli
from analysis.conventions import pixel_features
from sketchsweep.cli import main, run_one
from trainables.config import make_config
from trainables.results.storage import checkpoint_iterations, read_parts

sys.path.insert(0, str(Path(__file__).parents[1] / "trainables"))
from dataset_fakes import make_manifest, make_reference, make_sketchy  # noqa: E402

TRAIN, UNSEEN = ["ant", "bee", "cat"], ["dog", "eel", "fox"]
TRIALS = ["complete_s0_g0.85", "complete_s1_g0.85", "sender-fixed_s0_g0.85"]
KEYS = ["trial", "iteration", "split"]


def analyze(*argv) -> int:
    """``analyze`` with pixel features and random word vectors: no backbone, no GloVe."""
    rng = np.random.default_rng(0)
    return analysis_cli.main(
        [str(a) for a in argv],
        features_fn=pixel_features,
        vectors_fn=lambda names: rng.normal(size=(len(names), 50)),
    )


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("evaluate")
    with pytest.MonkeyPatch.context() as mp:  # the test session's cache, as every test's
        mp.setenv("SKETCHSWEEP_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))
        data = make_manifest(root / "tiny40", TRAIN, UNSEEN, per=1)
        for setting, seed in (("complete", 0), ("complete", 1), ("sender-fixed", 0)):
            cfg = make_config("quick", **TINY, dataset=str(data), setting=setting, seed=seed,
                              gamma=0.85, keep_eval_checkpoints=seed == 0)  # fmt: skip
            assert run_one(cfg, str(root / "exp")) == 0
    return root / "exp"


def evaluate(*args, capsys=None) -> tuple[int, str, str]:
    rc = main(["evaluate", *map(str, args)])
    out = capsys.readouterr() if capsys else None
    return rc, out.out if out else "", out.err if out else ""


@pytest.mark.slow  # the toy sweep: three tiny trials, ~30 s on one core
def test_own_data_replays_the_trials_own_evals_and_analyze_reads_them(sweep, tmp_path, capsys):
    # keep_eval_checkpoints: 0, 3 (test_every) and 6 (the end) kept besides the newest two
    assert checkpoint_iterations(str(sweep), TRIALS[0]) == [0, 3, 4, 6]
    assert checkpoint_iterations(str(sweep), TRIALS[1]) == [4, 6]
    m = read_parts(str(sweep)).to_pandas()
    assert not m.duplicated(["trial", "iteration"]).any()  # an extra flush, no extra row

    rc, out, _ = evaluate(sweep, capsys=capsys)
    assert rc == 0 and "on_own: tiny40, the trial's own dataset: all three splits" in out
    own = sweep.parent / "exp-evaluate" / "on_own"  # beside the experiment
    ev = pd.read_parquet(own / "evals").sort_values(KEYS, ignore_index=True)
    mine = pd.read_parquet(sweep / "evals")
    mine = mine[mine["iteration"] == 6].sort_values(KEYS, ignore_index=True)
    pd.testing.assert_frame_equal(ev, mine)  # greedy play of the same weights: the same games
    assert len(ev) == 9 and set(ev["iteration"]) == {6}

    # --at a kept point: that checkpoint's numbers, a file of its own
    assert evaluate(sweep, "--trial", TRIALS[0], "--at", 3) == (0, "", "")
    ev = pd.read_parquet(own / "evals")
    at3 = ev[ev["iteration"] == 3].sort_values(KEYS, ignore_index=True)
    mine = pd.read_parquet(sweep / "evals")
    pd.testing.assert_frame_equal(
        at3, mine[(mine["iteration"] == 3) & (mine["trial"] == TRIALS[0])]
        .sort_values(KEYS, ignore_index=True))  # fmt: skip

    games = pd.read_parquet(own / "games")
    assert set(games["trial"]) == set(TRIALS) and (games["sketch"].map(len) > 0).all()
    assert (own / "sketches" / TRIALS[0] / "iter_6.npz").is_file()
    out = tmp_path / "report"
    assert main(["analyze", str(own), "--out", str(out)]) == 0
    md = (out / "report.md").read_text()
    assert "# sketchsweep evaluation" in md and "| complete |" in md and "| sender-fixed |" in md
    page = (out / "report.html").read_text()
    assert '"complete_s0_g0.85"' in page and "No recorded games yet" not in page  # the viewer


def test_another_layout_of_the_same_classes_and_one_of_other_classes(sweep, tmp_path, capsys):
    classes = TRAIN + ["gnu", "hen", "owl"]
    ref = make_reference(tmp_path / "ref", dict.fromkeys(classes, 4), classes)
    out = tmp_path / "ev"
    rc, said, _ = evaluate(sweep, "--dataset", ref, "--out", out, capsys=capsys)
    assert rc == 0 and "ref: the trial's 3 training classes" in said
    ev = pd.read_parquet(out / "on_ref" / "evals")
    assert sorted(set(ev["split"])) == ["seen", "unseen_class", "unseen_instance"]
    assert len(ev) == 9 and (ev["games"] == 6).all()  # 3 classes x 2 images, each the sender

    counts = dict.fromkeys(["ant", "gnu", "hen", "owl", "yak", "elk"], 4)
    sk = make_sketchy(tmp_path / "sk", counts)
    rc, said, _ = evaluate(sweep, "--dataset", sk, "--out", out, capsys=capsys)
    assert rc == 0
    assert "sk: its classes differ from the trial's training set: unseen-class games only" in said
    ev = pd.read_parquet(out / "on_sk" / "evals")
    assert set(ev["split"]) == {"unseen_class"} and len(ev) == 3
    assert ev["games"].iloc[0] in (2 * 2 + 3 * 4, 3 * 2 + 2 * 4)  # every image but ant's
    assert not (out / "on_sk" / "sketches").exists()  # no seen games: no canvases
    assert main(["analyze", str(out / "on_sk"), "--out", str(tmp_path / "r")]) == 0
    assert "unseen-class games only" in (tmp_path / "r" / "report.md").read_text()


@pytest.mark.slow
def test_cross_play_and_newcomers_go_into_report_md_and_html(sweep, tmp_path, capsys):
    out = tmp_path / "ev"
    rc, said, _ = evaluate(sweep, "--cross", "all", "--out", out, capsys=capsys)
    assert rc == 0 and "cross-play: 9 pairs of 3 trials (all)" in said
    cross = pd.read_parquet(out / "crossplay")
    assert len(cross) == 9 and set(cross["split"]) == {"seen"}
    own = pd.read_parquet(sweep / "evals")
    own = own[(own["iteration"] == 6) & (own["split"] == "seen")].set_index("trial")
    diag = cross[cross["sender_trial"] == cross["receiver_trial"]].set_index("sender_trial")
    assert diag["acc"].to_dict() == own.loc[diag.index, "acc"].to_dict()  # the pair itself
    assert diag["steps"].to_dict() == own.loc[diag.index, "steps"].to_dict()

    rc, said, _ = evaluate(sweep, "--newcomer", "--updates", "2,4", "--trial", TRIALS[0],
                           "--trial", TRIALS[2], "--out", out, capsys=capsys)  # fmt: skip
    assert rc == 0 and "a newcomer after 4 updates reads the pretrained sender at" in said
    assert f"{TRIALS[0]}, trained: k = 3 of 3: seen" in said  # its progress, k by k
    nc = pd.read_parquet(out / "newcomer")
    # 2 trials x 2 senders x k = 1..3 x 2 budgets x 2 splits
    assert len(nc) == 2 * 2 * 3 * 2 * 2 and set(nc["updates"]) == {2, 4}
    assert set(nc[nc["sender"] == "pretrained"]["sender_iteration"]) == {0}
    fixed = nc[nc["setting"] == "sender-fixed"].pivot_table(
        index=["k", "updates", "split"], columns="sender", values="acc"
    )
    assert (fixed["pretrained"] == fixed["trained"]).all()  # its sender never trained

    report = tmp_path / "report"
    assert analyze(sweep, "--out", report, "--evaluations", out) == 0
    md = (report / "report.md").read_text()
    for want in ("## Cross-play: how private", "![cross-play of complete](crossplay_complete_g0.85.png)",
                 "![cross-play between settings](crossplay_settings.png)",
                 "## A new participant", "| trained − pretrained |", "**sender-fixed**"):  # fmt: skip
        assert want in md, want
    assert "| complete | 2 | 6 |" in md  # two seeds of complete cross-played
    page = (report / "report.html").read_text()
    assert "cross-play of complete" in page and "data:image/png;base64" in page
    assert "trained − pretrained" in page


def test_errors_are_one_line_and_exit_2(sweep, tmp_path, capsys):
    broken = tmp_path / "exp"
    shutil.copytree(sweep, broken)
    shutil.rmtree(broken / "checkpoints" / TRIALS[1])
    (tmp_path / "notdata").mkdir()
    (tmp_path / "notdata" / "readme.txt").write_text("no images")
    for args, says in (
        ([sweep, "--trial", "complete_s9_g0.85"],
         "trial 'complete_s9_g0.85' is not in"),
        ([broken, "--trial", TRIALS[1]], f"trial {TRIALS[1]} has no checkpoint in"),
        ([sweep, "--trial", TRIALS[1], "--at", 3],
         f"trial {TRIALS[1]} keeps checkpoints at iterations 4, 6, not 3: use --at one of them"),
        ([sweep, "--dataset", tmp_path / "nowhere"], "does not exist"),
        ([sweep, "--dataset", tmp_path / "notdata"], "unknown layout at"),
        ([tmp_path / "nothing"], "does not exist"),
        ([sweep, "--cross", "--dataset", tmp_path], "drop --dataset"),
        ([sweep, "--out", sweep.parent, "--trial", TRIALS[0]], None),  # exp-evaluate: fine
    ):  # fmt: skip
        rc, _, err = evaluate(*args, capsys=capsys)
        if says is None:
            assert rc == 0, err
            continue
        assert rc == 2 and err.startswith("error: ") and err.count("\n") == 1, err
        assert says in err, err
    # an evaluation set never lands on a trial's own results
    trial_dir = tmp_path / "on_own"
    shutil.copytree(sweep, trial_dir)
    rc, _, err = evaluate(trial_dir, "--out", tmp_path, capsys=capsys)
    assert rc == 2 and "holds a trial's own results" in err and err.count("\n") == 1


@pytest.mark.slow
def test_an_experiment_on_s3(sweep, s3, tmp_path, monkeypatch, capsys):
    import boto3

    bucket = s3.split("://", 1)[1]
    client = boto3.client("s3")
    for f in sorted(p for p in sweep.rglob("*") if p.is_file() and "analysis" not in p.parts):
        client.upload_file(str(f), bucket, f"runs/tiny/{f.relative_to(sweep).as_posix()}")
    uri = f"{s3}/runs/tiny"
    assert evaluate(uri, "--trial", TRIALS[0], capsys=capsys)[0] == 0
    assert evaluate(uri, "--cross", capsys=capsys)[0] == 0  # within: 2 x 2 + 1
    ev = read_parts(f"{uri}-evaluate/on_own", "evals").to_pandas()  # beside it, on S3
    assert set(ev["trial"]) == {TRIALS[0]} and len(ev) == 3
    assert read_parts(f"{uri}-evaluate", "crossplay").num_rows == 5
    monkeypatch.chdir(tmp_path)
    assert analyze(uri) == 0
    md = (tmp_path / "tiny-analysis" / "report.md").read_text()
    assert "![cross-play of complete]" in md and "## Evaluation set `on_own`" in md
    assert evaluate(f"{s3}/runs/none", capsys=capsys)[0] == 2

"""``sketchsweep bench`` end to end at toy size: one JSON object, losses equal to the
straightforward implementation's, every measurement present and positive."""

from __future__ import annotations

import contextlib
import io
import json

import pytest
from sketchsweep_fakes import TINY

from sketchsweep.cli import main as cli_main


def main(argv: list[str]) -> int:
    """``sketchsweep bench ARGV`` in-process: its exit code."""
    return cli_main(["bench", *argv])


# Dropout off: the two iterations draw their masks in a different order.
TOY = ["canvas_size=32", "batch_size=4", "sender_width=8", "curve_samples=8", "feature_dropout=0",
       "pretrain_iterations=2"]


def _bench(*extra: str) -> dict:
    out = io.StringIO()
    sets = [a for kv in TOY for a in ("--set", kv)]
    argv = ["--preset", "quick", "--json", "--repeats", "1", "--device", "cpu", *sets, *extra]
    with contextlib.redirect_stdout(out):
        assert main(argv) == 0
    return json.loads(out.getvalue())  # exactly one JSON object on stdout


def test_bench_json_matches_straightforward_and_has_every_number():
    r = _bench("--scale-batches", "2,4", "--scale-canvases", "32")
    for key in (
        "iters_per_s", "ratio_vs_straightforward", "renderer_ratio", "achieved_flops",
        "peak_flops", "peak_rss_mb", "eval_games_per_s", "flops_per_iter", "split",
        "scaling", "device_name", "preset", "notes", "loss_max_abs_diff",
    ):  # fmt: skip
        assert key in r, key
    assert r["preset"] == "quick" and r["device"] == "cpu"
    assert r["loss_max_abs_diff"] < 1e-3
    assert set(r["straightforward"]["loss_diff"]) == {"actor_loss", "value_loss"}
    assert r["straightforward"]["replay_max_abs_diff"] < 1e-5  # the snapshot restores everything
    assert r["renderer"]["max_abs_diff_allpairs"] < 1e-4  # same formula, computed the slow way
    for key in ("iters_per_s", "ratio_vs_straightforward", "renderer_ratio", "achieved_flops",
                "peak_flops", "peak_rss_mb", "eval_games_per_s"):  # fmt: skip
        assert r[key] > 0, key
    # The straightforward iteration re-runs f_R many times per step: far more FLOPs.
    assert r["straightforward"]["flops_per_iter"] > 3 * r["flops_per_iter"]
    assert sum(v["pct"] for v in r["split"].values()) >= 99  # > 100 only if 'other' is clipped
    assert all(v["s"] >= 0 for v in r["split"].values())
    assert [(s["canvas"], s["batch"]) for s in r["scaling"]] == [(32, 2), (32, 4)]
    # beside the fresh pair, the pretrained sender at iteration 0, per sender step drawn
    t = r["trained"]
    assert t["iteration"] == 0 and 1 <= t["steps_drawn"] <= 8 and t["s_per_step_drawn"] > 0
    assert t["iter_time_s"] == pytest.approx(t["s_per_step_drawn"] * t["steps_drawn"], rel=0.5)
    assert r["s_per_step_drawn"] > 0
    assert all(s["iter_time_s"] > 0 and 1 <= s["steps_drawn"] <= 7 for s in r["scaling"])


def test_bench_losses_match_in_max_step():
    r = _bench("--set", "setting=max-step", "--scale-batches", "")
    assert r["loss_max_abs_diff"] < 1e-3
    assert "scaling" not in r


def test_bench_losses_match_with_bootstrap_last():
    """One-step: every game is at its last step, so the last wait's gamma v(X_T) is in every
    game's loss; the straightforward iteration must draw step T for it too."""
    r = _bench(
        "--set", "setting=one-step", "--set", "bootstrap_last=true", "--set", "timeout_reward=0",
        "--scale-batches", "",
    )  # fmt: skip
    assert r["loss_max_abs_diff"] < 1e-3


def test_bench_bad_arguments_exit_2(capsys):
    assert main(["--set", "no_such_field=1"]) == 2
    assert "no_such_field" in capsys.readouterr().err
    assert main(["--scale-batches", "a,b"]) == 2


@pytest.mark.slow
def test_bench_times_a_trials_checkpoint(tmp_path, toy_dataset, capsys):
    """``--state``: the checkpoint's own config and pair, at the checkpoint's iteration."""
    out = tmp_path / "exp"
    sets = [a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]
    assert cli_main(["trial", "--setting", "complete", "--seed", "0", "--gamma", "0.85",
                     "--dataset", str(toy_dataset), *sets, "--out", str(out)]) == 0
    capsys.readouterr()
    argv = ["--json", "--repeats", "1", "--device", "cpu", "--scale-batches", ""]
    assert main([*argv, "--state", str(out)]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["trained"]["iteration"] == TINY["iterations"]
    assert r["config"]["canvas_size"] == TINY["canvas_size"]
    assert main([*argv, "--state", str(tmp_path / "nowhere")]) == 2
    assert "no such file or folder" in capsys.readouterr().err
    assert main([*argv, "--state", str(out), "--set", "batch_size=2"]) == 2
    assert "--state takes its config from the checkpoint" in capsys.readouterr().err

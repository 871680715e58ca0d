import pytest
from toydata import toy_overrides

from trainables.config import ConfigError, make_config
from trainables.pretrain import pretrain, step_weights


def test_step_weights_by_hand():
    assert step_weights(4, "mean") == [0.25] * 4
    # Learning to Paint: -(sum_t 0.95^(t-1) (d_(t-1) - d_t)) = const + 0.05 d1 + 0.0475 d2 + 0.9025 d3
    assert step_weights(3, "discounted") == pytest.approx([0.05, 0.0475, 0.9025])
    assert sum(step_weights(7, "discounted")) == pytest.approx(1.0)


def test_unknown_weighting_is_refused():
    with pytest.raises(ConfigError, match="pretrain_weights"):
        make_config("quick", pretrain_weights="last")


@pytest.mark.parametrize("weights,norm", [("mean", "group"), ("discounted", "group"),
                                          ("mean", "batch")])
def test_pretraining_improves_reconstruction(toy_dataset, weights, norm):
    cfg = make_config("quick", **toy_overrides(toy_dataset, pretrain_iterations=60,
                                               pretrain_weights=weights, sender_norm=norm))
    _, report = pretrain(cfg)
    before, after = report["untrained"], report["pretrained"]
    if norm == "group":
        # (at 32 px a 2 px tolerance makes F1 easy for random strokes: the pixel error tells)
        assert after["l2"] < 0.6 * before["l2"], report
        assert after["precision"] > before["precision"], report
    else:
        # BatchNorm in eval (its running statistics) overdraws at first: recall, not the
        # pixel error, is what grows within 60 iterations (measured: f1 0.27 -> 0.60)
        assert after["f1"] > before["f1"] + 0.2, report
    steps = after["recall_by_step"]
    assert len(steps) == cfg.game.max_steps
    # strokes only ever add white: the lines covered can only grow step by step
    assert all(b >= a for a, b in zip(steps, steps[1:]))
    assert steps[-1] == pytest.approx(after["recall"], abs=1e-4)


def test_sender_key_takes_the_later_fields_only_off_their_defaults(toy_dataset):
    """The key's content is the dataset, the sender code's version and the sender's fields,
    the later fields only off their defaults; changing any of them gives another sender."""
    import hashlib
    import json

    from trainables.data import load_dataset
    from trainables.pretrain import KEY_FIELDS, SENDER_CODE, sender_key

    cfg = make_config("quick", **toy_overrides(toy_dataset))
    ds = load_dataset(cfg.data, size=cfg.agent.canvas_size)
    flat = cfg.to_flat()
    before = {"dataset": ds.fingerprint, "sketch_source": ds.sketch_source,
              "sender_code": SENDER_CODE, **{k: flat[k] for k in KEY_FIELDS}}
    old = hashlib.sha256(json.dumps(before, sort_keys=True).encode()).hexdigest()[:16]
    assert sender_key(cfg, ds) == old
    keys = {sender_key(make_config("quick", **toy_overrides(toy_dataset, **over)), ds)
            for over in ({}, {"pretrain_lr": 3e-4}, {"pretrain_seed": 7},
                         {"pretrain_threads": 2})}
    assert len(keys) == 4


def test_pretraining_runs_on_pretrain_threads_whatever_the_caller_set(
        toy_dataset, tmp_path, monkeypatch):
    """The sender's weights depend on the torch thread count, so pretraining always runs on
    ``pretrain_threads`` (a trial with threads=1 and the launcher with every core share one
    cache key, so they must share one sender), and the caller's count comes back after."""
    import torch

    import trainables.pretrain as pt
    from trainables.data import load_dataset

    monkeypatch.setenv("SKETCHSWEEP_CACHE", str(tmp_path))
    seen = []
    real = pt.pretrain

    def spy(cfg, **kw):
        seen.append(torch.get_num_threads())
        return real(cfg, **kw)

    monkeypatch.setattr(pt, "pretrain", spy)
    cfg = make_config("quick", **toy_overrides(toy_dataset, pretrain_iterations=2))
    ds = load_dataset(cfg.data, size=cfg.agent.canvas_size)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        pt.pretrained_sender(cfg, dataset=ds)
        assert seen == [1] and torch.get_num_threads() == 2
        two = make_config("quick", **toy_overrides(toy_dataset, pretrain_iterations=2,
                                                    pretrain_threads=2))
        torch.set_num_threads(1)
        pt.pretrained_sender(two, dataset=ds)
        assert seen == [1, 2] and torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


def test_pretrain_threads_must_be_positive():
    with pytest.raises(ConfigError, match="pretrain_threads: 0 is outside its domain: an integer"):
        make_config("quick", pretrain_threads=0)
    with pytest.raises(ConfigError, match="pretrain_lr: 0.0 is outside its domain: a finite"):
        make_config("quick", pretrain_lr=0)


def test_the_printed_report_gives_f1_and_leaves_the_pixel_error_to_the_json():
    """l2 rises as a sender learns to draw (a blank canvas has the least pixel error), so the
    line a user reads gives f1, its precision and recall, and no l2."""
    from trainables.pretrain import format_report

    u = {"l2": 0.0936, "precision": 0.60, "recall": 0.12, "f1": 0.206}
    p = {"l2": 0.1256, "precision": 0.61, "recall": 0.94, "f1": 0.742,
         "recall_by_step": [0.5, 0.94]}  # fmt: skip
    text = format_report({"untrained": u, "pretrained": p})
    assert text.splitlines() == [
        "held-out reconstruction (unseen-instance line drawings): untrained f1 0.206 -> "
        "pretrained f1 0.742 (precision 0.61, recall 0.94)",
        "recall of the lines after each step: 0.50 0.94",
    ]

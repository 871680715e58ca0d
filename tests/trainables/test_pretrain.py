import dataclasses
import hashlib
import json
from types import SimpleNamespace

import pytest
from toydata import toy_overrides

from trainables.config import (
    SENDER_SPEC_FIELDS,
    ConfigError,
    PretrainConfig,
    flatten,
    make_config,
)
from trainables.data import load_dataset
from trainables.pretrain import SENDER_CODE, pretrain, sender_key, step_weights

DS = SimpleNamespace(fingerprint="0123456789abcdef", sketch_source="xdog")
"""What sender_key reads of a dataset: its identity."""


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
    ds = load_dataset(cfg.data, size=cfg.renderer.canvas_size)
    _, report = pretrain(cfg.sender_spec, ds)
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


def test_the_sender_key_is_the_hash_of_the_spec_and_the_dataset():
    cfg = make_config("quick")
    content = {"dataset": DS.fingerprint, "sketch_source": DS.sketch_source,
               "sender_code": SENDER_CODE, "spec": dataclasses.asdict(cfg.sender_spec)}
    blob = json.dumps(content, sort_keys=True).encode()
    assert sender_key(cfg.sender_spec, DS) == hashlib.sha256(blob).hexdigest()[:16]
    assert sender_key(cfg.sender_spec, SimpleNamespace(fingerprint="f", sketch_source="xdog")) \
        != sender_key(cfg.sender_spec, DS)


def test_the_spec_holds_the_trials_values_under_their_flat_names():
    """SenderSpec's own fields (strokes_per_step, max_steps, sketch) are copied from the
    trial's parts: each must be the field of that name, so a search knows it decides the
    sender (SENDER_SPEC_FIELDS)."""
    cfg = make_config("quick", strokes_per_step=3, max_steps=4, sketch="canny", line_width=2.0)
    flat = cfg.to_flat()
    assert flatten(cfg.sender_spec) == {k: flat[k] for k in SENDER_SPEC_FIELDS}


def _other(value):
    """A different value of the same type (for a choice field, any other string)."""
    if isinstance(value, bool):
        return not value
    return value + 1 if isinstance(value, (int, float)) else value + "-other"


@pytest.mark.parametrize("name", SENDER_SPEC_FIELDS)
def test_every_field_of_the_spec_changes_the_key(name):
    spec = make_config("quick").sender_spec
    parts = {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)}
    for part, value in parts.items():
        if dataclasses.is_dataclass(value) and name in flatten(value):
            parts[part] = dataclasses.replace(value, **{name: _other(getattr(value, name))})
        elif part == name:
            parts[part] = _other(value)
    assert sender_key(type(spec)(**parts), DS) != sender_key(spec, DS)


def test_a_field_added_to_the_pretraining_part_changes_the_key():
    """The key hashes the spec's dataclasses, not a list of names: a new field of a part is in
    the key without anyone listing it, its value too."""
    spec = make_config("quick").sender_spec
    Wider = dataclasses.make_dataclass(
        "Wider", [("pretrain_momentum", float, dataclasses.field(default=0.9))],
        bases=(PretrainConfig,), frozen=True,
    )  # fmt: skip
    wider = dataclasses.replace(spec, pretrain=Wider(**dataclasses.asdict(spec.pretrain)))
    other = dataclasses.replace(wider, pretrain=dataclasses.replace(wider.pretrain,
                                                                    pretrain_momentum=0.5))
    keys = {sender_key(s, DS) for s in (spec, wider, other)}
    assert len(keys) == 3


@pytest.mark.parametrize("over", [{"lr": 3e-4}, {"wait_bias": -1.0}, {"sender_noise": 0.05},
                                  {"seed": 3}, {"backbone": "vgg16"}, {"setting": "one-step"},
                                  {"sender_lr": 1e-3}, {"train_classes": 20}])
def test_a_field_pretraining_does_not_read_leaves_the_key_alone(over):
    """Outside the spec nothing keys the sender (the dataset's split keys it through the
    dataset's fingerprint); one-step draws one step with complete's sender of T steps."""
    base = make_config("quick")
    assert make_config("quick", **over).sender_spec == base.sender_spec
    assert sender_key(make_config("quick", **over).sender_spec, DS) == sender_key(
        base.sender_spec, DS)


def test_pretraining_runs_on_pretrain_threads_whatever_the_caller_set(
        toy_dataset, tmp_path, monkeypatch):
    """The sender's weights depend on the torch thread count, so pretraining always runs on
    ``pretrain_threads`` (a trial with threads=1 and the launcher with every core share one
    cache key, so they must share one sender), and the caller's count comes back after."""
    import torch

    import trainables.pretrain as pt

    monkeypatch.setenv("SKETCHSWEEP_CACHE", str(tmp_path))
    seen = []
    real = pt.pretrain

    def spy(spec, ds, **kw):
        seen.append(torch.get_num_threads())
        return real(spec, ds, **kw)

    monkeypatch.setattr(pt, "pretrain", spy)
    cfg = make_config("quick", **toy_overrides(toy_dataset, pretrain_iterations=2))
    ds = load_dataset(cfg.data, size=cfg.renderer.canvas_size)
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

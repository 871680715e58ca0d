import math

import pytest
import torch
from toydata import toy_overrides

from trainables.config import make_config
from trainables.loop import run_trial
from trainables.results.sink import Sink
from trainables.trial import Trial


class MemorySink(Sink):
    def __init__(self):
        self.rows, self.eval_rows, self.sketches, self.states = [], [], {}, {}
        self.game_rows = {}

    def start(self, iteration, config):
        self.started = iteration

    def metrics(self, rows):
        self.rows += rows

    def evals(self, rows):
        self.eval_rows += rows

    def canvases(self, iteration, arrays):
        self.sketches[iteration] = arrays

    def games(self, iteration, rows):
        self.game_rows[iteration] = rows

    def checkpoint(self, state, iteration, last):
        self.states[iteration] = state


def _cfg(toy, **over):
    return make_config("quick", **toy_overrides(toy, **over))


@pytest.fixture(scope="module")
def trials(toy_dataset):
    return {s: Trial(_cfg(toy_dataset, setting=s)) for s in ("complete", "max-step", "one-step")}


def _batch(trial):
    return trial.random_batch("seen", 8, torch.Generator().manual_seed(0))


def test_frozen_ops_off_trains_the_same_weights(toy_dataset):
    """``frozen_ops: false`` (plain autograd through f_R) reaches the backbone and gives the
    same training steps bit for bit: it changes memory, not results."""
    states = {}
    for on in (True, False):
        trial = Trial(_cfg(toy_dataset, setting="complete", frozen_ops=on))
        assert trial.agents.backbone.frozen_ops is on and trial.agents.backbone.tail.frozen_ops is on
        out = [trial.train_step() for _ in range(2)]
        states[on] = ([o["actor_loss"] for o in out], trial.agents.sender.state_dict())
    assert states[True][0] == states[False][0]
    for k, v in states[True][1].items():
        assert torch.equal(v, states[False][1][k]), k


def test_max_step_never_decides_before_the_last_step(trials):
    from trainables.game import Play, rollout

    tr = trials["max-step"]
    play = Play(7, early_decision=False, must_choose_last=True, sample=True, noise=0.05)
    ro = rollout(tr.agents, _batch(tr), play)
    assert ro.done[:, :-1].sum() == 0 and ro.done[:, -1].all()
    m = ro.probs.shape[-1] - 1
    assert torch.equal(ro.probs[:, :-1, m], torch.ones(8, 6))  # forced to wait
    assert ro.probs[:, -1, m].max() == 0  # forced to choose (ours)
    assert (ro.game_steps == 7).all()
    # [ref]: at the last step the receiver's real M + 1 probabilities, so it may still wait
    ref = rollout(tr.agents, _batch(tr), Play(7, early_decision=False))
    assert torch.equal(ref.probs[:, :-1, m], torch.ones(8, 6))
    assert ref.probs[:, -1, m].min() > 0 and ref.done[:, -1].all()


def test_one_step_has_exactly_one_step(trials):
    tr = trials["one-step"]
    assert tr.cfg.steps == 1
    row = tr.train_step()
    assert row["train_steps"] == 1.0
    v = tr.validate()
    assert v["val_steps"] == 1.0 and math.isnan(v["val_acc_3"])


def test_complete_decides_early_and_masks(trials):
    from trainables.game import Play, rollout

    tr = trials["complete"]
    play = Play(7, sample=True, noise=0.05, with_values=True)
    ro = rollout(tr.agents, _batch(tr), play, torch.Generator().manual_seed(0))
    assert (ro.done.sum(1) == 1).all()  # every game ends exactly once
    steps = ro.game_steps
    assert steps.min() >= 1 and steps.max() <= 7
    # recorded until the last game ended [ref], with the extra step's value after it
    assert ro.probs.shape[1] == steps.max()
    assert ro.next_values[:, -1].abs().max() > 0


def test_bootstrap_last_values_the_last_wait_by_v_of_the_next_step(trials):
    """bootstrap_last: one-step draws step T = 1 for v_phi(X_1), the last wait's value."""
    from torch.func import functional_call

    from trainables.game import Play, rollout
    from trainables.render import Renderer
    from trainables.sender import coord_planes, sender_planes

    tr = trials["one-step"]
    a, batch = tr.agents, _batch(tr)
    a.eval()  # no dropout: the two rollouts see the same features
    plain = rollout(a, batch, Play(1, with_values=True))
    boot = rollout(a, batch, Play(1, with_values=True, bootstrap_last=True))
    a.train()
    assert torch.equal(plain.probs, boot.probs) and torch.equal(plain.values, boot.values)
    assert torch.equal(plain.next_values, torch.zeros(8, 1))  # past T - 1: 0
    # by hand: C_1 from step 0, C_2 from step 1 (t/T = 1), then v_phi(f(C_1), f(C_2))
    size = batch.sketch.shape[-1]
    coords = coord_planes(size)
    assert isinstance(a.renderer, Renderer)
    c0 = batch.sketch.new_zeros(8, 1, size, size)
    c1 = a.renderer(c0, a.sender(sender_planes(c0, batch.sketch, 0, 1, coords)))
    c2 = a.renderer(c1, a.sender(sender_planes(c1, batch.sketch, 1, 1, coords)))
    params = {k: v.detach() for k, v in a.value.named_parameters()}
    want = functional_call(
        a.value, params, (batch.context_feats, batch.sketch_feats, a.embed(c1), a.embed(c2))
    )
    assert torch.allclose(boot.next_values[:, 0], want, atol=1e-6)
    assert want.abs().max() > 0


def test_bootstrap_last_trains(toy_dataset):
    """The losses see gamma v(X_T) as the last wait's worth: finite, and not the timeout's."""
    runs = {}
    for boot in (False, True):
        tr = Trial(_cfg(toy_dataset, setting="one-step", timeout_reward=0.0, bootstrap_last=boot))
        runs[boot] = tr.train_step()
    assert all(math.isfinite(r["actor_loss"]) for r in runs.values())
    assert runs[True]["actor_loss"] != runs[False]["actor_loss"]


def test_wait_bias_shifts_only_the_wait_logit(trials):
    """wait_bias b: the wait logit moves by b, the image logits not at all; pi_R follows."""
    from trainables.receiver import Receiver

    plain = trials["complete"].agents.receiver
    biased = Receiver(plain.key.in_features, plain.key.out_features, wait_bias=-4.0,
                      scaled=plain.scale != 1.0)
    biased.load_state_dict(plain.state_dict())
    g = torch.Generator().manual_seed(1)
    keys = torch.randn(5, 3, plain.key.out_features, generator=g)
    prev, cur = torch.randn(2, 5, plain.key.in_features, generator=g)
    a, b = plain.logits(keys, prev, cur), biased.logits(keys, prev, cur)
    assert torch.equal(a[:, :3], b[:, :3])
    assert torch.allclose(b[:, 3], a[:, 3] - 4.0)
    # by hand: pi(wait) = e^(w - 4) / (sum_j e^(l_j) + e^(w - 4)), below the unbiased one
    want = a[:, 3].exp() * math.exp(-4) / (a[:, :3].exp().sum(1) + a[:, 3].exp() * math.exp(-4))
    assert torch.allclose(torch.softmax(b, -1)[:, 3], want, atol=1e-6)
    assert bool((want < torch.softmax(a, -1)[:, 3]).all())
    assert make_config("quick", wait_bias=-4).receiver.wait_bias == -4.0


@pytest.mark.parametrize("setting", ["sender-fixed", "retrieve"])
def test_fixed_sender_stays_bit_identical(toy_dataset, setting):
    tr = Trial(_cfg(toy_dataset, setting=setting))
    before = {k: v.clone() for k, v in tr.agents.sender.state_dict().items()}
    rec_before = {k: v.clone() for k, v in tr.agents.receiver.state_dict().items()}
    for _ in range(3):
        tr.train_step()
    after = tr.agents.sender.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)
    # the receiver did learn
    assert any(not torch.equal(rec_before[k], v) for k, v in tr.agents.receiver.state_dict().items())


def test_complete_updates_the_sender(toy_dataset):
    tr = Trial(_cfg(toy_dataset, setting="complete", warmup=0))
    before = {k: v.clone() for k, v in tr.agents.sender.state_dict().items()}
    tr.train_step()
    assert any(not torch.equal(before[k], v) for k, v in tr.agents.sender.state_dict().items())


@pytest.mark.parametrize("setting", ["complete", "cumulative"])
def test_resume_from_checkpoint_is_bit_identical(toy_dataset, setting):
    cfg = _cfg(toy_dataset, setting=setting, iterations=6, flush_every=3)
    straight = MemorySink()
    run_trial(cfg, [straight])
    resumed = MemorySink()
    run_trial(cfg, [resumed], state=straight.states[3])
    assert resumed.started == 3
    drop = ("iter_time_s",)
    a = [{k: v for k, v in r.items() if k not in drop} for r in straight.rows[3:]]
    b = [{k: v for k, v in r.items() if k not in drop} for r in resumed.rows]
    assert [r["iteration"] for r in b] == [4, 5, 6]
    for x, y in zip(a, b):
        for k in x:
            assert x[k] == y[k] or (isinstance(x[k], float) and math.isnan(x[k]) and math.isnan(y[k])), k
    assert [r["acc"] for r in straight.eval_rows if r["iteration"] == 6] == [
        r["acc"] for r in resumed.eval_rows if r["iteration"] == 6]


def test_run_trial_writes_rows_evals_and_canvases(toy_dataset):
    cfg = _cfg(toy_dataset, setting="complete", iterations=6)
    sink = MemorySink()
    last = run_trial(cfg, [sink])
    assert [r["iteration"] for r in sink.rows] == [1, 2, 3, 4, 5, 6]
    assert sorted(sink.sketches) == [0, 3, 6]  # at the start, every test_every, at the end
    seen = sink.sketches[6]
    assert seen["canvases"].shape == (15, 32, 32) and seen["canvases"].dtype.name == "uint8"
    assert {r["split"] for r in sink.eval_rows} == {"seen", "unseen_instance", "unseen_class"}
    assert not math.isnan(sink.rows[2]["val_acc"]) and math.isnan(sink.rows[0]["val_acc"])
    assert last["iteration"] == 6


@pytest.mark.slow
def test_tiny_trial_learns_above_chance():
    """Six emoji40 classes at 64 px, games of up to 3 steps: the machinery learns, the
    receiver clearly above chance (1/3) in 100 iterations (measured on seeds 0-7: seen 0.70
    to 0.82 at 100, from 0.23 to 0.47 at 0). (The drawn toy shapes are too alike for
    EfficientNet features.) On the rows where a receiver learns fast (ours; docs/fidelity.md):
    under the reference's it stays at chance in 200 iterations of 7 steps (0.00 seen with its
    waiting rule, 0.33 with a last wait priced -1), as `ceiling` says it learns slower."""
    cfg = make_config("quick", train_classes=6, unseen_classes=3, batch_size=16, val_batches=4,
                      pretrain_iterations=100, pretrain_batch=16, setting="sender-fixed",
                      max_steps=3, iterations=100, val_every=100, test_every=100,
                      flush_every=100, timeout_reward=-1.0, bootstrap_last=False,
                      backbone_input="imagenet", scale_logits=True, sender_norm="group",
                      mask_ended=True, strokes_per_step=5)  # the machinery, at five strokes a step
    sink = MemorySink()
    run_trial(cfg, [sink])
    first = [r for r in sink.eval_rows if r["iteration"] == 0 and r["split"] == "seen"][0]
    last = [r for r in sink.eval_rows if r["iteration"] == 100 and r["split"] == "seen"][0]
    assert last["acc"] > 0.5, (first, last)
    assert last["acc"] > first["acc"] + 0.1
    assert sink.rows[-1]["val_acc"] > 0.5


def test_test_games_follow_num_choices(toy_dataset):
    """--set num_choices=4 trains with 4 images and tests with 4 (it used to test with 3)."""
    cfg = _cfg(toy_dataset, setting="complete", num_choices=4, iterations=1, train_classes=4,
               unseen_classes=4, test_every=1, flush_every=1, val_every=1)
    sink = MemorySink()
    run_trial(cfg, [sink])
    rows = sink.game_rows[0]
    assert rows and all(len(r["context_classes"]) == 4 for r in rows)
    assert all(len(set(r["context_classes"])) == 4 for r in rows)  # four distinct classes
    assert all(len(p) == 5 for r in rows for p in r["probs"])  # pi_R over 4 images + wait


def test_value_init_zero_starts_v_at_zero_for_every_input(toy_dataset):
    """value_init: zero (an experiment of docs/experiments/waiting-rule.md): v_phi = 0 before
    any update."""
    zero, default = (Trial(_cfg(toy_dataset, value_init=v)) for v in ("zero", "default"))
    for tr in (zero, default):
        b = _batch(tr)
        v = tr.agents.value(b.context_feats, b.sketch_feats, b.context_feats[:, 0],
                            b.context_feats[:, 1])
        assert v.shape == (8,)
        if tr is zero:
            assert torch.equal(v, torch.zeros(8))
        else:
            assert v.abs().max() > 0


def test_a_new_setting_is_one_table_row(toy_dataset, monkeypatch):
    """A throwaway row of SETTING_TABLE (complete's rules with a frozen sender and one step)
    is a setting: the config accepts it and a trial plays it by the row's rules."""
    from trainables import config

    monkeypatch.setitem(
        config.SETTING_TABLE, "one-step-fixed", config.Setting(False, True, True, "surrogate")
    )
    tr = Trial(_cfg(toy_dataset, setting="one-step-fixed"))
    assert tr.cfg.steps == 1 and not tr.cfg.rules.sender_trained
    sender = {k: v.clone() for k, v in tr.agents.sender.state_dict().items()}
    before = {k: v.clone() for k, v in tr.agents.receiver.state_dict().items()}
    row = tr.train_step()
    assert math.isfinite(row["train_acc"]) and row["train_steps"] == 1.0, row
    after = tr.agents.sender.state_dict()
    assert all(torch.equal(sender[k], after[k]) for k in sender)  # frozen, as the row says
    moved = tr.agents.receiver.state_dict()
    assert any(not torch.equal(before[k], moved[k]) for k in before)

"""The reference implementation's bookkeeping, transcribed plainly, as the oracle of ours.

GitHub Janetalready/VisualCommunication (the code the paper ran), read for these tests:
``architectures_dreamer_v2.py`` (``Players.forward``: the mask/flag loop, the lambda-returns,
``total_loss``), ``architectures_dreamer_max.py`` (max-step's forced waits),
``architectures_retrieve_5stroke.py`` and ``architectures_cum.py`` (the REINFORCE settings),
and ``train_dreamer_add_class_gen.py`` (actor loss, value loss, lr updates). Written here for
CPU on small tensors; nothing of it is in the product. Each test plays our real ``rollout``
under the paper preset's rules, hands the reference's loop the same per-step receiver
probabilities, sampled actions and values, and checks that the losses and their gradients
agree to 1e-6.
"""

from __future__ import annotations

import math

import pytest
import torch

from trainables.agents import Agents
from trainables.config import make_config
from trainables.game import Batch, Play, rollout
from trainables.receiver import Receiver
from trainables.reinforce import reinforce_cumulative, reinforce_final
from trainables.render import Renderer
from trainables.sender import Sender
from trainables.surrogate import WaitRule, surrogate_losses
from trainables.trial import lr_schedule
from trainables.value import ValueNet

B, T, M, D, SIZE = 24, 4, 3, 8, 16
GAMMA, LAM, EPS = 0.85, 0.95, 1e-8
PAPER = make_config("paper")
RULE = WaitRule(PAPER.game.timeout_reward, PAPER.game.bootstrap_last, PAPER.game.mask_ended)
STEP_COST = 0.0  # [ref] --step_cost default; the paper preset's timeout_reward is -step_cost


class _Embed:
    """A tiny frozen f_R: a random linear map of the canvas to D features."""

    def __init__(self):
        self.w = torch.randn(SIZE * SIZE, D, generator=torch.Generator().manual_seed(5)) / 4

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return x.flatten(1) @ self.w


def _agents(seed: int) -> tuple[Agents, Batch]:
    torch.manual_seed(seed)
    rec = Receiver(D, 6)
    with torch.no_grad():  # peaked probabilities: some games choose at once, some wait
        rec.key.weight.mul_(4)
        rec.query.weight.mul_(4)
    agents = Agents(Sender(2, 4, "batch"), rec, ValueNet(D, 6), Renderer(SIZE, 1.0, 8), _Embed())
    agents.sender.freeze_norm()
    g = torch.Generator().manual_seed(seed)
    batch = Batch(
        sketch=torch.rand(B, 1, SIZE, SIZE, generator=g),
        sketch_feats=torch.randn(B, D, generator=g),
        context_feats=torch.randn(B, M, D, generator=g),
        target=torch.randint(0, M, (B,), generator=g),
    )
    return agents, batch


def _play(agents, batch, seed, steps=T, early=True):
    play = Play(steps, early_decision=early, must_choose_last=PAPER.game.must_choose_last,
                sample=True, with_values=True, grad_sender=True, bootstrap_last=True)
    gen = torch.Generator().manual_seed(seed)
    return rollout(agents, batch, play, gen, PAPER.game.timeout_reward)


def _mixed_seed(steps=T) -> int:
    """The first seed whose games include early choosers and games that wait to the end."""
    for seed in range(200):
        agents, batch = _agents(seed)
        ro = _play(agents, batch, seed, steps)
        gs = ro.game_steps
        if (gs == 1).any() and (gs == steps).any() and not ro.chose.all():
            if steps == 1 or ((gs > 1) & (gs < steps)).any():
                return seed
    raise AssertionError("no seed gives a mixed batch")


# ----------------------------------------------------------------------------- the reference


def ref_players_forward(probs, actions, values, target, max_step):
    """[ref] ``Players.forward``'s loop after the sender and receiver acted at each step i.

    probs [B, L, 4] (the receiver's, before its + eps), actions [B, L'] (its samples),
    values: a list of v_phi(X_i) [B], one more than the steps recorded (the extra step's).
    Returns (total_loss [B, L], returns [B, L], value_pred [B, L], L)."""
    b = probs.shape[0]
    game_size = probs.shape[-1]
    mask = torch.ones(b)
    total_reward, total_prob, total_value, total_mask = [], [], [], []
    flag = 1
    for i in range(max_step + 1):
        amax = actions[:, i] if i < actions.shape[1] else torch.full((b,), game_size - 1)
        reward = torch.where(amax < game_size - 1, (amax == target).float() * 2 - 1,
                             torch.tensor(-STEP_COST))
        step_reward = reward * mask
        total_value.append(values[i].view(-1, 1))
        if flag:
            total_reward.append(step_reward.view(-1, 1))
            total_prob.append(probs[:, i] + EPS)
            total_mask.append(mask)
        next_mask = mask * (amax == game_size - 1).float()
        if mask.sum() == 0:
            break
        if next_mask.sum() == 0 or i == (max_step - 1):
            flag = 0
        mask = next_mask
    value_pred = torch.cat(total_value[:-1], 1)
    imged_reward = torch.cat(total_reward, 1)
    next_values = torch.cat(total_value[1:], 1)
    last = next_values[:, -1]
    outputs = []
    next_mask = total_mask[1:] + [torch.zeros(b)]
    for index in reversed(range(len(total_mask))):
        inp = torch.where(next_mask[index] > 0,
                          imged_reward[:, index] + GAMMA * next_values[:, index] * (1 - LAM),
                          imged_reward[:, index])
        last = torch.where(total_mask[index] > 0, inp + GAMMA * LAM * last, value_pred[:, index])
        last = torch.where((next_mask[index] + total_mask[index]) == 1, imged_reward[:, index],
                           last)
        outputs.append(last)
    returns = torch.stack(list(reversed(outputs)), 1)
    total_loss = []
    for i in range(len(total_prob)):
        p = total_prob[i]
        reward = torch.tensor([[-1.0] * (game_size - 1) + [0.0]] * len(p))
        reward[torch.arange(len(p)), target] = 1
        if i == len(total_prob) - 1:
            final = torch.where(reward == 0, reward + GAMMA * next_values[:, i].view(-1, 1), reward)
        else:
            final = torch.where(reward == 0, reward + GAMMA * returns[:, i + 1].view(-1, 1), reward)
        total_loss.append((p * final).sum(1).view(-1, 1))
    return torch.cat(total_loss, 1), returns, value_pred, len(total_prob)


def ref_losses(total_loss, returns, recomputed_values):
    """[ref] train loop: actor -mean(total_loss); value -Normal(v, 1).log_prob(G).mean()."""
    actor = -torch.mean(total_loss)
    dist = torch.distributions.Normal(recomputed_values, 1)
    return actor, -dist.log_prob(returns.detach()).mean(dim=(0, 1))


def ref_lrs(o, iterations):
    """[ref] train loop: the lrs set before each iteration's optimiser step."""
    lr_s, lr_r, out = 0.0, o.lr, []
    for i in range(iterations):
        if i <= o.warmup:
            lr_s = o.sender_lr / o.warmup * i
        if i > o.warmup and o.warmup >= 0 and lr_r > o.receiver_lr_floor:
            frac = (i - o.warmup) / o.decay_every
            lr_r = o.lr * o.receiver_decay**frac
            lr_s = o.sender_lr * o.sender_decay**frac
        out.append((lr_s, lr_r))
    return out


# ----------------------------------------------------------------------------- the checks


def _values_list(ro):
    vals = [ro.frozen_values[:, i] for i in range(ro.probs.shape[1])]
    return vals + [ro.next_values[:, -1]]


def _grads(loss, params):
    return torch.autograd.grad(loss, params, retain_graph=True, allow_unused=True)


def _close_grads(ga, gb):
    for a, b in zip(ga, gb):
        if a is None or b is None:
            assert a is None or a.abs().max() < 1e-9
            assert b is None or b.abs().max() < 1e-9
            continue
        assert torch.allclose(a, b, atol=1e-6, rtol=1e-5), (a - b).abs().max()


@pytest.mark.parametrize("steps", [T, 1])
def test_complete_and_one_step_equal_the_reference(steps):
    seed = _mixed_seed(steps)
    agents, batch = _agents(seed)
    ro = _play(agents, batch, seed, steps)
    total, returns, value_pred, length = ref_players_forward(
        ro.probs, ro.actions, _values_list(ro), batch.target, steps
    )
    assert ro.probs.shape[1] == length  # the same steps recorded
    assert torch.equal(value_pred, ro.frozen_values)
    actor, value = surrogate_losses(
        ro.probs, batch.target, ro.rewards, ro.done, ro.frozen_values, ro.next_values,
        ro.values, ro.reached_last, GAMMA, LAM, RULE,
    )
    ref_actor, ref_value = ref_losses(total, returns, ro.values)
    assert abs(actor.item() - ref_actor.item()) < 1e-6
    assert abs(value.item() + 0.5 * math.log(2 * math.pi) - ref_value.item()) < 1e-6
    params = [*agents.sender.parameters(), *agents.receiver.parameters()]
    _close_grads(_grads(actor, params), _grads(ref_actor, params))
    vparams = list(agents.value.parameters())
    _close_grads(_grads(value, vparams), _grads(ref_value, vparams))
    # the batch really has what the reference's loop branches on
    assert (ro.game_steps == 1).any() and (~ro.chose).any()


def test_the_extra_step_is_the_one_after_the_last_recorded():
    """An early-stopped batch: every game chose before T - 1, v_phi(X_L) from step L."""
    for seed in range(200):
        agents, batch = _agents(seed)
        ro = _play(agents, batch, seed)
        if ro.probs.shape[1] < T:
            break
    else:
        raise AssertionError("no early-stopped batch")
    total, returns, _, length = ref_players_forward(
        ro.probs, ro.actions, _values_list(ro), batch.target, T
    )
    assert length == ro.probs.shape[1] < T
    ours = surrogate_losses(
        ro.probs, batch.target, ro.rewards, ro.done, ro.frozen_values, ro.next_values,
        ro.values, ro.reached_last, GAMMA, LAM, RULE,
    )[0]
    assert abs(ours.item() - ref_losses(total, returns, ro.values)[0].item()) < 1e-6


def test_max_step_equals_the_reference():
    """[ref] architectures_dreamer_max: before T - 1 a forced wait with constant
    probabilities (0, 0, 0, 1); at T - 1 the real 4-way probabilities."""
    agents, batch = _agents(3)
    ro = _play(agents, batch, 3, early=False)
    const = torch.tensor([0.0, 0.0, 0.0, 1.0])
    assert torch.equal(ro.probs[:, : T - 1], const.expand(B, T - 1, 4))
    assert ro.probs[:, -1, -1].min() > 0  # it may still wait at the last step
    forced = torch.cat([const.expand(B, T - 1, 4), ro.probs[:, -1:]], 1)
    total, returns, _, length = ref_players_forward(
        forced, ro.actions, _values_list(ro), batch.target, T
    )
    assert length == T
    actor = surrogate_losses(
        ro.probs, batch.target, ro.rewards, ro.done, ro.frozen_values, ro.next_values,
        ro.values, ro.reached_last, GAMMA, LAM, RULE,
    )[0]
    ref_actor = ref_losses(total, returns, ro.values)[0]
    assert abs(actor.item() - ref_actor.item()) < 1e-6
    params = list(agents.sender.parameters())
    _close_grads(_grads(actor, params), _grads(ref_actor, params))


def test_retrieve_equals_the_reference():
    """[ref] architectures_retrieve_5stroke: -r log pi_R(a) on the final canvas, r = -step_cost
    for a wait, mean over the batch."""
    agents, batch = _agents(4)
    ro = _play(agents, batch, 4, early=False)
    p_last, a_last = ro.probs[:, -1] + EPS, ro.actions[:, -1]
    r = torch.where(a_last < M, (a_last == batch.target).float() * 2 - 1, torch.tensor(-STEP_COST))
    ref = (-(r * torch.log(p_last.gather(1, a_last[:, None])[:, 0]))).mean()
    ours = reinforce_final(torch.log(ro.probs[:, -1].gather(1, a_last[:, None])[:, 0]),
                           ro.rewards[:, -1])
    assert abs(ours.item() - ref.item()) < 1e-6


def test_cumulative_equals_the_reference():
    """[ref] architectures_cum: step loss -r mask; discounted sums backwards; the loss is
    sum_t G_t log pi_R(a_t) per game, then the batch mean (an ended game adds nothing)."""
    seed = _mixed_seed()
    agents, batch = _agents(seed)
    play = Play(T, sample=True, grad_sender=True)
    ro = rollout(agents, batch, play, torch.Generator().manual_seed(seed), 0.0)
    mask = torch.ones(B)
    steps = []
    for i in range(ro.probs.shape[1]):
        amax = ro.actions[:, i]
        r = torch.where(amax < M, (amax == batch.target).float() * 2 - 1, torch.tensor(-STEP_COST))
        logp = torch.log((ro.probs[:, i] + EPS).gather(1, amax[:, None])[:, 0])
        steps.append((-r * mask, logp))
        mask = mask * (amax == M).float()
    running = torch.zeros(B)
    disc = [None] * len(steps)
    for i in reversed(range(len(steps))):
        running = running * GAMMA + steps[i][0]
        disc[i] = running
    ref = sum(disc[i] * steps[i][1] for i in range(len(steps))).mean()
    p = ro.probs.gather(2, ro.actions[..., None])[..., 0]
    ours = reinforce_cumulative(torch.log(p), ro.rewards, GAMMA)
    assert abs(ours.item() - ref.item()) < 1e-6
    params = [*agents.sender.parameters(), *agents.receiver.parameters()]
    _close_grads(_grads(ours, params), _grads(ref, params))


@pytest.mark.parametrize("preset", ["paper", "quick"])
def test_lr_schedule_equals_the_reference(preset):
    o = make_config(preset).optim
    n = min(o.iterations, 30_000) if preset == "paper" else o.iterations + 500
    ref = ref_lrs(o, n)
    for i in range(n):
        s, r = lr_schedule(o, i)
        assert abs(s - ref[i][0]) < 1e-12 and abs(r - ref[i][1]) < 1e-12, (i, (s, r), ref[i])


def test_lr_schedule_stops_decaying_with_the_receiver_floor():
    o = make_config("paper", lr=1e-4, warmup=10, decay_every=10, receiver_decay=0.5).optim
    ref = ref_lrs(o, 200)
    assert ref[-1][1] <= o.receiver_lr_floor < ref[-2][1] or ref[-1] == ref[-2]
    assert all(abs(lr_schedule(o, i)[k] - ref[i][k]) < 1e-15 for i in range(200) for k in (0, 1))

"""One batched rollout of the visual communication game (SPEC section 1, Algorithm 1).

All games of a batch advance together: the sender draws, the renderer composites, every new
canvas goes through f_R's trunk once; its tail (dropout, [ref]) runs again at each use by the
receiver and the value net. A game that has ended keeps being drawn, so there is no Python
loop over games. In training the recording stops once every game has ended, or at step T - 1,
as [ref]'s ``Players.forward`` does; the sender then draws one step more for the value of
waiting at the last recorded step.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.func import functional_call

from trainables.agents import Agents
from trainables.sender import coord_planes, explore, sender_planes


@dataclass
class Batch:
    sketch: torch.Tensor  # [B, 1, H, W] the sender's target line drawing f_S(I_S)
    sketch_feats: torch.Tensor  # [B, D] f_R trunk of the sketch (the value net's input [ref])
    context_feats: torch.Tensor  # [B, M, D] f_R trunk of the receiver's images
    target: torch.Tensor  # [B] position of the target in the context


@dataclass(frozen=True)
class Play:
    """How a rollout plays: what the game allows, and what the learner needs recorded."""

    steps: int  # T of this setting
    early_decision: bool = True  # False: a forced wait before the last step (max-step, retrieve)
    must_choose_last: bool = False  # without early decision: no wait at the last step (ours)
    noise: float = 0.0  # std of the sender's exploration
    sample: bool = False  # draw the receiver's action from pi_R (training), else argmax
    with_values: bool = False  # v_phi at every step, and the extra step for the last wait
    grad_sender: bool = False  # the sender's gradient through the canvases
    record_all: bool = False  # all T steps even after every game ended (evaluation, probes)
    bootstrap_last: bool = False  # at step T - 1 too, draw step T for v_phi(X_T)
    keep_canvases: bool = False  # keep every step's canvas (game viewer)


@dataclass
class Rollout:
    probs: torch.Tensor  # [B, R, M + 1] pi_R at each step (last = wait)
    actions: torch.Tensor  # [B, R] the receiver's action at each step
    done: torch.Tensor  # [B, R] bool: the game ends at this step
    rewards: torch.Tensor  # [B, R] +-1 at a choice, the timeout reward, 0 otherwise
    values: torch.Tensor | None  # [B, R] v_phi(X_t), inputs detached (for its regression)
    frozen_values: torch.Tensor | None  # [B, R] v_phi(X_t), parameters frozen, inputs live
    next_values: torch.Tensor | None  # [B, R] v_phi(X_{t+1}) likewise; 0 where not drawn
    kway: torch.Tensor  # [B, R] argmax among the M images alone (the k-step probe, ours)
    kway_all: torch.Tensor  # [B, R] argmax over all M + 1 actions ([ref]'s probe: wait fails)
    final_canvas: torch.Tensor  # [B, 1, H, W] the canvas each game ended on
    steps: int  # the game's T
    target: torch.Tensor  # [B]
    canvases: torch.Tensor | None = None  # [B, R, 1, H, W] with Play.keep_canvases

    @property
    def reached_last(self) -> bool:
        """The recording reached step T - 1."""
        return self.probs.shape[1] == self.steps

    @property
    def chose(self) -> torch.Tensor:
        """[B] bool: the receiver chose an image (did not wait to the end)."""
        m = self.probs.shape[-1] - 1
        return ((self.actions != m) & self.done).any(1)

    @property
    def game_steps(self) -> torch.Tensor:
        """[B] sender steps drawn before the game ended (1..T)."""
        return self.done.float().argmax(1) + 1

    @property
    def correct(self) -> torch.Tensor:
        """[B] bool: the receiver chose the target."""
        idx = self.done.float().argmax(1, keepdim=True)
        return self.chose & (self.actions.gather(1, idx)[:, 0] == self.target)


def _frozen(module: nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach() for k, v in module.named_parameters()}


def decide(
    logits: torch.Tensor,  # [B, M + 1] the receiver's, the wait last
    ended: torch.Tensor,  # [B] bool: games already over
    last: bool,
    target: torch.Tensor,  # [B]
    play: Play,
    generator: torch.Generator | None = None,
) -> tuple[torch.Tensor, ...]:
    """The receiver's move at one step: pi_R (forced waits without early decision), its action
    (sampled or greedy), and which games end now and with what reward (+1 right, -1 wrong, 0
    for a wait; the timeout's reward is priced by the caller). Returns (probs [B, M + 1], act,
    choose, done, reward), each [B]."""
    m = logits.shape[-1] - 1
    if not play.early_decision:
        allowed = torch.ones(m + 1, dtype=torch.bool, device=logits.device)
        if not last:
            allowed[:m] = False  # a forced wait: pi_R = (0, .., 0, 1), no gradient
        elif play.must_choose_last:
            allowed[m] = False
        logits = logits.masked_fill(~allowed, float("-inf"))
    probs = torch.softmax(logits, -1)
    if play.sample:
        act = torch.multinomial(probs.detach(), 1, generator=generator)[:, 0]
    else:
        act = probs.detach().argmax(-1)
    choose = act != m
    done = ~ended & (choose | last)
    reward = torch.where(done & choose, (act == target).float() * 2 - 1, 0.0)
    return probs, act, choose, done, reward


def rollout(
    agents: Agents, batch: Batch, play: Play, generator: torch.Generator | None = None,
    timeout_reward: float = 0.0,
) -> Rollout:
    """Play every game of ``batch`` for up to ``play.steps`` sender steps.

    ``timeout_reward``: the reward of waiting through the last step T - 1, a failed game.
    """
    steps = play.steps
    b, m = batch.context_feats.shape[:2]
    size = batch.sketch.shape[-1]
    dev = batch.sketch.device
    coords = coord_planes(size, dev)
    canvas = batch.sketch.new_zeros(b, 1, size, size)
    with torch.no_grad():
        prev_f = agents.embed(canvas[:1]).expand(b, -1)  # f_R(C_0): every blank canvas is alike
    view = agents.view
    fresh = agents.fresh_views
    keys = None if fresh else agents.receiver.context_keys(view(batch.context_feats))
    value_params = _frozen(agents.value) if play.with_values else None
    ended = torch.zeros(b, dtype=torch.bool, device=dev)
    final = canvas
    rec: dict[str, list[torch.Tensor]] = {
        k: [] for k in ("probs", "act", "done", "rew", "val", "fval", "kway", "kall", "canv")
    }

    def draw(canvas: torch.Tensor, t: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The sender's step t on ``canvas``: the new canvas and its f_R trunk features."""
        with torch.set_grad_enabled(play.grad_sender and torch.is_grad_enabled()):
            mu = agents.sender(sender_planes(canvas, batch.sketch, t, steps, coords))
            canvas_next = agents.renderer(canvas, explore(mu, play.noise, generator))
            return canvas_next, agents.embed(canvas_next)

    def frozen_value(prev_f: torch.Tensor, cur_f: torch.Tensor) -> torch.Tensor:
        """v_phi with its parameters frozen, its inputs not detached (the actor's term)."""
        ctx = (view(batch.context_feats), view(batch.sketch_feats), view(prev_f), view(cur_f))
        return functional_call(agents.value, value_params, ctx)

    for t in range(steps):
        canvas_next, cur_f = draw(canvas, t)
        k = agents.receiver.context_keys(view(batch.context_feats)) if fresh else keys
        logits = agents.receiver.logits(k, view(prev_f), view(cur_f))
        rec["kway"].append(logits[:, :m].detach().argmax(-1))
        rec["kall"].append(logits.detach().argmax(-1))
        last = t == steps - 1
        probs, act, choose, done, reward = decide(logits, ended, last, batch.target, play, generator)
        rec["probs"].append(probs)
        rec["act"].append(act)
        rec["done"].append(done)
        rec["rew"].append(torch.where(done & ~choose, timeout_reward, reward))
        if play.keep_canvases:
            rec["canv"].append(canvas_next.detach())
        if play.with_values:
            rec["fval"].append(frozen_value(prev_f, cur_f))
            feats = (batch.context_feats, batch.sketch_feats, prev_f.detach(), cur_f.detach())
            rec["val"].append(agents.value(*(view(f) for f in feats)))
        final = torch.where(done[:, None, None, None], canvas_next.detach(), final)
        ended = ended | done
        # As in the reference, a step's strokes get their gradient through this step's canvas
        # alone: the next step starts from a detached canvas (and its features).
        canvas, prev_f = canvas_next.detach(), cur_f.detach()
        if not play.record_all and not last and bool(ended.all()):
            break  # [ref]: no game left to play
    extra = None
    if play.with_values and (len(rec["probs"]) < steps or play.bootstrap_last):
        extra = frozen_value(prev_f, draw(canvas, len(rec["probs"]))[1])  # v_phi(X_R)
    return finish_rollout(rec, final, steps, batch.target, extra)


def finish_rollout(rec, final, steps, target, extra) -> Rollout:
    """The Rollout of per-step records (lists of [B] tensors by key: probs, act, done, rew,
    kway, kall; val, fval with values; canv with canvases); ``extra`` v_phi(X_R) or None."""
    stack = {k: torch.stack(v, 1) for k, v in rec.items() if v}
    values = frozen = next_values = None
    if "fval" in stack:
        values, frozen = stack["val"], stack["fval"]
        last = extra[:, None] if extra is not None else torch.zeros_like(frozen[:, :1])
        next_values = torch.cat([frozen[:, 1:], last], 1)
    return Rollout(
        probs=stack["probs"],
        actions=stack["act"],
        done=stack["done"],
        rewards=stack["rew"],
        values=values,
        frozen_values=frozen,
        next_values=next_values,
        kway=stack["kway"],
        kway_all=stack["kall"],
        final_canvas=final,
        steps=steps,
        target=target,
        canvases=stack.get("canv"),
    )

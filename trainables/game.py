"""One batched rollout of the visual communication game (SPEC section 1, Algorithm 1).

All games of a batch advance together: the sender draws, the renderer composites, every new
canvas is embedded by f_R once and reused by the receiver and the value net. A game that has
ended keeps being drawn (it is masked out of the losses), so there is no Python loop over
games and no host sync; on CPU the loop may stop once every game has ended and one step more
was drawn to bootstrap the value of waiting.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn
from torch.func import functional_call

from trainables.receiver import Receiver
from trainables.render import Renderer
from trainables.sender import Sender, coord_planes, explore, sender_planes
from trainables.value import ValueNet


@dataclass
class Batch:
    sketch: torch.Tensor  # [B, 1, H, W] the sender's target line drawing f_S(I_S)
    sender_feats: torch.Tensor  # [B, D] f_R(I_S)
    context_feats: torch.Tensor  # [B, M, D] f_R of the receiver's images
    target: torch.Tensor  # [B] position of the target in the context


@dataclass
class Rollout:
    probs: torch.Tensor  # [B, R, M + 1] pi_R at each step (last = wait)
    actions: torch.Tensor  # [B, R] the receiver's action at each step
    done: torch.Tensor  # [B, R] bool: the game ends at this step
    rewards: torch.Tensor  # [B, R] +-1 at a choice, 0 otherwise
    values: torch.Tensor | None  # [B, R] v_phi(X_t), inputs detached (for its regression)
    next_values: torch.Tensor | None  # [B, R] v_phi(X_{t+1}), parameters frozen, 0 past T - 1
    kway: torch.Tensor  # [B, R] the receiver's argmax among the M images alone (k-step probe)
    final_canvas: torch.Tensor  # [B, 1, H, W] the canvas each game ended on
    steps: int  # the game's T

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
        return self.chose & (self.actions.gather(1, idx)[:, 0] == self.target_)

    target_: torch.Tensor | None = None
    canvases: torch.Tensor | None = None  # [B, R, 1, H, W] each step's canvas (keep_canvases)


class Agents(nn.Module):
    """Sender, receiver and value net, with the frozen f_R and the renderer beside them."""

    def __init__(
        self,
        sender: Sender,
        receiver: Receiver,
        value: ValueNet,
        renderer: Renderer,
        embed: Callable[[torch.Tensor], torch.Tensor],
    ):
        super().__init__()
        self.sender, self.receiver, self.value = sender, receiver, value
        self.renderer = renderer
        self.embed = embed  # canvas [B, 1, H, W] -> f_R features [B, D] (frozen weights)


def _frozen(module: nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach() for k, v in module.named_parameters()}


def rollout(
    agents: Agents,
    batch: Batch,
    steps: int,
    *,
    early_decision: bool = True,
    noise: float = 0.0,
    sample: bool = False,
    with_values: bool = False,
    grad_sender: bool = False,
    stop_early: bool = False,
    timeout_reward: float = -1.0,
    bootstrap_last: bool = False,
    generator: torch.Generator | None = None,
    keep_canvases: bool = False,
) -> Rollout:
    """Play every game of ``batch`` for up to ``steps`` sender steps.

    early_decision False (max-step, retrieve): the receiver must wait until the last step and
    must choose there. ``sample``: draw the receiver's action from pi_R (training), else argmax.
    ``timeout_reward``: the reward of waiting through the last step, a failed game.
    ``bootstrap_last`` (with ``with_values``): when the games reach the last step T - 1, the
    sender draws step T too, for v_phi(X_T) alone: the value of waiting at T - 1.
    ``keep_canvases``: keep the canvas after every step in ``Rollout.canvases`` (game viewer).
    """
    b = batch.target.shape[0]
    m = batch.context_feats.shape[1]
    size = batch.sketch.shape[-1]
    dev = batch.sketch.device
    coords = coord_planes(size, dev)
    canvas = batch.sketch.new_zeros(b, 1, size, size)
    with torch.no_grad():
        prev_f = agents.embed(canvas[:1]).expand(b, -1)  # f_R(C_0): every blank canvas is alike
    keys = agents.receiver.context_keys(batch.context_feats)
    value_params = _frozen(agents.value) if with_values else None
    ended = torch.zeros(b, dtype=torch.bool, device=dev)
    final = canvas
    rec: dict[str, list[torch.Tensor]] = {
        k: [] for k in ("probs", "act", "done", "rew", "val", "nval", "kway", "canv")
    }

    def draw(canvas: torch.Tensor, t: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The sender's step t on ``canvas``: the new canvas and its f_R features."""
        with torch.set_grad_enabled(grad_sender and torch.is_grad_enabled()):
            mu = agents.sender(sender_planes(canvas, batch.sketch, t, steps, coords))
            canvas_next = agents.renderer(canvas, explore(mu, noise, generator))
            return canvas_next, agents.embed(canvas_next)

    def next_value(prev_f: torch.Tensor, cur_f: torch.Tensor) -> torch.Tensor:
        """v_phi with its parameters frozen, its inputs not detached (the actor's term)."""
        ctx = (batch.context_feats, batch.sender_feats, prev_f, cur_f)
        return functional_call(agents.value, value_params, ctx)

    for t in range(steps):
        canvas_next, cur_f = draw(canvas, t)
        logits = agents.receiver.logits(keys, prev_f, cur_f)
        last = t == steps - 1
        if not early_decision:
            allowed = torch.zeros(m + 1, dtype=torch.bool, device=dev)
            allowed[:m] = last
            allowed[m] = not last
            logits = logits.masked_fill(~allowed, float("-inf"))
        probs = torch.softmax(logits, -1)
        if sample:
            act = torch.multinomial(probs.detach(), 1, generator=generator)[:, 0]
        else:
            act = probs.detach().argmax(-1)
        choose = act != m
        done = ~ended & (choose | last)
        timeout = done & ~choose  # waited through the last step: a failure
        rec["probs"].append(probs)
        rec["act"].append(act)
        rec["done"].append(done)
        correct = act == batch.target
        reward = torch.where(done & choose, correct.float() * 2 - 1, 0.0)
        rec["rew"].append(torch.where(timeout, timeout_reward, reward))
        rec["kway"].append(logits[:, :m].detach().argmax(-1))
        if keep_canvases:
            rec["canv"].append(canvas_next.detach())
        if with_values:
            rec["nval"].append(next_value(prev_f, cur_f))
            rec["val"].append(
                agents.value(
                    batch.context_feats, batch.sender_feats, prev_f.detach(), cur_f.detach()
                )
            )
        final = torch.where(done[:, None, None, None], canvas_next.detach(), final)
        was_ended = ended
        ended = ended | done
        # As in the reference, a step's strokes get their gradient through this step's canvas
        # alone: the next step starts from a detached canvas (and its features).
        canvas, prev_f = canvas_next.detach(), cur_f.detach()
        if stop_early and bool(was_ended.all()) and not last:
            break  # every game ended before this step, which bootstrapped their waiting
    if with_values and bootstrap_last and len(rec["probs"]) == steps:
        rec["nval"].append(next_value(prev_f, draw(canvas, steps)[1]))  # v_phi(X_T)
    return _finish(rec, final, steps, batch.target, with_values)


def _finish(rec, final, steps, target, with_values) -> Rollout:
    stack = {k: torch.stack(v, 1) for k, v in rec.items() if v}
    values = next_values = None
    if with_values:
        values = stack["val"]
        # v_phi(X_{t+1}) is the value computed at step t + 1; past the last step T - 1, 0
        # unless the rollout drew step T for it (bootstrap_last).
        nv = stack["nval"]
        pad = torch.zeros_like(nv[:, :1])
        next_values = torch.cat([nv[:, 1:], pad], 1)[:, : stack["probs"].shape[1]]
    out = Rollout(
        stack["probs"],
        stack["act"],
        stack["done"],
        stack["rew"],
        values,
        next_values,
        stack["kway"],
        final,
        steps,
    )
    out.target_ = target
    out.canvases = stack.get("canv")
    return out

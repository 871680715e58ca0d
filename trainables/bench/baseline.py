"""The iteration ``sketchsweep bench`` compares ours with, written the straightforward way.

The way the reference code does it: f_R re-run every step on the raw context images and on
both canvases, once for the receiver and again for the value net; an all-pairs renderer (every
pixel against every curve sample point); all T steps drawn. Same weights, optimisers,
schedules and random streams as the trial it is given, so from one state both draw the same
batch and noise and their losses can be checked against each other.

torch is imported inside the functions (``sketchsweep --help`` must stay fast).
"""

from __future__ import annotations

from collections import defaultdict


def straightforward_step(trial, images) -> dict[str, float]:
    """One iteration like Trial.train_step, computed the way the reference code does it.

    Same weights, optimisers, schedules and random streams as ``trial`` (so from the same
    state it draws the same batch and noise); f_R re-run every step on raw images and canvases
    for the receiver and again for the value net; all-pairs renderer; steps recorded until
    every game ended, then one step more for the value of waiting there (as [ref]).
    ``images``: the seen split's raw images [N, 3, H, W] on the device.
    """
    cfg = trial.cfg
    lr_s, lr_r = trial.lrs(trial.iteration)
    for opt, lr in ((trial.opt_sender, lr_s), (trial.opt_receiver, lr_r)):
        for g in opt.param_groups:
            g["lr"] = lr
    sender_idx, ctx_idx, target = trial.sample_games("seen", cfg.optim.batch_size, trial.data_gen)
    batch = trial.make_batch("seen", sender_idx, ctx_idx, target)
    dev = trial.device
    trial.agents.train()
    ro = _straightforward_rollout(trial, batch, images[ctx_idx.to(dev)])
    actor, value = trial.losses(ro)
    trial.optimise(actor, value)
    return {"actor_loss": actor.item(), "value_loss": value.item()}


def _straightforward_rollout(trial, batch, ctx_img):
    """ctx_img [B, M, 3, H, W]: raw images, embedded again at every use."""
    import torch
    from torch.func import functional_call

    # torch comes with these: imported here, so that `sketchsweep --help` (which
    # registers bench) stays light (tests/sketchsweep/test_cli.py)
    from trainables.game import Play, decide, finish_rollout
    from trainables.render import allpairs_stroke_maps, composite
    from trainables.sender import coord_planes, explore, sender_planes

    a, cfg, dev = trial.agents, trial.cfg, trial.device
    r, steps, gen = a.renderer, cfg.steps, trial.play_gen
    rules = cfg.rules
    play = Play(  # the receiver's move is the rollout's own (game.decide)
        steps, early_decision=rules.early_decision,
        must_choose_last=cfg.game.must_choose_last, sample=True,
    )  # fmt: skip
    with_values = rules.learns_value
    b, m = ctx_img.shape[:2]
    size = batch.sketch.shape[-1]
    coords = coord_planes(size, dev)
    canvas = batch.sketch.new_zeros(b, 1, size, size)
    frozen = {k: v.detach() for k, v in a.value.named_parameters()}
    grad = trial.train_sender and torch.is_grad_enabled()
    ended = torch.zeros(b, dtype=torch.bool, device=dev)
    rec = defaultdict(list)

    def feats(x, live=False):
        """f_R, trunk and tail, on raw images or canvases: a fresh forward at every use."""
        with torch.set_grad_enabled(live and grad):
            return a.view(a.embed(x))

    def draw(canvas, t):
        with torch.set_grad_enabled(grad):
            mu = a.sender(sender_planes(canvas, batch.sketch, t, steps, coords))
            strokes = explore(mu, cfg.game.sender_noise, gen)
            return composite(canvas, strokes, r.size, r.sigma, r.samples, allpairs_stroke_maps)

    def value_inputs(prev, nxt):
        """The value net's own f_R pass over everything, every step."""
        v_ctx = feats(ctx_img.flatten(0, 1)).view(b, m, -1)
        return v_ctx, feats(batch.sketch), feats(prev), feats(nxt, live=True)

    for t in range(steps):
        nxt = draw(canvas, t)
        ctx_f = feats(ctx_img.flatten(0, 1)).view(b, m, -1)
        logits = a.receiver.logits(a.receiver.key(ctx_f), feats(canvas), feats(nxt, live=True))
        last = t == steps - 1
        probs, act, choose, done, reward = decide(logits, ended, last, batch.target, play, gen)
        rec["probs"].append(probs)
        rec["act"].append(act)
        rec["done"].append(done)
        rec["rew"].append(torch.where(done & ~choose, cfg.game.timeout_reward, reward))
        if with_values:
            v_ctx, v_img, v_prev, v_cur = value_inputs(canvas, nxt)
            rec["fval"].append(functional_call(a.value, frozen, (v_ctx, v_img, v_prev, v_cur)))
            rec["val"].append(a.value(*value_inputs(canvas, nxt.detach())))
        ended = ended | done
        canvas = nxt.detach()
        if not last and bool(ended.all()):
            break
    n = len(rec["probs"])
    extra = None
    if with_values and (n < steps or cfg.game.bootstrap_last):  # one step more for v_phi(X_R)
        extra = functional_call(a.value, frozen, value_inputs(canvas, draw(canvas, n)))
    rec["kway"] = rec["kall"] = [torch.zeros_like(x) for x in rec["act"]]  # no probe here
    return finish_rollout(rec, canvas, steps, batch.target, extra)

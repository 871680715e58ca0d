"""One trial: Algorithm 1 with the three optimisers and schedules of SPEC section 3.

``Trial`` holds the agents, the optimisers and every random stream, takes one training step,
validates, plays the fixed test games and saves or restores its whole state as bytes.
``loop.run_trial`` drives it. Nothing here knows of files or Ray.
"""

from __future__ import annotations

import io
import math
import time

import numpy as np
import torch

from trainables.agents import build_agents, features, to_tensor_images
from trainables.config import TrialConfig
from trainables.data import load_dataset
from trainables.game import Batch, Play, Rollout, rollout
from trainables.pretrain import pretrained_sender
from trainables.reinforce import reinforce_cumulative, reinforce_final
from trainables.results.columns import KSTEPS, SPLITS
from trainables.surrogate import WaitRule, surrogate_losses


class TrainingDiverged(RuntimeError):
    """A loss or a gradient became NaN or infinite; the message names the iteration and tensor."""


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(name)


TEST_CHUNK = 64
"""Test games played at once: a chunk of 256 adds ~380 MB to a quick trial's peak memory."""


def lr_schedule(o, i: int) -> tuple[float, float]:
    """(sender, receiver) lr at 0-based iteration i of OptimConfig ``o`` (Trial.lrs) [ref]."""
    if i <= o.warmup:
        warm = o.sender_lr * i / o.warmup if o.warmup else o.sender_lr
        return warm, o.lr
    # [ref] decays while the receiver's current lr (set the iteration before) is above the
    # floor: the last decayed iteration is the first whose receiver lr is at or below it.
    if o.lr <= o.receiver_lr_floor:
        stop = o.warmup
    elif o.receiver_decay >= 1:
        stop = i
    else:
        k_floor = math.log(o.receiver_lr_floor / o.lr) / math.log(o.receiver_decay)
        stop = o.warmup + max(1, math.ceil(k_floor * o.decay_every - 1e-9))
    k = (min(i, stop) - o.warmup) / o.decay_every
    return o.sender_lr * o.sender_decay**k, o.lr * o.receiver_decay**k


class Trial:
    """Everything a trial needs to continue: weights, optimisers, schedules, RNGs, iteration."""

    def __init__(
        self,
        cfg: TrialConfig,
        sender_init: bytes | dict | None = None,
        dataset=None,
        backbone=None,
    ):
        """``sender_init``: the pretrained sender's bytes or state dict (None: pretrain or load
        the cached one); ``dataset``: a loaded dataset (None: load cfg.data); ``backbone``: an
        f_R module to use instead of loading cfg.receiver.backbone (the bench's random weights)."""

        self.cfg = cfg
        self.device = resolve_device(cfg.device)
        torch.manual_seed(cfg.seed)
        size = cfg.renderer.canvas_size
        self.ds = dataset if dataset is not None else load_dataset(cfg.data, size=size)
        self.agents = build_agents(cfg, self.device, backbone)
        if sender_init is None:

            sender_init = pretrained_sender(cfg, dataset=self.ds)
        if not isinstance(sender_init, dict):
            sender_init = torch.load(io.BytesIO(sender_init), weights_only=True)
        self.agents.sender.load_state_dict(sender_init)
        self.agents.sender.freeze_norm()  # BatchNorm as pretrained, in eval for the game [ref]
        made: dict[int, dict[str, torch.Tensor]] = {}  # a split under two names: one copy
        self.splits = {}
        for name in SPLITS:
            split = getattr(self.ds, name)
            if id(split) not in made:
                made[id(split)] = self._split_tensors(split)
            self.splits[name] = made[id(split)]
        a = self.agents
        o = cfg.optim
        self.opt_sender = torch.optim.Adam(a.sender.parameters(), lr=o.sender_lr, betas=(0.9, 0.999))
        self.opt_receiver = torch.optim.Adam(a.receiver.parameters(), lr=o.lr, betas=(0.9, 0.999))
        self.opt_value = torch.optim.Adam(a.value.parameters(), lr=o.lr, betas=(0.9, 0.999))
        self.data_gen = torch.Generator().manual_seed(cfg.seed)
        self.play_gen = torch.Generator(self.device).manual_seed(cfg.seed + 1)
        self.iteration = 0
        self.train_sender = cfg.rules.sender_trained
        g = cfg.game
        self.rule = WaitRule(g.timeout_reward, g.bootstrap_last, g.mask_ended)

    # ---------------------------------------------------------------- data
    def _split_tensors(self, split) -> dict[str, torch.Tensor]:
        imgs = to_tensor_images(split.images, self.device)  # [N, 3, H, W]
        sk = torch.from_numpy(split.sketches).float().div(255)[:, None].to(self.device)
        labels = torch.from_numpy(np.asarray(split.labels)).long()
        classes = sorted(set(labels.tolist()))
        members = [torch.nonzero(labels == c)[:, 0] for c in classes]
        # [C, n] for random games; None where classes differ in size (an evaluation's pool of
        # another dataset's classes, which plays its fixed test games only)
        by_class = torch.stack(members) if len({len(m) for m in members}) == 1 else None
        return {
            "feats": features(self.agents.embed, imgs),
            "sketch_feats": features(self.agents.embed, sk),
            "sketch": sk,
            "labels": labels,
            "by_class": by_class,
        }

    def random_batch(self, split: str, size: int, gen: torch.Generator) -> Batch:
        """``size`` random games of ``split`` drawn with ``gen`` (sample_games, make_batch)."""
        return self.make_batch(split, *self.sample_games(split, size, gen))

    def sample_games(self, split: str, size: int, gen: torch.Generator):
        """Random games of ``split``: (sender image [B], context [B, M], target slot [B]),
        indices into the split; M distinct classes, a random target slot."""
        by_class = self.splits[split]["by_class"]
        if by_class is None:
            raise ValueError(f"split {split}'s classes differ in size: no random games of it")
        c, n = by_class.shape
        m = self.cfg.game.num_choices
        classes = torch.rand(size, c, generator=gen).argsort(1)[:, :m]  # [B, M] distinct
        inst = torch.randint(0, n, (size, m), generator=gen)
        target = torch.randint(0, m, (size,), generator=gen)
        ctx = by_class[classes, inst]  # [B, M] indices into the split
        t_cls = classes.gather(1, target[:, None])[:, 0]
        t_inst = inst.gather(1, target[:, None])[:, 0]
        if self.cfg.game.sender_image_distinct:
            s_inst = (t_inst + 1 + torch.randint(0, n - 1, (size,), generator=gen)) % n
        else:  # [ref]: drawn apart from the target image, the same one time in n
            s_inst = torch.randint(0, n, (size,), generator=gen)
        return by_class[t_cls, s_inst], ctx, target

    def make_batch(self, split: str, sender_idx, ctx_idx, target) -> Batch:
        """Games of ``split`` from indices: the sender's image [B], the context [B, M]."""
        sp, dev = self.splits[split], self.device
        sender_idx, ctx_idx = sender_idx.to(dev), ctx_idx.to(dev)
        return Batch(
            sp["sketch"][sender_idx], sp["sketch_feats"][sender_idx], sp["feats"][ctx_idx],
            target.to(dev),
        )

    def fixed_batch(self, split: str, g: dict[str, np.ndarray], rows) -> Batch:
        """The fixed test games ``g`` of ``split`` at ``rows`` (a slice or indices) as a Batch."""
        idx = (torch.as_tensor(g[k][rows]).long() for k in ("sender", "context", "target"))
        return self.make_batch(split, *idx)

    # ---------------------------------------------------------------- schedules
    def lrs(self, i: int) -> tuple[float, float]:
        """(sender, receiver) learning rates at 0-based iteration i, set before its step [ref]:
        the sender warms up as sender_lr * i / warmup; after warmup both decay, until the
        iteration after the receiver's lr first falls to the floor, when both stay."""
        return lr_schedule(self.cfg.optim, i)

    # ---------------------------------------------------------------- training
    def train_step(self) -> dict[str, float]:
        cfg, a = self.cfg, self.agents
        lr_s, lr_r = self.lrs(self.iteration)
        for opt, lr in ((self.opt_sender, lr_s), (self.opt_receiver, lr_r)):
            for g in opt.param_groups:
                g["lr"] = lr
        start = time.perf_counter()
        batch = self.random_batch("seen", cfg.optim.batch_size, self.data_gen)
        rules = cfg.rules
        play = Play(
            cfg.steps,
            early_decision=rules.early_decision,
            must_choose_last=cfg.game.must_choose_last,
            noise=cfg.game.sender_noise,
            sample=True,
            with_values=rules.learns_value,
            grad_sender=rules.sender_trained,
            bootstrap_last=cfg.game.bootstrap_last,
        )
        a.train()  # f_R's dropout on, in every training forward [ref]
        try:
            ro = rollout(a, batch, play, self.play_gen, cfg.game.timeout_reward)
        except RuntimeError as e:  # torch.multinomial refuses NaN/inf probabilities (CPU)
            if "probability tensor" not in str(e):
                raise
            raise TrainingDiverged(
                f"receiver probabilities are not finite at iteration {self.iteration + 1} "
                f"({self.cfg.name}): lower lr or check the data"
            ) from None
        actor, value = self.losses(ro)
        self._check("actor_loss", actor)
        self._check("value_loss", value)
        self.optimise(actor, value)
        return {
            "train_acc": ro.correct.float().mean().item(),
            "train_steps": ro.game_steps.float().mean().item(),
            "train_wait_first": ro.probs[:, 0, -1].mean().item(),
            "actor_loss": actor.item(),
            "value_loss": value.item(),
            "lr_sender": lr_s if self.train_sender else 0.0,
            "lr_receiver": lr_r,
            "iter_time_s": time.perf_counter() - start,
        }

    def losses(self, ro: Rollout) -> tuple[torch.Tensor, torch.Tensor]:
        """(actor loss, value loss) of a training rollout under this setting's objective."""
        g = self.cfg.game
        zero = ro.probs.new_zeros(())
        objective = self.cfg.rules.objective
        if objective == "reinforce_final":
            last = ro.probs[:, -1].gather(1, ro.actions[:, -1:])[:, 0]
            return reinforce_final(torch.log(last.clamp_min(1e-12)), ro.rewards[:, -1]), zero
        if objective == "reinforce_cumulative":
            p = ro.probs.gather(2, ro.actions[..., None])[..., 0]
            return reinforce_cumulative(torch.log(p.clamp_min(1e-12)), ro.rewards, g.gamma), zero
        return surrogate_losses(
            ro.probs, ro.target, ro.rewards, ro.done, ro.frozen_values, ro.next_values,
            ro.values, ro.reached_last, g.gamma, g.lam, self.rule,
        )

    def optimise(self, actor: torch.Tensor, value: torch.Tensor) -> None:
        """Back-propagate both losses, step the optimisers of the parts that learn, count it.

        One backward for both: [ref] steps the actor first and then fits v_phi in its own
        backward, which is the same update, since v_phi's parameters are frozen in the actor
        loss, the value loss sees detached canvases, and v_phi is stepped after either way."""
        for opt in (self.opt_sender, self.opt_receiver, self.opt_value):
            opt.zero_grad(set_to_none=True)
        (actor + value).backward()
        self.check_grads()
        if self.train_sender:
            self.opt_sender.step()
        self.opt_receiver.step()
        if self.cfg.rules.learns_value:
            self.opt_value.step()
        self.iteration += 1

    def _check(self, name: str, t: torch.Tensor) -> None:
        if not torch.isfinite(t).all():
            raise TrainingDiverged(
                f"{name} is {t.item()} at iteration {self.iteration + 1} "
                f"({self.cfg.name}): lower lr or check the data"
            )

    def check_grads(self) -> None:
        """TrainingDiverged if a gradient of the sender, receiver or value net is not finite."""
        for part in ("sender", "receiver", "value"):
            for n, p in getattr(self.agents, part).named_parameters():
                if p.grad is not None and not torch.isfinite(p.grad).all():
                    raise TrainingDiverged(
                        f"gradient of {part}.{n} is not finite at iteration "
                        f"{self.iteration + 1} ({self.cfg.name}): lower lr"
                    )

    # ---------------------------------------------------------------- evaluation
    @torch.no_grad()
    def play(
        self, batch: Batch, keep_canvases: bool = False, rules: TrialConfig | None = None
    ) -> Rollout:
        """Greedy games, dropout off, every step recorded (for the probes), under the game
        rules of ``rules`` (default this trial's config: cross-play plays by the receiver's)."""
        cfg = rules or self.cfg
        play = Play(
            cfg.steps,
            early_decision=cfg.rules.early_decision,
            must_choose_last=cfg.game.must_choose_last,
            record_all=True,
            keep_canvases=keep_canvases,
        )
        self.agents.eval()
        try:
            return rollout(self.agents, batch, play, timeout_reward=cfg.game.timeout_reward)
        finally:
            self.agents.train()

    def validate(self) -> dict[str, float]:
        """10 (val_batches) random seen batches, greedy; the k-step probes from the same games:
        ``val_acc_k`` the argmax among the M images, ``val_ref_acc_k`` over all M + 1 actions,
        a wait counting as a failure [ref]."""
        gen = torch.Generator().manual_seed(self.cfg.seed * 1_000_003 + self.iteration)
        acc, steps, wait = [], [], []
        kway: dict[str, list[float]] = {f"{p}_{k}": [] for p in ("val_acc", "val_ref_acc")
                                        for k in KSTEPS}
        for _ in range(self.cfg.val_batches):
            batch = self.random_batch("seen", self.cfg.optim.batch_size, gen)
            ro = self.play(batch)
            acc.append(ro.correct.float().mean().item())
            steps.append(ro.game_steps.float().mean().item())
            wait.append(ro.probs[:, 0, -1].mean().item())
            for k in KSTEPS:
                if k <= ro.kway.shape[1]:
                    hit = ro.kway[:, k - 1] == batch.target
                    kway[f"val_acc_{k}"].append(hit.float().mean().item())
                    hit = ro.kway_all[:, k - 1] == batch.target
                    kway[f"val_ref_acc_{k}"].append(hit.float().mean().item())
        out = {"val_acc": float(np.mean(acc)), "val_steps": float(np.mean(steps)),
               "val_wait_first": float(np.mean(wait))}
        for name, v in kway.items():
            out[name] = float(np.mean(v)) if v else math.nan
        return out

    def play_fixed(
        self, split: str, g: dict[str, np.ndarray], rules: TrialConfig | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Play the fixed test games ``g`` of ``split`` greedy, TEST_CHUNK at a time: (correct
        bool [N], steps int [N], final canvas [N, H, W]) on the CPU."""
        cor, stp, canv = [], [], []
        for lo in range(0, len(g["sender"]), TEST_CHUNK):
            ro = self.play(self.fixed_batch(split, g, slice(lo, lo + TEST_CHUNK)), rules=rules)
            cor.append(ro.correct.cpu())
            stp.append(ro.game_steps.cpu())
            canv.append(ro.final_canvas[:, 0].cpu())
        return torch.cat(cor), torch.cat(stp), torch.cat(canv)

    def test(self, games: dict[str, dict[str, np.ndarray]]) -> tuple[list[dict], dict]:
        """Play the fixed test games of each split in ``games`` (all three in training; an
        evaluation on another dataset may hold only unseen-class games); the canvases of the
        seen ones for conventions ({} without seen games)."""
        rows, arrays = [], {}
        for split in (s for s in SPLITS if s in games):
            g = games[split]
            sp = self.splits[split]
            n = len(g["sender"])
            cor_t, stp_t, canv_t = self.play_fixed(split, g)
            rows.append(
                {
                    "split": split,
                    "acc": cor_t.float().mean().item(),
                    "steps": stp_t.float().mean().item(),
                    "games": n,
                }
            )
            if split == "seen":
                arrays = {
                    "canvases": (canv_t.clamp(0, 1) * 255).round().to(torch.uint8).numpy(),
                    "labels": sp["labels"][torch.as_tensor(g["sender"]).long()].numpy(),
                    "sender": np.asarray(g["sender"], dtype=np.int64),
                    "steps": stp_t.numpy().astype(np.int64),
                    "correct": cor_t.numpy(),
                    "class_names": np.asarray(self.ds.train_classes),
                }
        return rows, arrays

    # ---------------------------------------------------------------- checkpoints
    def state(self) -> dict:
        """Everything the trial continues from, in memory: weights, optimisers, random streams,
        iteration. The tensors are the live ones: copy them to keep them (bench.split)."""
        a = self.agents
        return {
            "iteration": self.iteration,
            "sender": a.sender.state_dict(),
            "receiver": a.receiver.state_dict(),
            "value": a.value.state_dict(),
            "opt_sender": self.opt_sender.state_dict(),
            "opt_receiver": self.opt_receiver.state_dict(),
            "opt_value": self.opt_value.state_dict(),
            "data_gen": self.data_gen.get_state(),
            "play_gen": self.play_gen.get_state(),
            "torch_rng": torch.get_rng_state(),  # dropout's masks
            "cuda_rng": torch.cuda.get_rng_state() if self.device.type == "cuda" else None,
        }

    def load_state(self, st: dict) -> None:
        """Continue from ``st`` (``state``'s, or a checkpoint's). The optimisers keep its state
        tensors and update them in place."""
        a = self.agents
        a.sender.load_state_dict(st["sender"])
        a.receiver.load_state_dict(st["receiver"])
        a.value.load_state_dict(st["value"])
        self.opt_sender.load_state_dict(st["opt_sender"])
        self.opt_receiver.load_state_dict(st["opt_receiver"])
        self.opt_value.load_state_dict(st["opt_value"])
        self.data_gen.set_state(st["data_gen"])
        self.play_gen.set_state(st["play_gen"])
        if "torch_rng" in st:
            torch.set_rng_state(st["torch_rng"])
        if st.get("cuda_rng") is not None and self.device.type == "cuda":
            torch.cuda.set_rng_state(st["cuda_rng"])
        self.iteration = int(st["iteration"])

    def state_bytes(self) -> bytes:
        """A checkpoint: ``state`` and the config, as bytes."""
        buf = io.BytesIO()
        torch.save({**self.state(), "config": self.cfg.to_flat()}, buf)
        return buf.getvalue()

    def load_bytes(self, data: bytes) -> None:
        # On CPU: generator states must stay CPU byte tensors; load_state_dict moves the rest.
        self.load_state(torch.load(io.BytesIO(data), map_location="cpu", weights_only=False))

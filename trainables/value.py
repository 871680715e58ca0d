"""The value net v_phi(X_t) [ref] (SPEC section 2), on frozen f_R features.

As [ref]'s ``ValueModel``: the context images (projected, summed over the M images) and the
sender's sketch I^_S share one bias-free projection; C_t and C_{t+1} have one each; the four
100-d vectors are concatenated (400) -> 100 -> ELU -> 1.
"""

from __future__ import annotations

import torch
from torch import nn


class ValueNet(nn.Module):
    def __init__(self, feat_dim: int, embed_dim: int = 100, hidden: int = 100):
        super().__init__()
        self.image = nn.Linear(feat_dim, embed_dim, bias=False)  # [ref] lin1: context, sketch
        self.prev = nn.Linear(feat_dim, embed_dim, bias=False)  # [ref] lin2: C_t
        self.cur = nn.Linear(feat_dim, embed_dim, bias=False)  # [ref] lin3: C_{t+1}
        self.mlp = nn.Sequential(nn.Linear(4 * embed_dim, hidden), nn.ELU(), nn.Linear(hidden, 1))

    def forward(
        self,
        context_feats: torch.Tensor,  # [B, M, D]
        sketch_feats: torch.Tensor,  # [B, D] f_R(I^_S), the sender's input
        prev_feats: torch.Tensor,  # [B, D]  f_R(C_t)
        cur_feats: torch.Tensor,  # [B, D]  f_R(C_{t+1})
    ) -> torch.Tensor:
        h = torch.cat(
            [
                self.image(context_feats).sum(1),
                self.image(sketch_feats),
                self.prev(prev_feats),
                self.cur(cur_feats),
            ],
            -1,
        )
        return self.mlp(h).squeeze(-1)  # [B]

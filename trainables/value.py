"""The value net v_phi(X_t) [ref] (SPEC section 2), on frozen f_R features.

Context (projected, summed over the M images), sender image, C_t and C_{t+1}, each projected
to 100, concatenated (400) -> 100 -> ELU -> 1.
"""

from __future__ import annotations

import torch
from torch import nn


class ValueNet(nn.Module):
    def __init__(self, feat_dim: int, embed_dim: int = 100, hidden: int = 100):
        super().__init__()
        self.ctx = nn.Linear(feat_dim, embed_dim)
        self.img = nn.Linear(feat_dim, embed_dim)
        self.prev = nn.Linear(feat_dim, embed_dim)
        self.cur = nn.Linear(feat_dim, embed_dim)
        self.mlp = nn.Sequential(nn.Linear(4 * embed_dim, hidden), nn.ELU(), nn.Linear(hidden, 1))

    def forward(
        self,
        context_feats: torch.Tensor,  # [B, M, D]
        sender_feats: torch.Tensor,  # [B, D]
        prev_feats: torch.Tensor,  # [B, D]  f_R(C_t)
        cur_feats: torch.Tensor,  # [B, D]  f_R(C_{t+1})
    ) -> torch.Tensor:
        h = torch.cat(
            [
                self.ctx(context_feats).sum(1),
                self.img(sender_feats),
                self.prev(prev_feats),
                self.cur(cur_feats),
            ],
            -1,
        )
        return self.mlp(h).squeeze(-1)  # [B]

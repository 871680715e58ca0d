"""The receiver pi_R (SPEC section 2, eq. 2): bias-free K/Q projections of frozen f_R features.

logit_j = h^Q(C_{t+1}) . h^K(I_j) for the M context images, and the wait logit
h^Q(C_{t+1}) . h^K(C_t): the receiver waits when the new canvas still looks most like the old.
"""

from __future__ import annotations

import torch
from torch import nn


class Receiver(nn.Module):
    def __init__(
        self, feat_dim: int, embed_dim: int = 100, wait_bias: float = 0.0, scaled: bool = False
    ):
        super().__init__()
        self.wait_bias = float(wait_bias)  # a fixed offset of the wait logit, not learned
        self.key = nn.Linear(feat_dim, embed_dim, bias=False)  # g_R^K
        self.query = nn.Linear(feat_dim, embed_dim, bias=False)  # g_R^Q
        self.scale = embed_dim**-0.5 if scaled else 1.0

    def context_keys(self, context_feats: torch.Tensor) -> torch.Tensor:
        """context_feats: [B, M, D] -> keys [B, M, E], computed once per game."""
        return self.key(context_feats)

    def logits(
        self, keys: torch.Tensor, prev_feats: torch.Tensor, cur_feats: torch.Tensor
    ) -> torch.Tensor:
        """keys [B, M, E], canvas features [B, D] -> logits [B, M + 1] (last = wait)."""
        k = torch.cat([keys, self.key(prev_feats)[:, None]], 1)  # [B, M+1, E]
        q = self.query(cur_feats)  # [B, E]
        # [ref]: the raw dot product. ``scaled`` (ours, ReceiverConfig.scale_logits) multiplies it
        # by 1/sqrt(E), a reparametrisation that keeps large f_R features from saturating the
        # initial softmax.
        logits = torch.einsum("bme,be->bm", k, q)
        if self.scale != 1.0:
            logits = logits * self.scale
        if self.wait_bias:
            logits = torch.cat([logits[:, :-1], logits[:, -1:] + self.wait_bias], 1)
        return logits

"""The REINFORCE objectives of the retrieve and cumulative settings [ref] as pure functions.

Neither learns a value: the receiver's log-probability of its sampled action is weighted by
the reward it got (retrieve: the final choice alone) or by the discounted rewards still to
come (cumulative). Shapes: B games, R recorded steps.
"""

from __future__ import annotations

import torch


def reinforce_final(log_prob: torch.Tensor, reward: torch.Tensor) -> torch.Tensor:
    """retrieve [ref]: -r log pi_R(a) on the final canvas; log_prob, reward: [B]."""
    return -(reward * log_prob).mean()


def reinforce_cumulative(
    log_probs: torch.Tensor,  # [B, R] log pi_R(a_t) of the sampled actions
    rewards: torch.Tensor,  # [B, R], 0 after a game ended
    gamma: float,
) -> torch.Tensor:
    """cumulative [ref]: -(1/B) sum_{b, t} log pi_R(a_t) sum_{n>=t} gamma^{n-t} r_n.

    A step after its game ended has no reward to come, so it adds nothing."""
    steps = rewards.shape[1]
    ret = [rewards[:, -1]]
    for t in range(steps - 2, -1, -1):
        ret.append(rewards[:, t] + gamma * ret[-1])
    returns = torch.stack(ret[::-1], 1)
    return -(log_probs * returns).sum(1).mean()

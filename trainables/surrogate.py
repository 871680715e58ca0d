"""The learning objectives (SPEC section 3; paper eqs. 3-6, Algorithm 1) as pure functions.

Shapes: B games, R recorded steps, M context images. A game is *live* at step t if it had not
ended before t; it ends at the step its receiver chooses, or at the last step T - 1.
"""

from __future__ import annotations

import torch


def choice_rewards(target: torch.Tensor, num_choices: int) -> torch.Tensor:
    """r_j = +1 for the target, -1 for the other context images: [B, M]."""
    onehot = torch.nn.functional.one_hot(target, num_choices).float()
    return 2.0 * onehot - 1.0


def lambda_returns(
    rewards: torch.Tensor,  # [B, R] r_t: +-1 at a choice, 0 on wait
    next_values: torch.Tensor,  # [B, R] v_phi(X_{t+1}); 0 past the last step T - 1
    done: torch.Tensor,  # [B, R] bool: the game ends at t (choice, or wait at T - 1)
    gamma: float,
    lam: float,
) -> torch.Tensor:
    """G_t = r_t if the game ends at t, else r_t + gamma((1 - lam) v(X_{t+1}) + lam G_{t+1})."""
    steps = rewards.shape[1]
    out = [rewards[:, -1]]
    for t in range(steps - 2, -1, -1):
        cont = rewards[:, t] + gamma * ((1 - lam) * next_values[:, t] + lam * out[-1])
        out.append(torch.where(done[:, t], rewards[:, t], cont))
    return torch.stack(out[::-1], 1)


def live_mask(done: torch.Tensor) -> torch.Tensor:
    """[B, R] bool: steps up to and including the one where the game ended."""
    ended_before = torch.cumsum(done.long(), 1) - done.long()
    return ended_before == 0


def continuation(
    returns: torch.Tensor, next_values: torch.Tensor, done: torch.Tensor
) -> torch.Tensor:
    """What waiting at t is worth: G_{t+1} where the game went on, v_phi(X_{t+1}) where it ended."""
    nxt = torch.cat([returns[:, 1:], torch.zeros_like(returns[:, :1])], 1)
    return torch.where(done, next_values, nxt)


def expected_value(
    probs: torch.Tensor,  # [B, R, M + 1] pi_R, last = wait
    target: torch.Tensor,  # [B]
    wait_value: torch.Tensor,  # [B, R] what waiting is worth: gamma G_{t+1} (see continuation)
) -> torch.Tensor:
    """eq. 3: V_t = sum_j pi_R(j) r_j + pi_R(wait) gamma G_{t+1}, analytic over pi_R: [B, R]."""
    m = probs.shape[-1] - 1
    r = choice_rewards(target, m)[:, None, :]  # [B, 1, M]
    return (probs[..., :m] * r).sum(-1) + probs[..., m] * wait_value


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    mask = mask.to(x.dtype)
    return (x * mask).sum() / mask.sum().clamp_min(1.0)


def surrogate_losses(
    probs: torch.Tensor,  # [B, R, M + 1]
    target: torch.Tensor,  # [B]
    rewards: torch.Tensor,  # [B, R]
    done: torch.Tensor,  # [B, R]
    next_values: torch.Tensor,  # [B, R] v_phi(X_{t+1}), differentiable in its inputs
    values: torch.Tensor,  # [B, R] v_phi(X_t) for the regression (inputs detached)
    gamma: float,
    lam: float,
    timeout_reward: float | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(actor loss = -mean V_t over live steps, value loss = MSE(v_phi(X_t), G_t detached)).

    ``timeout_reward``: when the last recorded step is the game's last step T - 1, waiting
    there ends the game as a failure with this reward instead of a discounted future.
    """
    live = live_mask(done)
    returns = lambda_returns(rewards, next_values, done, gamma, lam)
    wait = gamma * continuation(returns, next_values, done)
    if timeout_reward is not None:
        wait = torch.cat([wait[:, :-1], torch.full_like(wait[:, -1:], timeout_reward)], 1)
    v = expected_value(probs, target, wait)
    actor = -masked_mean(v, live)
    value = masked_mean((values - returns.detach()) ** 2, live)
    return actor, value


def reinforce_final(log_prob: torch.Tensor, reward: torch.Tensor) -> torch.Tensor:
    """retrieve [ref]: -r log pi_R(a) on the final canvas; log_prob, reward: [B]."""
    return -(reward * log_prob).mean()


def reinforce_cumulative(
    log_probs: torch.Tensor,  # [B, R] log pi_R(a_t) of the sampled actions
    rewards: torch.Tensor,  # [B, R]
    done: torch.Tensor,  # [B, R]
    gamma: float,
) -> torch.Tensor:
    """cumulative [ref]: -mean over live steps of log pi_R(a_t) sum_{n>=t} gamma^{n-t} r_n."""
    steps = rewards.shape[1]
    ret = [rewards[:, -1]]
    for t in range(steps - 2, -1, -1):
        ret.append(rewards[:, t] + gamma * ret[-1])
    returns = torch.stack(ret[::-1], 1)
    return -masked_mean(log_probs * returns, live_mask(done))

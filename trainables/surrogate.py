"""The surrogate objective (SPEC section 3; paper eqs. 3-6, Algorithm 1) as pure functions: the
lambda-returns, the price of waiting, the expected value V_t of eq. 3 and the value loss.
The REINFORCE objectives of retrieve and cumulative are ``reinforce.py``.

Shapes: B games, R recorded steps, M context images. A game is *live* at step t if it had not
ended before t; it ends at the step its receiver chooses, or at the last step T - 1 (a
timeout). A rollout records steps until every game has ended [ref], so R <= T.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class WaitRule:
    """How waiting is priced: the one place that says it (docs/fidelity.md, row "waiting").

    ``timeout_reward``: the reward of waiting through the last step T - 1 (a failed game); the
    returns see it. ``bootstrap_last``: the actor values that last wait by gamma v_phi(X_T)
    instead of by ``timeout_reward`` [ref: timeout_reward 0, bootstrap_last true].
    ``mask_ended``: steps after a game ended are left out of the means (ours); [ref] averages
    over every (game, step) recorded, an ended game's wait valued gamma v_phi at that step.
    """

    timeout_reward: float = 0.0
    bootstrap_last: bool = True
    mask_ended: bool = False


def choice_rewards(target: torch.Tensor, num_choices: int) -> torch.Tensor:
    """r_j = +1 for the target, -1 for the other context images: [B, M]."""
    onehot = torch.nn.functional.one_hot(target, num_choices).float()
    return 2.0 * onehot - 1.0


def live_mask(done: torch.Tensor) -> torch.Tensor:
    """[B, R] bool: steps up to and including the one where the game ended."""
    ended_before = torch.cumsum(done.long(), 1) - done.long()
    return ended_before == 0


def lambda_returns(
    rewards: torch.Tensor,  # [B, R] r_t: +-1 at a choice, the timeout reward, 0 on wait
    next_values: torch.Tensor,  # [B, R] v_phi(X_{t+1})
    done: torch.Tensor,  # [B, R] bool: the game ends at t (choice, or wait at T - 1)
    values: torch.Tensor,  # [B, R] v_phi(X_t): the return of a step after the game ended [ref]
    gamma: float,
    lam: float,
) -> torch.Tensor:
    """G_t = r_t where the game ends at t (or at the last recorded step), v_phi(X_t) where it
    had ended before, else r_t + gamma ((1 - lam) v_phi(X_{t+1}) + lam G_{t+1})."""
    live = live_mask(done)
    out = [torch.where(live[:, -1], rewards[:, -1], values[:, -1])]
    for t in range(rewards.shape[1] - 2, -1, -1):
        cont = rewards[:, t] + gamma * ((1 - lam) * next_values[:, t] + lam * out[-1])
        g = torch.where(done[:, t], rewards[:, t], cont)
        out.append(torch.where(live[:, t], g, values[:, t]))
    return torch.stack(out[::-1], 1)


def price_waiting(
    rewards: torch.Tensor,  # [B, R]
    done: torch.Tensor,  # [B, R]
    values: torch.Tensor,  # [B, R] v_phi(X_t), parameters frozen, inputs live
    next_values: torch.Tensor,  # [B, R] v_phi(X_{t+1}); at R - 1 the extra step's, or 0
    reached_last: bool,  # the recording reached step T - 1
    gamma: float,
    lam: float,
    rule: WaitRule,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(returns G [B, R], the value of waiting at each step [B, R]).

    Waiting at t < R - 1 is worth gamma G_{t+1} (for a game that ended at t, G_{t+1} is
    v_phi(X_{t+1})); at the last recorded step gamma v_phi(X_R), except at step T - 1 without
    ``bootstrap_last``, where it is the timeout reward.
    """
    returns = lambda_returns(rewards, next_values, done, values, gamma, lam)
    if reached_last and not rule.bootstrap_last:
        last = torch.full_like(next_values[:, -1:], rule.timeout_reward)
    else:
        last = gamma * next_values[:, -1:]
    return returns, torch.cat([gamma * returns[:, 1:], last], 1)


def expected_value(
    probs: torch.Tensor,  # [B, R, M + 1] pi_R, last = wait
    target: torch.Tensor,  # [B]
    wait_value: torch.Tensor,  # [B, R] what waiting is worth (price_waiting)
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
    frozen_values: torch.Tensor,  # [B, R] v_phi(X_t), parameters frozen, inputs live
    next_values: torch.Tensor,  # [B, R] v_phi(X_{t+1}), likewise
    values: torch.Tensor,  # [B, R] v_phi(X_t) for the regression (inputs detached)
    reached_last: bool,
    gamma: float,
    lam: float,
    rule: WaitRule,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(actor loss = -mean V_t, value loss = 0.5 mean (v_phi(X_t) - G_t)^2, G_t detached [ref]).

    The means run over live steps with ``rule.mask_ended``, else over all B x R [ref].
    """
    returns, wait = price_waiting(
        rewards, done, frozen_values, next_values, reached_last, gamma, lam, rule
    )
    v = expected_value(probs, target, wait)
    sq = 0.5 * (values - returns.detach()) ** 2  # a unit Normal's negative log-prob [ref]
    if rule.mask_ended:
        live = live_mask(done)
        return -masked_mean(v, live), masked_mean(sq, live)
    return -v.mean(), sq.mean()


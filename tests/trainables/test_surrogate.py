import torch

from trainables.surrogate import (
    WaitRule,
    expected_value,
    lambda_returns,
    live_mask,
    price_waiting,
    surrogate_losses,
)

MASKED = WaitRule(timeout_reward=0.0, bootstrap_last=True, mask_ended=True)


def test_lambda_returns_by_hand():
    rewards = torch.tensor([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
    done = torch.tensor([[False, False, True], [True, False, False]])
    nv = torch.tensor([[0.2, 0.4, 0.0], [0.5, 0.1, 0.0]])
    vals = torch.tensor([[9.0, 9.0, 9.0], [9.0, 0.7, 0.3]])
    g = lambda_returns(rewards, nv, done, vals, gamma=0.9, lam=0.5)
    # game 0: G2 = 1; G1 = 0.9 (0.5 * 0.4 + 0.5 * 1) = 0.63; G0 = 0.9 (0.5 * 0.2 + 0.5 * 0.63)
    assert torch.allclose(g[0], torch.tensor([0.3735, 0.63, 1.0]))
    # game 1 ended at step 0 with -1; after that its return is v_phi(X_t) [ref]
    assert torch.allclose(g[1], torch.tensor([-1.0, 0.7, 0.3]))


def test_live_mask_and_the_price_of_waiting():
    done = torch.tensor([[False, True, False], [False, False, True]])
    assert live_mask(done).tolist() == [[True, True, False], [True, True, True]]
    rewards = torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    vals = torch.tensor([[0.5, 0.6, 0.8], [0.1, 0.2, 0.3]])
    nv = torch.tensor([[0.6, 0.8, 0.9], [0.2, 0.3, 0.4]])
    ret, wait = price_waiting(rewards, done, vals, nv, True, 0.5, 1.0, WaitRule(-1.0, True))
    # lam = 1: G = r where the game ends, v(X_t) after, else r + gamma G_{t+1}
    assert torch.allclose(ret, torch.tensor([[0.5, 1.0, 0.8], [0.0, 0.0, 0.0]]))
    # waiting is worth gamma G_{t+1}, and at the last step gamma v(X_T) (bootstrap_last)
    assert torch.allclose(wait, torch.tensor([[0.5, 0.4, 0.45], [0.0, 0.0, 0.2]]))
    _, timed = price_waiting(rewards, done, vals, nv, True, 0.5, 1.0, WaitRule(-1.0, False))
    assert timed[:, -1].tolist() == [-1.0, -1.0]  # without bootstrap: the timeout reward
    _, early = price_waiting(rewards, done, vals, nv, False, 0.5, 1.0, WaitRule(-1.0, False))
    assert torch.allclose(early[:, -1], 0.5 * nv[:, -1])  # before T - 1: the extra step


def test_expected_value_by_hand():
    probs = torch.tensor([[[0.5, 0.2, 0.1, 0.2]]])  # M = 3, wait last
    target = torch.tensor([0])
    cont = torch.tensor([[0.6]])
    v = expected_value(probs, target, 0.85 * cont)
    assert abs(v.item() - (0.5 - 0.2 - 0.1 + 0.2 * 0.85 * 0.6)) < 1e-6


def test_expected_value_equals_monte_carlo():
    gen = torch.Generator().manual_seed(0)
    probs = torch.softmax(torch.randn(4, 3, 4, generator=gen), -1)
    target = torch.tensor([0, 1, 2, 1])
    cont = torch.rand(4, 3, generator=gen) * 2 - 1
    gamma = 0.85
    exact = expected_value(probs, target, gamma * cont)
    n = 200_000
    acts = torch.multinomial(probs.view(-1, 4), n, replacement=True, generator=gen).view(4, 3, n)
    r = torch.where(acts == target[:, None, None], 1.0, -1.0)
    sample = torch.where(acts == 3, gamma * cont[..., None], r).mean(-1)
    assert torch.allclose(exact, sample, atol=0.01)


def test_surrogate_masks_ended_games():
    probs = torch.softmax(torch.randn(2, 3, 4), -1).requires_grad_(True)
    target = torch.tensor([1, 2])
    done = torch.tensor([[True, False, False], [False, False, True]])
    rewards = torch.tensor([[1.0, 0, 0], [0, 0, -1.0]])
    nv = torch.rand(2, 3)
    vals = torch.rand(2, 3)
    fv = torch.rand(2, 3)
    actor, value = surrogate_losses(
        probs, target, rewards, done, fv, nv, vals, True, 0.85, 0.95, MASKED
    )
    actor.backward()
    # steps after game 0 ended get no gradient
    assert probs.grad[0, 1:].abs().sum() == 0
    assert probs.grad[1].abs().sum() > 0
    # value loss: 0.5 mean over the 4 live (game, step) pairs
    g = lambda_returns(rewards, nv, done, fv, 0.85, 0.95)
    live = live_mask(done)
    assert abs(value.item() - 0.5 * ((vals - g)[live] ** 2).mean().item()) < 1e-6
    # unmasked [ref]: every (game, step) counts, the ended game's steps too
    probs.grad = None
    actor, value = surrogate_losses(
        probs, target, rewards, done, fv, nv, vals, True, 0.85, 0.95, WaitRule()
    )
    actor.backward()
    assert probs.grad[0, 1:].abs().sum() > 0
    assert abs(value.item() - 0.5 * ((vals - g) ** 2).mean().item()) < 1e-6


def test_surrogate_gradient_finite_differences():
    torch.manual_seed(0)
    logits = torch.randn(2, 3, 4, dtype=torch.float64, requires_grad=True)
    nv = torch.rand(2, 3, dtype=torch.float64, requires_grad=True)
    target = torch.tensor([0, 2])
    done = torch.tensor([[False, True, False], [False, False, True]])
    rewards = torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0]], dtype=torch.float64)
    vals = torch.zeros(2, 3, dtype=torch.float64)

    def f(lg, v):
        fv = torch.cat([v[:, :1], v[:, :-1]], 1)
        return surrogate_losses(
            torch.softmax(lg, -1), target, rewards, done, fv, v, vals, True, 0.85, 0.95, WaitRule()
        )[0]

    assert torch.autograd.gradcheck(f, (logits, nv))


def test_timeout_reward_prices_waiting_at_the_last_step():
    probs = torch.tensor([[[0.1, 0.1, 0.1, 0.7]]])
    args = (torch.tensor([0]), torch.tensor([[-1.0]]), torch.tensor([[True]]),
            torch.zeros(1, 1), torch.zeros(1, 1), torch.zeros(1, 1), True, 0.85, 0.95)
    no_cost = surrogate_losses(probs, *args, WaitRule(0.0, False))[0]
    cost = surrogate_losses(probs, *args, WaitRule(-1.0, False))[0]
    assert abs(no_cost.item() - 0.1) < 1e-6  # -(0.1 - 0.1 - 0.1)
    assert abs(cost.item() - (0.1 + 0.7)) < 1e-6  # waiting now costs -1 with p = 0.7

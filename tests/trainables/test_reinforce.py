import torch

from trainables.reinforce import reinforce_cumulative, reinforce_final


def test_reinforce_final_by_hand():
    logp = torch.log(torch.tensor([0.5, 0.25]))
    loss = reinforce_final(logp, torch.tensor([1.0, -1.0]))
    # -(1/B) sum_b r_b log pi_R(a_b)
    expect = -(torch.log(torch.tensor(0.5)) - torch.log(torch.tensor(0.25))) / 2
    assert abs(loss.item() - expect.item()) < 1e-6


def test_reinforce_cumulative_by_hand():
    logp = torch.log(torch.tensor([[0.5, 0.25, 0.9]]))
    rewards = torch.tensor([[0.0, 1.0, 0.0]])
    loss = reinforce_cumulative(logp, rewards, gamma=0.5)
    # steps 0, 1: returns 0.5 and 1; step 2 (ended) has none; summed over steps [ref]
    expect = -(0.5 * torch.log(torch.tensor(0.5)) + 1.0 * torch.log(torch.tensor(0.25)))
    assert abs(loss.item() - expect.item()) < 1e-6

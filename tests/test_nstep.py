"""n-step returns (``dqn.n_step``): each stored transition sums n discounted rewards and
bootstraps n steps on; n = 1 is the paper's one-step DQN."""

import numpy as np
import pytest

from twin.config import PAPER_CONFIG, load_config
from twin.experiments.train import train

from helpers import read_run_state

RANDOM = {"line": {"shift_hours": 0.25}, "dqn": {"episodes": 2, "epsilon_start": 1.0, "epsilon_min": 1.0,
                                                 "batch_size": 100_000, "replay_size": 100_000, "gamma": 0.8}}


def _replay(tmp_path, n: int) -> dict:
    cfg = load_config(PAPER_CONFIG, {**RANDOM, "dqn": {**RANDOM["dqn"], "n_step": n}})
    train(cfg, tmp_path / f"n{n}", progress=False)  # no gradient step: the actions are the same random ones
    rep = read_run_state(tmp_path / f"n{n}")["replay"]
    return {k: (v.numpy() if hasattr(v, "numpy") else v) for k, v in rep.items()}


def test_n_step_transitions_sum_the_one_step_rewards_and_bootstrap_n_steps_on(tmp_path) -> None:
    one, three = _replay(tmp_path, 1), _replay(tmp_path, 3)
    n1 = int(one["size"])
    # the second episode begins where a transition's next state is not the next one's state
    cut = next(i + 1 for i in range(n1 - 1) if not np.array_equal(one["next_obs"][i], one["obs"][i + 1]))
    assert int(three["size"]) == n1 - 2 * 2  # each episode's last 2 decisions start none
    gamma = 0.8
    j = 0
    for start, end in ((0, cut), (cut, n1)):
        for i in range(start, end - 2):
            r = one["rewards"][i] + gamma * one["rewards"][i + 1] + gamma ** 2 * one["rewards"][i + 2]
            assert three["rewards"][j] == pytest.approx(r, rel=1e-12)
            assert np.array_equal(three["obs"][j], one["obs"][i])
            assert three["actions"][j] == one["actions"][i]
            assert np.array_equal(three["next_obs"][j], one["next_obs"][i + 2])
            j += 1
    assert j == int(three["size"])


def test_the_target_discounts_by_gamma_to_the_n() -> None:
    import torch

    from twin.dqn.agent import DQNAgent

    cfg = load_config(PAPER_CONFIG, {"dqn": {"n_step": 4, "gamma": 0.9}}).dqn
    agent = DQNAgent(cfg, 10, 3)
    x = torch.rand(5, 10, dtype=torch.float64)
    q = agent.target(x).amax(1)
    assert torch.allclose(agent._targets(x, torch.ones(5, dtype=torch.float64)), 1.0 + 0.9 ** 4 * q)

"""Two ways to keep PPO's last steps from undoing a policy: Polyak averaging of its weights (the averaged
networks are what a run validates, keeps and ships) and a linearly annealed learning rate."""

import copy

import pytest
import torch
from tiny_training import TINY_PPO, tiny_config

from engine.learn.config import PPOConfig
from engine.learn.ppo import ActorCritic, learning_rate_at
from engine.learn.train import CHECKPOINT_FILE, Trainer, average_into, train


def test_average_into_moves_each_parameter_by_one_minus_the_decay():
    torch.manual_seed(0)
    kept, new = ActorCritic(5, 2, (8,)), ActorCritic(5, 2, (8,))
    before = copy.deepcopy(kept)
    average_into(kept, new, 0.75)
    for a, b, n in zip(kept.parameters(), before.parameters(), new.parameters(), strict=True):
        torch.testing.assert_close(a, 0.75 * b + 0.25 * n)


@pytest.fixture(scope="module")
def averaged_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("averaged")
    trainer = Trainer(out, tiny_config(iterations=1, workers=1, policy_average=0.6), TINY_PPO, log=lambda *_: None)
    start = copy.deepcopy(trainer.model)
    trainer.run()
    return out, trainer, start


def test_one_iteration_averages_the_start_and_the_updated_policy(averaged_run):
    _, trainer, start = averaged_run
    assert trainer.average is not None
    moved = [not torch.equal(a, b) for a, b in zip(trainer.model.parameters(), start.parameters(), strict=True)]
    assert any(moved)  # PPO moved the policy, so the average lies strictly between
    for a, s, m in zip(trainer.average.parameters(), start.parameters(), trainer.model.parameters(), strict=True):
        torch.testing.assert_close(a, 0.6 * s + 0.4 * m)


def test_the_checkpoint_keeps_the_average_and_a_resume_restores_it(averaged_run):
    out, trainer, _ = averaged_run
    assert torch.load(out / CHECKPOINT_FILE, weights_only=False)["average"] is not None
    resumed = Trainer.resume(out, log=lambda *_: None)
    assert resumed.average is not None
    for a, b in zip(resumed.average.parameters(), trainer.average.parameters(), strict=True):
        assert torch.equal(a, b)


def test_the_shipped_controller_is_the_averaged_policy(tmp_path):
    out = tmp_path / "run"
    train(out, tiny_config(iterations=1, workers=1, policy_average=0.5), ppo=TINY_PPO, log=lambda *_: None)
    shipped = torch.load(out / "controller.pt", weights_only=True)["policy"]
    saved = torch.load(out / CHECKPOINT_FILE, weights_only=False)
    assert all(torch.equal(shipped[k], saved["average"][k]) for k in shipped)
    assert any(not torch.equal(shipped[k], saved["model"][k]) for k in shipped)


def test_the_learning_rate_falls_in_a_straight_line_to_the_final_one():
    ppo = PPOConfig(learning_rate=1e-4, final_learning_rate=0.0)
    rates = [learning_rate_at(ppo, i, 5) for i in range(5)]
    assert rates == pytest.approx([1e-4, 7.5e-5, 5e-5, 2.5e-5, 0.0])
    assert learning_rate_at(ppo, 9, 5) == 0.0  # a resume past the planned end stays at the final rate
    assert learning_rate_at(PPOConfig(learning_rate=3e-4), 3, 5) == 3e-4  # no final rate: constant


def test_a_run_steps_its_optimiser_at_the_annealed_rate(tmp_path):
    ppo = PPOConfig(**{**TINY_PPO.__dict__, "final_learning_rate": 2e-5})
    trainer = Trainer(tmp_path / "run", tiny_config(iterations=2, workers=1), ppo, log=lambda *_: None)
    trainer.run()
    assert [r["learning_rate"] for r in trainer.state.curve] == pytest.approx([1e-4, 2e-5])
    assert trainer.optimiser.param_groups[0]["lr"] == pytest.approx(2e-5)

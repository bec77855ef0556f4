"""Three ways to keep PPO's last steps from undoing a policy: Polyak averaging of its weights (the averaged
networks are what a run validates, keeps and ships), a linearly annealed learning rate and a floor on the
policy's SD."""

import copy
from pathlib import Path

import numpy as np
import pytest
import torch
from tiny_training import TINY_PPO, tiny_config

from engine.control.policy import ActorCritic, PPOConfig
from engine.learn.ppo import learning_rate_at, ppo_update
from engine.learn.train import CHECKPOINT_FILE, Trainer, average_into, train

PROJECT = Path(__file__).parents[1]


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


def _sd_after_rewarded_small_actions(min_std: float | None) -> torch.Tensor:
    """The policy's SD after PPO epochs on actions drawn close to its mean, every one with a positive
    advantage: the update narrows the Gaussian, as training does once the policy has found its stance."""
    torch.manual_seed(0)
    model = ActorCritic(5, 2, (8,), initial_std=0.5)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((256, 5)).astype(np.float32)
    with torch.no_grad():
        dist = model.distribution(torch.as_tensor(obs))
        actions = dist.mean + 0.1 * torch.randn_like(dist.mean)
        log_prob = dist.log_prob(actions).sum(-1)
    batch = {
        "obs": obs,
        "actions": actions.numpy(),
        "log_prob": log_prob.numpy(),
        "advantages": rng.uniform(0.5, 1.5, 256).astype(np.float32),
        "returns": np.zeros(256, np.float32),
    }
    config = PPOConfig(learning_rate=1e-2, minibatch_size=64, epochs=10, min_std=min_std)
    ppo_update(model, torch.optim.Adam(model.parameters(), lr=config.learning_rate), batch, config, rng)
    return model.log_std.detach().exp()


def test_the_sd_floor_holds_an_update_that_would_narrow_the_policy_below_it():
    assert float(_sd_after_rewarded_small_actions(None).max()) < 0.47
    floored = _sd_after_rewarded_small_actions(0.48)
    torch.testing.assert_close(floored, torch.full((2,), 0.48))


def test_a_run_starts_its_rollouts_at_the_floor_when_the_loaded_sd_is_below_it(tmp_path):
    """trained/method1's SD ends near 0.25; a fine-tune with a floor of 0.3 explores at 0.3 from its first
    rollouts, and its average starts from those networks."""
    shipped = PROJECT / "trained" / "method1"
    loaded = Trainer(tmp_path / "plain", tiny_config(method=3), TINY_PPO, init_from=shipped, log=lambda *_: None)
    loaded.start_networks()
    assert float(loaded.model.log_std.exp().max()) < 0.3
    ppo = PPOConfig(**{**TINY_PPO.__dict__, "min_std": 0.3})
    config = tiny_config(method=3, policy_average=0.9)
    floored = Trainer(tmp_path / "floored", config, ppo, init_from=shipped, log=lambda *_: None)
    floored.start_networks()
    sd = floored.model.log_std.exp()
    expected = torch.maximum(loaded.model.log_std.exp(), torch.tensor(0.3))
    torch.testing.assert_close(sd, expected)
    torch.testing.assert_close(floored.average.log_std.exp(), expected)

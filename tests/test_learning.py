"""PPO, MCN training, checkpoints and resume, evaluation: tiny runs on the real model."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from tiny_training import TINY_PPO, tiny_config

from engine.control.policy import ActorCritic, PPOConfig, RunningNorm
from engine.learn.mcn_training import CoordinationBuffer, mcn_loss, train_mcn
from engine.learn.ppo import gae_advantages, ppo_losses, ppo_update
from engine.learn.train import Trainer
from engine.model.constants import upright_omega
from engine.sim.coordination import MCNConfig, MuscleCoordinationNet, NetworkCoordinator
from engine.sim.rsi import REFERENCE_ANKLE_RAD
from engine.trials.evaluate import sample_initial_states, summarise

ROOT = Path(__file__).parents[1]


def test_gae_matches_hand_computation():
    # One env, three steps; the episode terminates after step 1 and a new one starts at step 2.
    rewards = np.array([[1.0], [2.0], [3.0]])
    values = np.array([[0.5], [0.4], [0.2]])
    next_values = np.array([[0.4], [9.0], [0.7]])  # 9.0 must be ignored: s_2 is terminal
    terminated = np.array([[False], [True], [False]])
    ends = terminated.copy()
    gamma, lam = 0.9, 0.8
    adv, ret = gae_advantages(rewards, values, next_values, terminated, ends, gamma, lam)
    d2 = 3.0 + gamma * 0.7 - 0.2
    d1 = 2.0 - 0.4
    d0 = 1.0 + gamma * 0.4 - 0.5
    np.testing.assert_allclose(adv[:, 0], [d0 + gamma * lam * d1, d1, d2])
    np.testing.assert_allclose(ret, adv + values)


def test_gae_bootstraps_after_truncation():
    adv, _ = gae_advantages(
        np.array([[1.0]]), np.array([[0.0]]), np.array([[5.0]]), np.array([[False]]), np.array([[True]]), 0.99, 0.95
    )
    assert adv[0, 0] == pytest.approx(1.0 + 0.99 * 5.0)


def test_ppo_losses_on_hand_made_batch():
    torch.manual_seed(0)
    model = ActorCritic(4, 2, (8, 8))
    obs = torch.randn(6, 4)
    with torch.no_grad():
        actions, log_prob, values = model.act(obs)
    advantages = torch.tensor([1.0, -1.0, 2.0, -2.0, 0.5, -0.5])
    returns = values + 1.0
    losses = ppo_losses(model, obs, actions, log_prob, advantages, returns, clip=0.2)
    # Ratio 1 everywhere: the surrogate is minus the mean normalised advantage, which is zero.
    assert losses["policy"].item() == pytest.approx(0.0, abs=1e-6)
    assert losses["value"].item() == pytest.approx(0.5, rel=1e-5)
    assert losses["approx_kl"].item() == pytest.approx(0.0, abs=1e-7)
    std = model.log_std.exp().detach()
    expected_entropy = (0.5 + 0.5 * np.log(2 * np.pi) + torch.log(std)).sum().item()
    assert losses["entropy"].item() == pytest.approx(expected_entropy, rel=1e-5)

    # One transition (no advantage normalisation): a ratio of e above 1 + clip with a positive advantage
    # is clipped, so it stops pulling; a ratio of 1 pulls with the advantage as its weight.
    def policy_gradient(old_log_prob: torch.Tensor) -> float:
        model.zero_grad()
        loss = ppo_losses(model, obs[:1], actions[:1], old_log_prob, torch.tensor([2.0]), returns[:1], clip=0.2)
        loss["policy"].backward()
        return sum(p.grad.abs().sum().item() for p in model.policy.parameters())

    assert policy_gradient(log_prob[:1] - 1.0) == 0.0
    assert policy_gradient(log_prob[:1]) > 0.0
    one = ppo_losses(model, obs[:1], actions[:1], log_prob[:1] - 1.0, torch.tensor([2.0]), returns[:1], clip=0.2)
    assert one["policy"].item() == pytest.approx(-1.2 * 2.0, rel=1e-5)


def test_ppo_update_raises_probability_of_advantaged_actions():
    torch.manual_seed(1)
    model = ActorCritic(3, 1, (16, 16))
    obs = torch.randn(256, 3)
    with torch.no_grad():
        actions, log_prob, _ = model.act(obs)
    advantages = actions[:, 0].clone()  # larger actions are better
    batch = {
        "obs": obs.numpy(),
        "actions": actions.numpy(),
        "log_prob": log_prob.numpy(),
        "advantages": advantages.numpy(),
        "returns": np.zeros(256, np.float32),
    }
    before = model.policy(obs).mean().item()
    ppo_update(
        model,
        torch.optim.Adam(model.parameters(), 1e-3),
        batch,
        PPOConfig(epochs=4, minibatch_size=64),
        np.random.default_rng(0),
    )
    assert model.policy(obs).mean().item() > before + 0.01


def test_running_norm_matches_numpy():
    x = np.random.default_rng(0).normal(3.0, 2.0, (1000, 5))
    norm = RunningNorm(5)
    for part in np.array_split(x, 7):
        norm.update(part)
    np.testing.assert_allclose(norm.mean, x.mean(0), rtol=1e-3)
    np.testing.assert_allclose(norm.var, x.var(0), rtol=1e-3)
    restored = RunningNorm.from_state_dict(json.loads(json.dumps(norm.state_dict())))
    np.testing.assert_allclose(restored(x[:3]), norm(x[:3]))


def test_mcn_loss_falls_and_output_stays_in_unit_interval():
    rng = np.random.default_rng(0)
    buffer = CoordinationBuffer(4096)
    A = rng.normal(0.0, 30.0, (2048, 6, 18)).astype(np.float32)
    a_true = rng.uniform(0.0, 1.0, (2048, 18)).astype(np.float32)
    b = rng.normal(0.0, 5.0, (2048, 6)).astype(np.float32)
    tau = (np.einsum("kij,kj->ki", A, a_true) + b).astype(np.float32)
    buffer.add(A, b, tau)
    torch.manual_seed(0)
    net = MuscleCoordinationNet()
    fixed = tuple(torch.from_numpy(v[:512]) for v in (A, b, tau))
    before = mcn_loss(net, *fixed).item()
    train_mcn(net, torch.optim.Adam(net.parameters(), 1e-3), buffer, 200, 128, rng)
    after = mcn_loss(net, *fixed).item()
    assert after < 0.5 * before
    with torch.no_grad():
        out = net(torch.randn(1000, 120) * 10)
    assert out.min().item() >= 0.0 and out.max().item() <= 1.0


def test_method_two_sampler_has_stated_mean_and_slope():
    n = 20_000
    states = sample_initial_states(n, seed=3)
    angle, velocity = states.T
    omega = upright_omega()
    assert abs(angle.mean() - REFERENCE_ANKLE_RAD) < 4 * 0.1 / np.sqrt(n)
    assert abs(angle.std() - 0.1) < 0.005
    slope, intercept = np.polyfit(angle, velocity, 1)
    # The slope's standard error is sd / (sd_angle sqrt(n)) = 0.1 / (0.1 sqrt(n)).
    assert abs(slope + omega) < 4 / np.sqrt(n)
    residual_sd = np.std(velocity - (slope * angle + intercept))
    assert abs(residual_sd - 0.1) < 0.005


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    trainer = Trainer(out, tiny_config(best_window=1), TINY_PPO, log=lambda *_: None)
    trainer.run()
    return out, trainer


def test_checkpoint_round_trips_and_resume_continues_the_curve(tiny_run):
    out, trainer = tiny_run
    resumed = Trainer.resume(out, iterations=3, log=lambda *_: None)
    for a, b in zip(trainer.model.state_dict().values(), resumed.model.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    for a, b in zip(trainer.mcn.state_dict().values(), resumed.mcn.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    np.testing.assert_array_equal(trainer.norm.mean, resumed.norm.mean)
    assert resumed.state.iteration == 2 and len(resumed.state.curve) == 2
    resumed.run()
    rows = resumed.state.curve
    assert [r["iteration"] for r in rows] == [1, 2, 3]
    assert rows[2]["transitions"] > rows[1]["transitions"] > rows[0]["transitions"] > 0
    assert (out / "curve.csv").read_text().count("\n") == 4
    assert resumed.mcn_report["pretrain"]["held_out"]["mcn_torque_rms_nm"] > 0


def test_evaluate_cli_on_shipped_controller_reports_documented_fields():
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "engine.cli",
            "evaluate",
            "--controller",
            str(ROOT / "trained" / "method1"),
            "--trials",
            "4",
            "--seed",
            "1",
            "--workers",
            "1",
            "--json",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert result["trials"] == 4
    assert 0.0 <= result["success_rate"] <= 1.0
    assert sum(result["terminations"].values()) == 4
    assert set(result["final_posture"]) == {"pelvis_tilt_deg", "hip_deg", "knee_deg", "ankle_deg", "com_x_m"}
    assert "mean" in result["settle_time_s"]
    assert result["successes"] >= 1  # the shipped controller recovers from most of these states
    sway = result["residual_sway_m_per_s"]
    assert 0.0 <= sway["p10"] <= sway["median"] <= sway["p90"] < 0.005  # the shipped controllers come to rest
    rest = result["rest_activation"]
    assert rest["successes"] == result["successes"] and len(rest["median"]) == 18
    assert all(rest["p10"][m] <= rest["median"][m] <= rest["p90"][m] <= 1.0 for m in rest["median"])
    # The shipped method 1 rests quietly: within the summed-activation target, tibialis anterior silent.
    assert rest["sum_median"] < 1.0 and rest["targets"]["sum"]["met"]
    assert rest["targets"]["tib_ant_max"]["value"] < 0.05


def test_stochastic_trials_sample_the_training_policy_reproducibly():
    from engine.control.controller import load_controller
    from engine.trials.episodes import run_trials

    controller = load_controller(ROOT / "trained" / "method1")
    initial = sample_initial_states(2, 5)
    mean = run_trials(controller, initial, seed=2)
    first, again = (run_trials(controller, initial, seed=2, stochastic=True) for _ in range(2))
    other = run_trials(controller, initial, seed=3, stochastic=True)
    np.testing.assert_array_equal(first.final_com, again.final_com)
    # The policy's SD is 0.25 x 0.3 rad on each target: its draws move every trial's end state.
    assert np.abs(first.final_com - mean.final_com).min() > 1e-6
    assert np.abs(first.final_com - other.final_com).min() > 1e-6
    assert controller.noise is None  # sampling copies the controller


def test_only_a_learned_controller_evaluates_stochastically():
    run = subprocess.run(
        [sys.executable, "-m", "engine.cli", "evaluate", "--controller", "lqr", "--trials", "2", "--stochastic"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert run.returncode == 2 and "--stochastic: lqr has no stochastic policy" in run.stderr


def test_sway_amplitude_reads_the_last_window_only():
    from engine.trials.episodes import sway_amplitude

    t = np.arange(0, 10, 1 / 30)
    v = np.where(t < 7.5, 0.3 * np.sin(t), 0.02 * np.cos(2 * np.pi * 15 * t))  # a large early swing, then 15 Hz
    assert sway_amplitude(t, v) == pytest.approx(0.02, rel=1e-3)
    assert sway_amplitude(t, v, window=4.0) > 0.15


def test_saved_controller_round_trips(tiny_run, tmp_path):
    from engine.control.controller import load_controller, save_controller

    _, trainer = tiny_run
    save_controller(tmp_path, trainer.env_config(), trainer.ppo, trainer.model, trainer.norm, trainer.mcn)
    loaded = load_controller(tmp_path)
    obs = np.random.default_rng(0).normal(size=(5, 28))
    with torch.no_grad():
        expected = trainer.model.policy(torch.as_tensor(trainer.norm(obs), dtype=torch.float32)).numpy()
    np.testing.assert_allclose(
        loaded.targets(obs), np.array(trainer.env_config().target_posture) + 0.3 * expected, rtol=1e-5, atol=1e-6
    )
    # A new controller carries the MCN's architecture (2: clipped output) and gives the trainer's excitations.
    assert loaded.mcn.config == trainer.mcn.config == MCNConfig() and MCNConfig().architecture == 2
    A, b, tau = (
        np.random.default_rng(1).normal(0, s, shape) for s, shape in ((40, (3, 6, 18)), (5, (3, 6)), (20, (3, 6)))
    )
    np.testing.assert_allclose(
        NetworkCoordinator(loaded.mcn).excitations(A, b, tau), NetworkCoordinator(trainer.mcn).excitations(A, b, tau)
    )


def test_baseline_falls_from_leaning_states():
    from engine.control.controller import load_controller
    from engine.trials.episodes import run_trials

    trials = run_trials(load_controller("baseline"), np.array([[0.2, 0.0], [-0.05, 0.0]]), n_envs=2)
    summary = summarise(trials)
    # kp 300 is below the gravitational stiffness: holding the target posture falls from both leans.
    assert summary["successes"] == 0
    assert np.all(trials.end_time < 5.0)
    assert np.all(np.isfinite(trials.initial_com))


def test_code_version_ignores_outputs_in_trained_but_not_code_changes(tmp_path, monkeypatch):
    import subprocess

    from engine.provenance import git_commit

    def git(*args: str) -> None:
        subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=tmp_path, check=True)

    (tmp_path / "engine").mkdir()
    (tmp_path / "trained").mkdir()
    (tmp_path / "engine" / "code.py").write_text("x = 1\n")
    (tmp_path / "trained" / "evaluation.json").write_text("{}\n")
    git("init", "-q")
    git("add", ".")
    git("commit", "-q", "-m", "start")
    monkeypatch.chdir(tmp_path / "engine")
    clean = git_commit()
    assert len(clean) == 40
    (tmp_path / "trained" / "evaluation.json").write_text('{"successes": 618}\n')
    assert git_commit() == clean
    (tmp_path / "engine" / "code.py").write_text("x = 2\n")
    assert git_commit() == clean + "-dirty"

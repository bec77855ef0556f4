"""Training over patients: the profile distribution, per-environment muscles and the profile in the
observation. Real model, real environment, a real (tiny) training run."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from tiny_training import TINY_PPO, tiny_config

from engine.control.controller import load_controller, profile_adaptation, save_controller
from engine.learn.config import TrainConfig
from engine.learn.train import Trainer
from engine.model.compiled import MUSCLE_NAMES
from engine.sim.balance_env import BatchedBalanceEnv
from engine.sim.config import BODY_OBSERVATION_DIM, EnvConfig
from engine.sim.coordination import ExactCoordinator
from engine.sim.muscles import MuscleParameters
from engine.sim.profiles import PROFILE_FEATURES, MuscleProfile, ProfileDistribution

ONE_EPOCH = replace(TINY_PPO, epochs=1)


def one_iteration(**fields) -> TrainConfig:
    """One iteration of one worker with a very short MCN pre-training."""
    return tiny_config(iterations=1, workers=1, mcn_pretrain_transitions=64, mcn_pretrain_steps=5, **fields)


def test_distribution_draws_every_case_inside_its_stated_ranges():
    d = ProfileDistribution()
    strength, tau_act, tau_deact = d.sample(np.random.default_rng(0), 5000)
    assert strength.shape == (5000, 18) and strength.min() >= 0.0 and strength.max() <= 1.0
    np.testing.assert_array_equal(tau_act, tau_deact)
    assert tau_act.min() >= 1.0 and tau_act.max() <= d.tau_max
    healthy = (strength == 1).all(axis=1) & (tau_act == 1)
    assert abs(healthy.mean() - 0.6 * 0.6 * 0.7 * 0.7) < 0.02
    sides = strength.reshape(-1, 2, 9).mean(axis=2)
    assert (np.abs(sides[:, 0] - sides[:, 1]) > 0.3).mean() > 0.1  # one side much weaker
    assert (sides.min(axis=1) < 0.05).any()  # near-hemiplegia occurs
    keys = [(s, m) for s in "rl" for m in MUSCLE_NAMES]
    drawn = [
        MuscleProfile(
            muscle_strength={f"{m}_{s}": float(x) for (s, m), x in zip(keys, row, strict=True)},
            tau_act_scale=float(t),
            tau_deact_scale=float(t),
        )
        for row, t in zip(strength[:200], tau_act[:200], strict=True)
    ]
    assert all(d.covers(p) for p in drawn)


@pytest.mark.parametrize(
    "profile, covered",
    [
        (MuscleProfile(), True),
        (MuscleProfile(strength=0.7), True),
        (MuscleProfile(side_strength={"l": 0.0}), True),
        (MuscleProfile(muscle_strength={"soleus": 0.5, "gastroc": 0.5}), True),
        (MuscleProfile(tau_act_scale=1.5, tau_deact_scale=1.5), True),
        (MuscleProfile(strength=0.2), False),  # weaker than any uniform weakness drawn
        (MuscleProfile(strength=1.3), False),  # stronger than healthy
        (MuscleProfile(muscle_strength={"soleus_l": 0.5}), False),  # one muscle of one side only
        (MuscleProfile(tau_act_scale=3.0, tau_deact_scale=3.0), False),
        (MuscleProfile(tau_act_scale=1.5), False),  # the distribution scales both together
    ],
)
def test_coverage_says_which_patients_are_an_extrapolation(profile, covered):
    assert ProfileDistribution().covers(profile) is covered


def test_a_distribution_may_draw_subjects_stronger_than_the_norm_and_covers_them():
    d = ProfileDistribution(strength_max=1.2)
    strength, _, _ = d.sample(np.random.default_rng(0), 4000)
    assert 1.15 < strength.max() <= 1.2
    assert (strength > 1.0).any(axis=1).mean() > 0.05
    assert d.covers(MuscleProfile(strength=1.2)) and not d.covers(MuscleProfile(strength=1.25))
    assert not ProfileDistribution().covers(MuscleProfile(strength=1.1))
    # the same random stream either way: only the uniformly scaled rows differ, so strength_max = 1 keeps
    # earlier trainings' draws
    base, _, tau = ProfileDistribution().sample(np.random.default_rng(3), 500)
    wider, _, wider_tau = d.sample(np.random.default_rng(3), 500)
    same = (base == wider).all(axis=1)
    assert 0.3 < same.mean() < 0.9
    np.testing.assert_array_equal(tau, wider_tau)


def test_one_weak_environment_in_a_batch_moves_exactly_as_a_batch_of_weak_ones():
    """Per-environment muscles: the kernels read each environment's own row."""
    weak = MuscleProfile(side_strength={"l": 0.4}, tau_act_scale=1.5, tau_deact_scale=1.5)
    start = np.array([[0.12, 0.05], [0.12, 0.05]])
    mixed = BatchedBalanceEnv(2, EnvConfig(), ExactCoordinator(), seed=0)
    mixed.reset(initial_ankle=start)
    mixed.set_profiles(np.array([1]), weak.strength_vector()[None], np.array([1.5]), np.array([1.5]))
    all_weak = BatchedBalanceEnv(2, EnvConfig(), ExactCoordinator(), weak.muscles(), seed=0)
    all_weak.reset(initial_ankle=start)
    healthy = BatchedBalanceEnv(2, EnvConfig(), ExactCoordinator(), seed=0)
    healthy.reset(initial_ankle=start)
    target = np.tile(EnvConfig().target_posture, (2, 1)) + np.array([0.0, 0.0, -0.05])
    for _ in range(15):
        for env in (mixed, all_weak, healthy):
            env.step(target)
    np.testing.assert_array_equal(mixed.qpos[1], all_weak.qpos[1])
    np.testing.assert_array_equal(mixed.qpos[0], healthy.qpos[0])
    assert np.abs(mixed.qpos[1] - mixed.qpos[0]).max() > 1e-3  # the weakness changed the motion


def test_profile_observation_is_the_environments_muscles():
    config = replace(EnvConfig(), profile_observation=True)
    weak = MuscleProfile(strength=0.7, tau_act_scale=1.5, tau_deact_scale=1.5)
    env = BatchedBalanceEnv(2, config, ExactCoordinator(), weak.muscles(), seed=0)
    obs = env.reset()
    assert obs.shape == (2, BODY_OBSERVATION_DIM + PROFILE_FEATURES)
    np.testing.assert_allclose(obs[:, BODY_OBSERVATION_DIM:-2], 0.7)
    np.testing.assert_allclose(obs[:, -2:], 1.5)
    drawn = BatchedBalanceEnv(64, config, ExactCoordinator(), seed=1, profiles=ProfileDistribution())
    obs = drawn.reset()
    healthy = MuscleParameters.from_tables()
    for i in (0, 17, 63):
        strength = drawn.muscle_table[i, 0] / healthy.packed[0]
        np.testing.assert_allclose(obs[i, BODY_OBSERVATION_DIM:-2], strength)
    assert len({tuple(row) for row in obs[:, BODY_OBSERVATION_DIM:].round(6)}) > 32


def test_a_weaker_side_can_be_drawn_at_its_lowest_strength():
    uniform = ProfileDistribution(p_uniform=0, p_side=1, side_min=0.0, p_group=0, p_slow=0)
    strength, _, _ = uniform.sample(np.random.default_rng(0), 2000)
    weaker = strength.reshape(-1, 2, 9).min(axis=1).min(axis=1)
    assert (weaker == 0).mean() == 0  # U(0, 1) never draws 0 itself
    half = replace(uniform, p_side_at_min=0.5)
    strength, _, _ = half.sample(np.random.default_rng(0), 2000)
    sides = strength.reshape(-1, 2, 9)
    paralysed = (sides == 0).all(axis=2).any(axis=1)
    assert abs(paralysed.mean() - 0.5) < 0.04
    assert ((sides == 1).all(axis=2).any(axis=1)).all()  # the other side untouched


def test_a_controller_trained_over_patients_reads_the_profile(tmp_path):
    distribution = ProfileDistribution(side_min=0.2, p_side_at_min=0.5)
    config = one_iteration(patient_profiles=True)
    trainer = Trainer(tmp_path, config, ONE_EPOCH, log=lambda *_: None, profiles=distribution)
    trainer.run()
    save_controller(tmp_path, trainer.env_config(), trainer.ppo, trainer.model, trainer.norm, trainer.mcn)
    assert trainer.write_metadata()["profile_distribution"]["side_min"] == 0.2
    assert Trainer.resume(tmp_path, log=lambda *_: None).profiles == distribution
    controller = load_controller(tmp_path)
    assert controller.env_config.profile_observation and not controller.env_config.symmetric_action
    env = BatchedBalanceEnv(1, controller.env_config, controller.coordinator(), seed=0)
    obs = env.reset(initial_ankle=np.array([[0.1, 0.0]]))
    weak = obs.copy()
    weak[:, BODY_OBSERVATION_DIM : BODY_OBSERVATION_DIM + 9] = 0.3  # the right side at 30%
    healthy_targets, weak_targets = controller.targets(obs), controller.targets(weak)
    assert healthy_targets.shape == (1, 6)
    assert np.abs(healthy_targets - weak_targets).max() > 1e-4
    with torch.no_grad():
        assert controller.policy.policy[0].in_features == BODY_OBSERVATION_DIM + PROFILE_FEATURES
    assert profile_adaptation(tmp_path, MuscleProfile(side_strength={"l": 0.2})) == "within its training range"
    assert profile_adaptation(tmp_path, MuscleProfile(side_strength={"l": 0.0})) == "extrapolation"
    assert profile_adaptation(tmp_path, MuscleProfile(strength=0.2)) == "extrapolation"


def test_a_healthy_controller_is_not_adapted_to_a_patient():
    shipped = Path(__file__).parents[1] / "trained" / "method1"
    assert profile_adaptation(shipped, MuscleProfile()) == "trained on this profile"
    assert profile_adaptation(shipped, MuscleProfile(strength=0.7)) == "not adapted"
    assert profile_adaptation("lqr", MuscleProfile(strength=0.7)) == "not learned"


SHIPPED_METHOD1 = Path(__file__).parents[1] / "trained" / "method1"


def test_a_conditioned_controller_starts_with_method_1s_targets_on_both_sides():
    """Widened from the healthy method 1, the conditioned networks act as method 1 does on both legs and give
    its value, whatever profile they observe, until training teaches them otherwise."""
    config = TrainConfig(workers=1, envs_per_worker=4, patient_profiles=True)
    trainer = Trainer(Path("unused"), config, log=lambda *_: None)
    trainer.load_networks(SHIPPED_METHOD1)
    method1 = load_controller(SHIPPED_METHOD1)
    env = BatchedBalanceEnv(3, trainer.base_env_config, ExactCoordinator(), seed=0)
    env.set_profiles(np.arange(3), np.array([[1.0] * 18, [0.5] * 18, [1.0] * 9 + [0.0] * 9]), np.ones(3), np.ones(3))
    obs = env.reset(initial_ankle=np.array([[0.05, 0.0], [0.12, -0.2], [0.08, 0.3]]))
    assert obs.shape == (3, BODY_OBSERVATION_DIM + PROFILE_FEATURES)
    with torch.no_grad():
        x = torch.as_tensor(trainer.norm(obs), dtype=torch.float32)
        widened = trainer.model.policy(x).numpy()
        value = trainer.model.value(x).numpy()
        y = torch.as_tensor(method1.norm(obs[:, :BODY_OBSERVATION_DIM]), dtype=torch.float32)
        original = method1.policy.policy(y).numpy()
        original_value = method1.policy.value(y).numpy()
    np.testing.assert_allclose(widened[:, :3], original, atol=1e-6)
    np.testing.assert_allclose(widened[:, 3:], original, atol=1e-6)
    np.testing.assert_allclose(value, original_value, atol=1e-6)
    assert np.ptp(obs[:, -PROFILE_FEATURES:-2]) == 1.0  # the observed profiles do differ
    strength, tau = trainer.norm.mean[-PROFILE_FEATURES:-2], trainer.norm.mean[-2:]  # the training distribution's
    assert np.all((strength > 0.6) & (strength < 0.9)) and np.all((tau > 1.05) & (tau < 1.3))


def test_a_profile_is_observed_only_by_a_training_over_profiles():
    trainer = Trainer(Path("unused"), TrainConfig(workers=1, envs_per_worker=4), log=lambda *_: None)
    trainer.load_networks(SHIPPED_METHOD1)  # same sizes: loaded as they are
    observing = Trainer(
        Path("unused"),
        TrainConfig(workers=1, envs_per_worker=4),
        env_config=EnvConfig(symmetric_action=False, profile_observation=True),
        log=lambda *_: None,
    )
    with pytest.raises(ValueError, match="only a training over patient profiles can widen to it"):
        observing.load_networks(SHIPPED_METHOD1)


SHIPPED_ADAPTIVE = Path(__file__).parents[1] / "trained" / "adaptive"


def test_a_conditioned_controller_widens_to_stacked_history_and_latency_acting_as_before():
    """The clinic's conditioned controller, widened to observe three past states and its latency: the body and
    profile blocks keep their weights wherever they now sit, the new blocks start at zero weight."""
    env_config = replace(
        load_controller(SHIPPED_ADAPTIVE).env_config, observation_history=3, latency_observation=True, latency_ms=99.0
    )
    profiles = ProfileDistribution(p_latency=1.0)
    config = TrainConfig(workers=1, envs_per_worker=4, patient_profiles=True)
    trainer = Trainer(Path("unused"), config, env_config=env_config, profiles=profiles, log=lambda *_: None)
    trainer.load_networks(SHIPPED_ADAPTIVE)
    adaptive = load_controller(SHIPPED_ADAPTIVE)
    env = BatchedBalanceEnv(3, trainer.base_env_config, ExactCoordinator(), seed=0)
    env.set_profiles(np.arange(3), np.array([[1.0] * 18, [0.5] * 18, [1.0] * 9 + [0.0] * 9]), np.ones(3), np.ones(3))
    obs = env.reset(initial_ankle=np.array([[0.05, 0.0], [0.12, -0.2], [0.08, 0.3]]))
    for _ in range(4):  # past states that differ from the newest one
        obs, *_ = env.step(np.zeros((3, env.action_dim)))
    body, profile = obs[:, :BODY_OBSERVATION_DIM], obs[:, 3 * BODY_OBSERVATION_DIM : -1]
    assert obs.shape == (3, 3 * BODY_OBSERVATION_DIM + PROFILE_FEATURES + 1)
    assert not np.allclose(obs[:, :BODY_OBSERVATION_DIM], obs[:, BODY_OBSERVATION_DIM : 2 * BODY_OBSERVATION_DIM])
    with torch.no_grad():
        widened = trainer.model.policy(torch.as_tensor(trainer.norm(obs), dtype=torch.float32)).numpy()
        before = np.concatenate([body, profile], axis=1)
        original = adaptive.policy.policy(torch.as_tensor(adaptive.norm(before), dtype=torch.float32)).numpy()
    np.testing.assert_allclose(widened, original, atol=1e-6)
    latency_mean = trainer.norm.mean[-1]  # seconds, of U(40, 250) ms: the training distribution's own
    assert 0.14 < latency_mean < 0.150


@pytest.mark.parametrize("init_std", [None, 0.4])
def test_a_fine_tune_keeps_the_loaded_exploration_unless_told_to_restart_it(tmp_path, init_std):
    config = one_iteration(init_std=init_std)
    trainer = Trainer(tmp_path, config, ONE_EPOCH, init_from=SHIPPED_METHOD1, log=lambda *_: None)
    trainer.run()
    loaded = load_controller(SHIPPED_METHOD1).policy.log_std.detach().exp().mean().item()
    expected = loaded if init_std is None else init_std
    assert abs(loaded - 0.4) > 0.05  # the two cases differ
    assert trainer.state.curve[-1]["policy_std"] == pytest.approx(expected, rel=0.02)  # one small update


def test_a_controller_retrained_on_one_patient_knows_its_profile(tmp_path):
    weak = MuscleProfile(side_strength={"l": 0.7})
    config = one_iteration()
    trainer = Trainer(tmp_path, config, ONE_EPOCH, EnvConfig(symmetric_action=False), log=lambda *_: None, profile=weak)
    trainer.run()
    save_controller(tmp_path, trainer.env_config(), trainer.ppo, trainer.model, trainer.norm, trainer.mcn)
    assert trainer.write_metadata()["profile"]["side_strength"] == {"l": 0.7}
    assert profile_adaptation(tmp_path, weak) == "trained on this profile"
    assert profile_adaptation(tmp_path, MuscleProfile()) == "not adapted"
    assert profile_adaptation(tmp_path, MuscleProfile(side_strength={"l": 0.6})) == "not adapted"
    resumed = Trainer.resume(tmp_path, log=lambda *_: None)
    assert resumed.profile == weak
    np.testing.assert_allclose(  # the rollout workers drive the patient's muscles: its left side at 70%
        weak.muscles().packed[0, 9:] / MuscleParameters.from_tables().packed[0, 9:], 0.7
    )
    with pytest.raises(ValueError, match="exclude each other"):
        Trainer(tmp_path, replace(config, patient_profiles=True), profile=weak)


def test_the_shipped_conditioned_controller_acts_on_the_profile_it_observes():
    """trained/adaptive reads the patient's profile: the same body state with another profile gives other
    targets; with the left side at 0% it stands, on another posture, where the healthy method 1 falls."""
    from engine.trials.simulate import JOINT_COLUMNS, run_trial

    shipped = Path(__file__).parents[1] / "trained" / "adaptive"
    controller = load_controller(shipped)
    assert controller.env_config.profile_observation and controller.policy.policy[0].in_features == 48
    env = BatchedBalanceEnv(2, controller.env_config, ExactCoordinator(), seed=0)
    env.set_profiles(np.arange(2), np.array([[1.0] * 18, [1.0] * 9 + [0.3] * 9]), np.ones(2), np.ones(2))
    obs = env.reset(initial_ankle=np.array([[0.1, 0.0], [0.1, 0.0]]))
    np.testing.assert_array_equal(obs[0, :BODY_OBSERVATION_DIM], obs[1, :BODY_OBSERVATION_DIM])
    targets = controller.targets(obs)
    assert np.abs(targets[0] - targets[1]).max() > 1e-3
    hemiplegia = MuscleProfile(side_strength={"l": 0.0}).muscles()
    healthy = run_trial(controller, 0.1, 0.0, 5.0)
    paralysed = run_trial(controller, 0.1, 0.0, 5.0, hemiplegia)
    not_adapted = run_trial(load_controller(SHIPPED_METHOD1), 0.1, 0.0, 5.0, hemiplegia)
    assert healthy.reason in ("time_limit", "settled") and paralysed.reason in ("time_limit", "settled")
    assert not_adapted.reason in ("slide", "lift", "fall") and not_adapted.end_time < 5.0
    knee_l = JOINT_COLUMNS.index("knee_l")
    assert abs(paralysed.joints[-1, knee_l] - healthy.joints[-1, knee_l]) > 0.05  # measured: 0.13 rad

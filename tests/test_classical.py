"""The classical comparison controller: an LQR on the COM state moving the ankle targets, gravity
feedforward, the exact coordinator. Real model and environment."""

from dataclasses import replace

import numpy as np

from engine.control.classical import LQRController, lqr_gain, pendulum_matrices
from engine.control.controller import load_controller
from engine.model.constants import GRAVITY
from engine.sim.balance_env import SUCCESS_REASONS, BatchedBalanceEnv
from engine.sim.rsi import REFERENCE_ANKLE_RAD


def test_pendulum_discretisation_matches_a_fine_integration():
    mass, height, kp, kv, dt = 75.0, 0.9, 300.0, 24.5, 1 / 30
    a, b = pendulum_matrices(mass, height, kp, kv, dt)
    s, u, steps = np.array([0.05, -0.1]), 0.02, 20_000
    h = dt / steps
    inertia = mass * height**2
    x = s.copy()
    for _ in range(steps):
        acc = (mass * GRAVITY * height * x[0] + 2 * kp * (u - x[0]) - 2 * kv * x[1]) / inertia
        x = x + h * np.array([x[1], acc])
    np.testing.assert_allclose(a @ s + b[:, 0] * u, x, atol=1e-7)


def test_lqr_gain_stabilises_the_pendulum_that_pd_alone_lets_fall():
    """kp 300 on each ankle is below the gravitational stiffness m g h: the open loop is unstable."""
    a, b = pendulum_matrices(75.0, 0.91, 300.0, 24.5, 1 / 30)
    assert np.abs(np.linalg.eigvals(a)).max() > 1.02
    k = lqr_gain(a, b, np.diag([100.0, 44.4]), 69.4)
    assert np.abs(np.linalg.eigvals(a - b @ k)).max() < 0.96  # a lean decays to a fifth within 1 s
    assert k[0, 0] > (75.0 * 9.81 * 0.91 - 600.0) / 600.0  # more than the stiffness PD lacks


def test_com_state_read_from_the_observation_is_the_models():
    controller = LQRController()
    env = BatchedBalanceEnv(3, controller.env_config, controller.coordinator(), seed=0)
    obs = env.reset(initial_ankle=np.array([[0.05, 0.1], [0.1, -0.2], [0.15, 0.0]]))
    for _ in range(3):
        obs, *_ = env.step(controller.targets(obs))
    mine, model = controller.com_state(obs), env.com_state()
    np.testing.assert_allclose(mine[:, 1], model[:, 1], atol=1e-9)
    offset = mine[:, 0] - model[:, 0]  # origin: the mean foot COM at the start, not the ankles
    np.testing.assert_allclose(offset, offset[0], atol=2e-3)


def test_feedback_keeps_upright_where_the_fixed_posture_falls():
    lqr = load_controller("lqr")
    baseline = load_controller("baseline")
    outcomes = {}
    for c in (lqr, baseline):
        config = replace(c.env_config, episode_seconds=4.0)
        env = BatchedBalanceEnv(2, config, c.coordinator(), seed=0)
        obs = env.reset(initial_ankle=np.array([[REFERENCE_ANKLE_RAD, 0.0], [REFERENCE_ANKLE_RAD + 0.05, 0.0]]))
        while env.alive.any():
            obs, *_ = env.step(c.targets(obs))
        outcomes[c.name] = np.isin(env.reason, SUCCESS_REASONS)
    assert outcomes["lqr"].all()
    assert not outcomes["baseline"].any()

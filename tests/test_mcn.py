"""The MCN: every output stays alive (architecture 2's one-sided leaky clip), mirrored states give mirrored
activations, shipped controllers keep their own architecture. Real model, real exact-solver tuples."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from engine.control.controller import load_controller
from engine.control.policy import PPOConfig, RunningNorm
from engine.learn.mcn_training import CoordinationBuffer, mcn_loss, tracking_error, train_mcn
from engine.learn.sampler import RolloutRequest, RolloutWorker
from engine.model.compiled import SIDED_MUSCLE_NAMES, moment_support
from engine.sim.balance_env import EnvConfig
from engine.sim.coordination import (
    LEGACY_MCN,
    ExactCoordinator,
    MCNConfig,
    MuscleCoordinationNet,
    NetworkCoordinator,
    mirror_muscles,
    mirror_tuples,
)

ROOT = Path(__file__).parents[1]
SOLEUS_L = SIDED_MUSCLE_NAMES.index("soleus_l")


FIRST_GENERATION_MCN_OUTPUTS = {  # NetworkCoordinator on one fixed random tuple, recorded before MCNConfig existed
    1: [0.121763, 0.429278, 0.555284, 0.959966, 0.982006, 0.434577, 0.495396, 0, 0,
        0.380579, 0, 0.788993, 0.742276, 0.992635, 0.823329, 0.555358, 0, 0],
    2: [0.363237, 0, 0.8869, 0.959788, 0.99855, 0.944164, 0.176373, 0, 0.062004,
        0.361908, 0, 0.86519, 0.947602, 0.998254, 0.948797, 0.250627, 0, 0.053652],
    3: [0.238714, 0, 0.656903, 0.954223, 0.994034, 0.697762, 0.362593, 0, 0,
        0.488839, 0, 0.868474, 0.79277, 0.997641, 0.923659, 0.467658, 0, 0],
}  # fmt: skip


@pytest.mark.parametrize("method", [1, 2, 3])
def test_first_generation_controllers_load_their_own_mcn_architecture(method):
    controller = load_controller(ROOT / "trained" / "experiments" / f"gen1_method{method}")
    assert controller.mcn.config == LEGACY_MCN
    rng = np.random.default_rng(17)
    A, b, tau = rng.normal(0, 40, (1, 6, 18)), rng.normal(0, 5, (1, 6)), rng.normal(0, 20, (1, 6))
    a = NetworkCoordinator(controller.mcn).excitations(A, b, tau)
    np.testing.assert_allclose(a[0], FIRST_GENERATION_MCN_OUTPUTS[method], atol=2e-6)
    x = torch.from_numpy(np.concatenate([A.reshape(1, -1), b, tau], 1).astype(np.float32) / 100.0)
    with torch.no_grad():
        np.testing.assert_allclose(controller.mcn(x).numpy()[0], a[0], atol=1e-6)


def _exact_tuples(n_envs: int, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 7 tuples logged while the exact solver drives an untrained policy, as the trainer's pre-training
    does, with per-side targets so that right and left differ."""
    worker = RolloutWorker(EnvConfig(symmetric_action=False), PPOConfig(), n_envs, seed)
    request = RolloutRequest(steps, worker.model.state_dict(), RunningNorm(28).state_dict(), None, True)
    return tuple(v.astype(float) for v in worker.rollout(request)["coordination"])


@pytest.fixture(scope="module")
def exact_tuples():
    torch.set_num_threads(1)
    return _exact_tuples(8, 128, seed=0), _exact_tuples(8, 32, seed=1)


def _pretrained(config: MCNConfig, tuples, steps: int = 500) -> MuscleCoordinationNet:
    torch.manual_seed(0)
    buffer = CoordinationBuffer(len(tuples[0]))
    buffer.add(*(v.astype(np.float32) for v in tuples))
    net = MuscleCoordinationNet(config)
    train_mcn(net, torch.optim.Adam(net.parameters(), 1e-3), buffer, steps, 256, np.random.default_rng(0), True)
    return net


MIRROR_RMS_TOLERANCE = 0.06
"""Mirror check of the briefly trained test MCN: RMS over held-out tuples and muscles of a(x) minus the
mirror image of a(mirrored x). The fully pre-trained MCN is about 0.01."""


@pytest.mark.parametrize("method", [1, 2, 3])
def test_shipped_controllers_have_the_second_generation_mcn(method):
    controller = load_controller(ROOT / "trained" / f"method{method}")
    assert controller.mcn.config == MCNConfig()
    rng = np.random.default_rng(17)
    A, b, tau = rng.normal(0, 40, (8, 6, 18)), rng.normal(0, 5, (8, 6)), rng.normal(0, 20, (8, 6))
    a = NetworkCoordinator(controller.mcn).excitations(A, b, tau)
    assert a.min() >= 0.0 and a.max() <= 1.0
    x = torch.from_numpy(np.concatenate([A.reshape(8, -1), b, tau], 1).astype(np.float32) / 100.0)
    with torch.no_grad():
        np.testing.assert_allclose(controller.mcn(x).numpy(), a, atol=1e-6)


def test_the_moment_support_holds_every_nonzero_entry_of_a_on_real_states(exact_tuples):
    A = np.concatenate([exact_tuples[0][0], exact_tuples[1][0]]).reshape(-1, 6 * 18)
    support = moment_support()
    # MuJoCo's tendon Jacobian has an entry on every dof between a muscle's attachments and the root, 19 a
    # leg; those on joints a muscle does not cross (the soleus on the hip) hold rounding, not zeros.
    assert support.size == 38
    outside = np.setdiff1d(np.arange(6 * 18), support)
    assert np.all(A[:, outside] == 0.0)
    assert np.all(np.any(A[:, support] != 0.0, axis=0))  # no entry in the support is always zero
    assert np.all(support % 18 // 9 == support // 18 // 3)  # a muscle acts on its own leg's joints only


@pytest.mark.parametrize("name", ["method1", "adaptive"])
def test_the_compacted_first_layer_gives_the_same_excitations_to_the_bit(exact_tuples, name):
    A, b, tau = (np.concatenate([part[j] for part in exact_tuples]) for j in range(3))
    mcn = load_controller(ROOT / "trained" / name).mcn
    full = NetworkCoordinator(mcn).excitations(A, b, tau)
    compact = NetworkCoordinator(mcn, moment_support())
    assert np.array_equal(compact.excitations(A, b, tau), full)
    assert np.array_equal(compact.excitations(A[:5], b[:5], tau[:5]), full[:5])  # a partly live batch
    assert 0.0 < full.mean() < 1.0


def test_a_briefly_pretrained_mcn_uses_every_muscle_and_is_mirror_symmetric(exact_tuples):
    train, held = exact_tuples
    report = tracking_error(_pretrained(MCNConfig(hidden=(64, 64)), train), *held)
    use = report["muscle_use"]
    assert use["every_muscle_used"], use["unused"]
    used = [n for n, f in use["exact_active_fraction"].items() if f >= 0.01]
    assert len(used) == 18 and min(use["recall"][n] for n in used) >= 0.5
    assert report["mirror"]["rms"] < MIRROR_RMS_TOLERANCE
    assert set(report["excitation_rms_difference_per_muscle"]) == set(SIDED_MUSCLE_NAMES)
    assert report["mcn_torque_rms_nm"] < 0.5 * report["desired_torque_rms_nm"]
    assert max(report["exact_torque_rms_nm_per_joint"].values()) < report["mcn_torque_rms_nm"] + 1.0
    # The paper's tanh-ReLU output without the leak, trained the same way, loses outputs for good.
    legacy = tracking_error(_pretrained(replace(LEGACY_MCN, hidden=(64, 64)), train), *held)
    assert legacy["muscle_use"]["unused"] and legacy["mirror"]["rms"] > 2 * MIRROR_RMS_TOLERANCE


def test_a_dead_output_gets_a_gradient_back_only_when_the_loss_wants_it_on(exact_tuples):
    A, b, tau = (torch.from_numpy(v[:512].astype(np.float32)) for v in exact_tuples[0])
    exact = ExactCoordinator().excitations(*(v.numpy().astype(float) for v in (A, b, tau)))
    assert (exact[:, SOLEUS_L] > 0.01).any()
    grads = {}
    for name, config in (("legacy", LEGACY_MCN), ("default", MCNConfig())):
        torch.manual_seed(0)
        net = MuscleCoordinationNet(replace(config, hidden=(32,)))
        with torch.no_grad():
            net.body[-1].bias[SOLEUS_L] = -50.0  # soleus_l is zero on every state
        mcn_loss(net, A, b, tau).backward()
        grads[name] = net.body[-1].bias.grad[SOLEUS_L].item()
    assert grads["legacy"] == 0.0 and grads["default"] < 0.0  # descent raises the dead output's bias
    # Outputs the loss wants off (every muscle pulls against the desired torque) get no push further below zero.
    net = MuscleCoordinationNet(MCNConfig(hidden=(32,)))
    with torch.no_grad():
        net.body[-1].bias[:] = -50.0
    pulling = A.abs() + 1.0
    mcn_loss(net, pulling, torch.zeros_like(b), torch.full_like(tau, -20.0)).backward()
    assert torch.all(net.body[-1].bias.grad == 0.0)


def test_mirror_tuples_mirror_the_exact_solution(exact_tuples):
    A, b, tau = (v[:64] for v in exact_tuples[1])
    a = ExactCoordinator().excitations(A, b, tau)
    mirrored = ExactCoordinator().excitations(*mirror_tuples(A, b, tau))
    np.testing.assert_allclose(mirror_muscles(mirrored), a, atol=1e-6)
    assert np.abs(a - mirror_muscles(a)).max() > 0.05  # per-side targets: the tuples themselves are asymmetric

"""The free-pelvis variant (EnvConfig.pelvis_joint = "free"): Algorithm 1 on a quaternion root, the baseline
controller in and out of the sagittal plane, and a free controller trained and evaluated from the command line.
The planar task stays bit for bit what it was."""

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
from test_world import step_together_and_apart

from engine.cli import parser
from engine.control.classical import LQRController
from engine.control.controller import BaselineController, load_controller
from engine.learn.train import Trainer
from engine.model.compiled import load_model, model_index
from engine.model.pelvis import pelvis_pitch, set_pelvis_pitch
from engine.model.world import load_world, world_views
from engine.provenance import model_hash
from engine.sim.balance_env import BatchedBalanceEnv, EnvConfig
from engine.sim.config import BODY_OBSERVATION_DIM
from engine.sim.coordination import ExactCoordinator
from engine.sim.rsi import REFERENCE_ANKLE_RAD, initialise_state

ROOT = Path(__file__).parents[1]
PLANAR_ROLLOUT = ROOT / "tests" / "data" / "planar_rollout.npz"
RSI_STATES = [(-0.2, 0.3), (REFERENCE_ANKLE_RAD, 0.0), (0.35, -0.6)]


def _planar_rollout(config: EnvConfig) -> dict[str, np.ndarray]:
    """Six control steps of three planar environments from distinct initial states, the targets moving."""
    env = BatchedBalanceEnv(3, config, ExactCoordinator(), seed=0)
    obs = [env.reset(initial_ankle=np.array([[0.05, 0.0], [0.12, -0.3], [0.2, 0.15]]))]
    rewards, reasons = [], []
    for k in range(6):
        base = np.tile(np.array(config.target_posture), 1 if config.symmetric_action else 2)
        action = base + 0.05 * np.sin(np.arange(3 * env.action_dim).reshape(3, -1) + k)
        o, r, _, _, info = env.step(action)
        obs.append(o)
        rewards.append(r)
        reasons.append(info["reason"])
    return {
        "obs": np.array(obs),
        "reward": np.array(rewards),
        "reason": np.array(reasons),
        "qpos": env.qpos.copy(),
        "qvel": env.qvel.copy(),
        "activation": env.activation.copy(),
        "com": env.com_state(),
        "joints": env.joint_angles(),
    }


def test_the_planar_task_is_what_it_was_before_the_free_variant():
    """tests/data/planar_rollout.npz was written by this rollout with the code before the free variant. Bit for
    bit up to rounding: another numpy or MuJoCo build may sum in another order (a fresh install differed by up
    to 3e-15 on the same code); a change to the task moves it by orders of magnitude more."""
    recorded = np.load(PLANAR_ROLLOUT)
    for name, config in {"symmetric": EnvConfig(), "per_side": EnvConfig(symmetric_action=False)}.items():
        for key, value in _planar_rollout(config).items():
            want = recorded[f"{name}_{key}"]
            np.testing.assert_allclose(value, want, rtol=1e-12, atol=1e-13, err_msg=f"{name} {key}")


def _foot_com_speed(m: mujoco.MjModel, d: mujoco.MjData, feet: tuple[int, int]) -> float:
    jac = np.zeros((3, m.nv))
    speeds = []
    for body in feet:
        mujoco.mj_jacBodyCom(m, d, jac, None, body)
        speeds.append(np.linalg.norm(jac @ d.qvel))
    return max(speeds)


def roll_pitch_yaw(quat: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler angles (3,) of a unit quaternion (w, x, y, z): roll about x, pitch about y, yaw about z."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, quat)
    R = R.reshape(3, 3)
    return np.array([np.arctan2(R[2, 1], R[2, 2]), -np.arcsin(R[2, 0]), np.arctan2(R[1, 0], R[0, 0])])


@pytest.mark.parametrize(("angle", "velocity"), RSI_STATES)
def test_algorithm1_on_the_free_pelvis_gives_the_planar_initial_state(angle, velocity):
    free, planar = load_model("free"), load_model("planar")
    fi, pi = model_index(free), model_index(planar)
    fd, pd = mujoco.MjData(free), mujoco.MjData(planar)
    initialise_state(free, fd, fi, angle, velocity)
    initialise_state(planar, pd, pi, angle, velocity)
    for m, d in ((free, fd), (planar, pd)):
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
    quat = fd.qpos[fi.pelvis_quat_qpos : fi.pelvis_quat_qpos + 4]
    assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-12)
    assert roll_pitch_yaw(quat)[[0, 2]] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert pelvis_pitch(fd.qpos[None], fi)[0] == pytest.approx(-angle, abs=1e-12)
    assert fd.qpos[fi.actuated_qpos] == pytest.approx([0, 0, angle, 0, 0, angle], abs=1e-15)
    for body in fi.foot_bodies:  # feet flat, in place, at rest
        assert fd.xmat[body] == pytest.approx(np.eye(3).ravel(), abs=1e-9)
    assert _foot_com_speed(free, fd, fi.foot_bodies) < 1e-4
    pelvis = free.body("pelvis").id
    assert fd.subtree_com[pelvis] == pytest.approx(pd.subtree_com[pelvis], abs=1e-9)  # COM: the planar one's
    assert fd.subtree_linvel[pelvis] == pytest.approx(pd.subtree_linvel[pelvis], abs=1e-6)
    assert fd.subtree_com[pelvis, 1] == pytest.approx(0.0, abs=1e-12)
    # MuJoCo's free-joint angular velocity is in the pelvis frame: a short integration turns the pitch at
    # the rate Algorithm 1 asked for (the pelvis turns opposite to the ankles).
    h = 1e-7
    ahead = fd.qpos.copy()
    mujoco.mj_integratePos(free, ahead, fd.qvel, h)
    rate = (pelvis_pitch(ahead[None], fi)[0] - pelvis_pitch(fd.qpos[None], fi)[0]) / h
    assert rate == pytest.approx(-velocity, abs=1e-6)


def _baseline_trial(pelvis_joint: str, control_steps: int) -> tuple[BatchedBalanceEnv, list[dict]]:
    controller = BaselineController(EnvConfig(pelvis_joint=pelvis_joint))
    env = BatchedBalanceEnv(1, controller.env_config, controller.coordinator(), seed=0)
    obs = env.reset(initial_ankle=np.array([[REFERENCE_ANKLE_RAD, 0.0]]))
    steps = []
    for _ in range(control_steps):
        obs, *_ = env.step(controller.targets(obs))
        assert env.alive[0], f"{pelvis_joint}: ended as {env.reason[0]}"
        steps.append({"obs": obs[0].copy(), "qpos": env.qpos[0].copy()})
    return env, steps


def test_the_baseline_on_the_free_pelvis_stays_in_the_sagittal_plane_and_moves_as_the_planar_model():
    env, free = _baseline_trial("free", 30)  # 1 s
    _, planar = _baseline_trial("planar", 6)  # 0.2 s
    quat = env.index.pelvis_quat_qpos
    for step in free:
        assert np.linalg.norm(step["qpos"][quat : quat + 4]) == pytest.approx(1.0, abs=1e-12)
    lateral = max(abs(step["qpos"][1]) for step in free)
    roll_yaw = max(np.abs(roll_pitch_yaw(step["qpos"][quat : quat + 4])[[0, 2]]).max() for step in free)
    com_y = max(np.abs(step["obs"][BODY_OBSERVATION_DIM + 7 :]).max() for step in free)  # the COMs' y velocity
    first = list(zip(free, planar, strict=False))
    position = max(np.abs(f["obs"][:14] - p["obs"][:14]).max() for f, p in first)
    velocity = max(np.abs(f["obs"][14:28] - p["obs"][14:28]).max() for f, p in first)
    # Measured: 5e-17 m, 7e-17 rad, 4e-16 m/s (rounding); 1.6e-4 m and 1.6e-3 m/s. Without contacts the two
    # models' accelerations agree exactly: the difference is the soft contact solution, whose lateral
    # friction directions act only on the free model.
    assert lateral < 1e-12 and roll_yaw < 1e-12 and com_y < 1e-12
    assert position < 5e-4 and velocity < 5e-3


def test_a_free_controller_trains_with_ppo_flags_and_evaluates_from_the_command_line_on_a_one_sided_patient(tmp_path):
    profile = tmp_path / "left0.json"
    profile.write_text(json.dumps({"side_strength": {"l": 0.0}}))
    out = tmp_path / "free"
    tiny = ("--iterations", "1", "--workers", "1", "--envs-per-worker", "32", "--mcn-pretrain-transitions", "64")
    tiny += ("--mcn-pretrain-steps", "5", "--mcn-steps-per-iteration", "2", "--learning-rate", "3e-5", "--epochs", "3")
    task = ("--pelvis-joint", "free", "--symmetric-action", "false", "--profile", str(profile))
    trained = _balance("train", "--method", "1", *tiny, *task, "--out", str(out), "--json")
    assert trained.returncode == 0, trained.stderr
    controller = load_controller(out)
    assert controller.env_config.pelvis_joint == "free" and not controller.env_config.symmetric_action
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["env_config"]["pelvis_joint"] == "free"
    assert (meta["ppo_config"]["learning_rate"], meta["ppo_config"]["epochs"]) == (3e-5, 3)
    resumed = Trainer.resume(out, log=lambda *_: None)
    assert resumed.base_env_config.pelvis_joint == "free" and resumed.ppo.learning_rate == 3e-5

    evaluated = _balance(
        "evaluate", "--controller", str(out), "--trials", "4", "--workers", "1", "--profile", str(profile), "--json"
    )
    assert evaluated.returncode == 0, evaluated.stderr
    result = json.loads(evaluated.stdout)
    assert result["trials"] == 4 and result["profile"]["side_strength"] == {"l": 0.0}
    assert result["model_sha256"] == model_hash("free") != model_hash("planar")


def _balance(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "engine.cli", *args], capture_output=True, text=True, cwd=ROOT)


def test_controllers_saved_before_the_free_variant_load_as_planar():
    shipped = ROOT / "trained" / "method1"
    saved = torch.load(shipped / "controller.pt", weights_only=True)
    assert "pelvis_joint" not in saved["env_config"]
    assert load_controller(shipped).env_config.pelvis_joint == "planar"


def test_the_pelvis_joint_is_checked_and_the_classical_controller_refuses_the_free_model(capsys):
    train = ["train", "--method", "1", "--out", "unused", "--pelvis-joint"]
    assert parser().parse_args([*train, "free"]).pelvis_joint == "free"
    with pytest.raises(SystemExit):
        parser().parse_args([*train, "ball"])
    assert "--pelvis-joint must be planar or free, got ball" in capsys.readouterr().err
    with pytest.raises(ValueError, match="pelvis_joint must be one of"):
        EnvConfig(pelvis_joint="ball")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="pelvis_joint must be 'planar'"):
        LQRController(EnvConfig(pelvis_joint="free"))


def test_free_copies_in_one_world_move_as_separate_simulations(rng):
    single, world = load_model("free"), load_world(2, "free")
    index = model_index(single)
    data = mujoco.MjData(world)
    views = world_views(single, world, data)
    alone = [mujoco.MjData(single) for _ in range(2)]
    for i, d in enumerate(alone):
        mujoco.mj_resetDataKeyframe(single, d, single.key("upright").id)
        set_pelvis_pitch(d.qpos, index, 0.03 * (2 * i - 1))
        d.qvel[:] = rng.normal(0.0, 0.3, single.nv)
        views.qpos[i], views.qvel[i] = d.qpos, d.qvel
    step_together_and_apart(single, world, data, views, alone, rng, 100)
    for i, d in enumerate(alone):
        assert views.qpos[i] == pytest.approx(d.qpos, abs=1e-10)
        assert views.qvel[i] == pytest.approx(d.qvel, abs=1e-8)

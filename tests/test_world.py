"""N copies of the model in one MuJoCo world move exactly as N separate simulations."""

import mujoco
import numpy as np
import pytest

from engine.model.compiled import load_model
from engine.model.world import load_world, mass_matrix_gather, world_views


def step_together_and_apart(single, world, data, views, alone: list, rng, steps: int) -> None:
    """Step the world and each separate copy in `alone` with the same random muscle tensions."""
    for _ in range(steps):
        tension = rng.uniform(0.0, 400.0, (len(alone), single.nu))
        views.ctrl[:] = tension
        mujoco.mj_step(world, data)
        for d, t in zip(alone, tension, strict=True):
            d.ctrl[:] = t
            mujoco.mj_step(single, d)


def test_copies_in_one_world_move_as_separate_simulations(rng):
    single, world = load_model(), load_world(3)
    data = mujoco.MjData(world)
    views = world_views(single, world, data)
    alone = [mujoco.MjData(single) for _ in range(3)]
    for i, d in enumerate(alone):
        mujoco.mj_resetDataKeyframe(single, d, single.key("upright").id)
        d.qpos[2] += 0.03 * (i - 1)  # different pelvis tilts: different contacts and motions
        d.qvel[:] = rng.normal(0.0, 0.3, single.nv)
        views.qpos[i], views.qvel[i] = d.qpos, d.qvel
    step_together_and_apart(single, world, data, views, alone, rng, 300)
    assert np.abs(np.stack([d.qpos for d in alone]) - np.stack([d.qpos for d in alone])[0]).max() > 0.01
    for i, d in enumerate(alone):
        assert views.qpos[i] == pytest.approx(d.qpos, abs=1e-10)
        assert views.qvel[i] == pytest.approx(d.qvel, abs=1e-8)
        assert views.sensordata[i] == pytest.approx(d.sensordata, abs=1e-8)
        assert views.ten_J[i] == pytest.approx(d.ten_J, abs=1e-10)
        gather = mass_matrix_gather(single)
        dense = np.zeros((single.nv, single.nv))
        mujoco.mj_fullM(single, d, dense)
        assert np.append(views.M[i], 0.0)[gather] == pytest.approx(dense, abs=1e-10)
        assert views.xpos[i] == pytest.approx(d.xpos[1:], abs=1e-10)


def test_world_rejects_a_mismatched_single_model():
    world = load_world(2)
    other = load_model("free")
    with pytest.raises(ValueError, match="world"):
        world_views(other, world, mujoco.MjData(world))

"""N copies of the model (either pelvis variant) in one MuJoCo world, so that one `mj_step` advances a whole batch.

The copies share the floor and nothing else: foot spheres collide with the floor only (contype 1,
conaffinity 0 against the floor's 0/1), and MuJoCo solves each copy's contacts as its own constraint
island, so a copy moves exactly as it would alone (a test checks it to 1e-12). The gain is on the
Python side: every per-copy array is a (N, ...) reshape of one contiguous MjData buffer, read and written
in one numpy operation instead of one call per environment.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import mujoco
import numpy as np

from engine.model.compiled import PelvisJoint, model_path


def compile_world(n: int, spec: Callable[[], mujoco.MjSpec], elements: tuple[str, ...] = ()) -> mujoco.MjModel:
    """n copies of the single-copy model that `spec()` makes, attached to one world that keeps the first spec's
    options, defaults and floor (its bodies, sensors, actuators, tendons, keys and `elements` deleted)."""
    world = spec()
    # Delete in this order (a body takes its sites with it).
    for kind in ("bodies", "sensors", "actuators", "tendons", "keys", *elements):
        source = world.worldbody.bodies if kind == "bodies" else getattr(world, kind)
        for element in list(source):
            world.delete(element)
    for i in range(n):
        copy_spec = spec()
        copy_spec.delete(copy_spec.geom("floor"))
        copy_spec.delete(copy_spec.key("upright"))
        world.attach(copy_spec, prefix=f"b{i}/", frame=world.worldbody.add_frame())
    m = world.compile()
    # One copy going non-finite must not make MuJoCo reset every copy; the environment ends that one.
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    return m


@cache
def _compiled_world(n: int, pelvis_joint: PelvisJoint) -> mujoco.MjModel:
    path = str(model_path(pelvis_joint))
    return compile_world(n, lambda: mujoco.MjSpec.from_file(path))


def load_world(n: int, pelvis_joint: PelvisJoint = "planar") -> mujoco.MjModel:
    """A fresh MjModel (callers may change it) holding n copies of the model with this pelvis joint."""
    return copy.copy(_compiled_world(n, pelvis_joint))


@dataclass(frozen=True)
class WorldViews:
    """(N, ...) views into one MjData of a world: row i is copy i's own array of the single model."""

    qpos: np.ndarray  # (N, nq)
    qvel: np.ndarray  # (N, nv)
    qacc_warmstart: np.ndarray  # (N, nv)
    ctrl: np.ndarray  # (N, nu)
    sensordata: np.ndarray  # (N, nsensordata)
    ten_J: np.ndarray  # noqa: N815 (MjData's name)  (N, nJten) in the single model's sparse layout
    M: np.ndarray  # (N, nM): the sparse inertia matrix in the single model's layout
    qfrc_bias: np.ndarray  # (N, nv)
    qfrc_constraint: np.ndarray  # (N, nv)
    xpos: np.ndarray  # (N, nbody - 1, 3): the single model's bodies 1.. (the world body is shared)


def world_views(single: mujoco.MjModel, world: mujoco.MjModel, data: mujoco.MjData) -> WorldViews:
    """Views of `data` (of `world`) per copy; raises if the world's layout is not n stacked singles."""
    n = world.nv // single.nv
    _check_layout(single, world, n)
    rows = (n, -1)
    return WorldViews(
        qpos=data.qpos.reshape(rows),
        qvel=data.qvel.reshape(rows),
        qacc_warmstart=data.qacc_warmstart.reshape(rows),
        ctrl=data.ctrl.reshape(rows),
        sensordata=data.sensordata.reshape(rows),
        ten_J=data.ten_J.reshape(rows),
        M=data.M.reshape(rows),
        qfrc_bias=data.qfrc_bias.reshape(rows),
        qfrc_constraint=data.qfrc_constraint.reshape(rows),
        xpos=data.xpos[1:].reshape(n, single.nbody - 1, 3),
    )


def _check_layout(single: mujoco.MjModel, world: mujoco.MjModel, n: int) -> None:
    stacked = {
        "nq": (world.nq, n * single.nq),
        "nu": (world.nu, n * single.nu),
        "nsensordata": (world.nsensordata, n * single.nsensordata),
        "nJten": (world.nJten, n * single.nJten),
        "nM": (world.nM, n * single.nM),
        "nbody": (world.nbody - 1, n * (single.nbody - 1)),
    }
    for name, (got, want) in stacked.items():
        if got != want:
            raise ValueError(f"world {name} is {got}, not {want} for {n} copies")
    offsets = np.arange(n)[:, None]
    if not (
        np.array_equal(world.M_rowadr.reshape(n, -1), single.M_rowadr + offsets * single.nM)
        and np.array_equal(world.M_colind.reshape(n, -1), single.M_colind + offsets * single.nv)
        and np.array_equal(world.ten_J_colind.reshape(n, -1), single.ten_J_colind + offsets * single.nv)
        and np.array_equal(world.ten_J_rownnz.reshape(n, -1), np.tile(single.ten_J_rownnz, (n, 1)))
        and np.array_equal(world.sensor_type.reshape(n, -1), np.tile(single.sensor_type, (n, 1)))
    ):
        raise ValueError("world arrays are not the single model's, stacked copy after copy")


def mass_matrix_gather(single: mujoco.MjModel) -> np.ndarray:
    """Indices (nv, nv) into MjData.M with one zero appended (index nM): `padded_M[..., gather]` is the dense
    mass matrix that mj_fullM writes; entries between separate branches (the two legs) read the zero."""
    probe = mujoco.MjData(single)
    probe.M[:] = np.arange(single.nM) + 1.0
    dense = np.zeros((single.nv, single.nv))
    mujoco.mj_fullM(single, probe, dense)
    gather = np.rint(dense).astype(int) - 1
    return np.where(gather >= 0, gather, single.nM)

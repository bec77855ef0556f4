"""The committed MJCF files, loaded, with the index maps the rest of the engine uses."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import mujoco
import numpy as np

from engine.model.mjcf import ModelOptions, PelvisJoint, build_mjcf
from engine.model.tables import MODELS_DIR

SIDES = ("r", "l")
LEG_JOINTS = ("hip_flexion", "knee_angle", "ankle_angle")
MUSCLE_NAMES = ("hamstrings", "bifemsh", "glut_max", "iliopsoas", "rect_fem", "vasti", "gastroc", "soleus", "tib_ant")
SIDED_MUSCLE_NAMES = tuple(f"{mu}_{s}" for s in SIDES for mu in MUSCLE_NAMES)
OBSERVED_BODIES = ("pelvis", *(f"{b}_{s}" for s in SIDES for b in ("femur", "tibia", "foot")))
"""The bodies whose COMs the observation holds, in its order (ModelIndex.sensor_body_pos)."""
"""(18,) the model's muscles, right side first, as its tendons are ordered."""
SIDED_JOINT_NAMES = tuple(f"{j}_{s}" for s in SIDES for j in LEG_JOINTS)
"""(6,) the actuated joints, right side first: the order of desired torques and of A's rows."""


def named(names: tuple[str, ...], values: np.ndarray, digits: int = 4) -> dict[str, float]:
    """values (len(names),), e.g. per muscle or per joint, as a JSON-ready {name: value} rounded to digits."""
    return {n: round(float(v), digits) for n, v in zip(names, values, strict=True)}


def model_path(pelvis_joint: PelvisJoint = "planar") -> Path:
    return MODELS_DIR / f"gait2d_{pelvis_joint}.xml"


def write_model_files() -> list[Path]:
    """Regenerate every committed MJCF variant; returns the paths written."""
    paths = []
    for variant in ("planar", "free"):
        path = model_path(variant)  # type: ignore[arg-type]
        path.write_text(build_mjcf(ModelOptions(pelvis_joint=variant)))  # type: ignore[arg-type]
        paths.append(path)
    return paths


@cache
def _xml(pelvis_joint: PelvisJoint) -> str:
    return model_path(pelvis_joint).read_text()


def load_model(pelvis_joint: PelvisJoint = "planar") -> mujoco.MjModel:
    """A fresh MjModel (callers may change it) from the committed file."""
    return mujoco.MjModel.from_xml_string(_xml(pelvis_joint))


@dataclass(frozen=True)
class ModelIndex:
    """Where things live in qpos, qvel, tendons and sensordata of a compiled model."""

    n_dof: int
    actuated_dofs: np.ndarray  # (6,) dof indices of hip, knee, ankle: right then left
    actuated_qpos: np.ndarray  # (6,) qpos indices of the same joints
    muscle_names: tuple[str, ...]  # (18,) right side first, as the tendons are ordered
    sensor_length: slice
    sensor_velocity: slice
    sensor_com_pos: slice
    sensor_com_vel: slice
    sensor_body_pos: np.ndarray  # (7, 3) sensordata indices: pelvis, femur/tibia/foot r, then l
    sensor_body_vel: np.ndarray  # (7, 3)
    sensor_head: slice
    foot_bodies: tuple[int, int]
    pelvis_joint: PelvisJoint
    pelvis_height_qpos: int
    pelvis_tilt_qpos: int | None  # the planar tilt hinge; None for the free pelvis
    pelvis_quat_qpos: int | None  # the free pelvis's first quaternion entry (w, x, y, z); None when planar
    pelvis_translation_qpos: np.ndarray  # (k,) the pelvis translations: planar x, z (k = 2); free x, y, z
    pelvis_translation_dofs: np.ndarray  # (k,) the same translations' dofs
    pelvis_translation_axes: np.ndarray  # (k,) the world axis (0 x, 1 y, 2 z) each translates along
    pelvis_rotation_dofs: np.ndarray  # planar (1,) the tilt; free (3,) the angular velocity in the pelvis frame

    @property
    def n_muscles(self) -> int:
        return len(self.muscle_names)


def _sensor_slice(m: mujoco.MjModel, name: str) -> slice:
    s = m.sensor(name)
    return slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))


def model_index(m: mujoco.MjModel) -> ModelIndex:
    joints = SIDED_JOINT_NAMES
    muscles = SIDED_MUSCLE_NAMES
    if tuple(m.tendon(i).name for i in range(m.ntendon)) != muscles:
        raise ValueError("tendon order differs from the expected muscle order")
    bodies = OBSERVED_BODIES
    first, last = m.sensor(f"len/{muscles[0]}").adr[0], m.sensor(f"len/{muscles[-1]}").adr[0]
    vfirst = m.sensor(f"vel/{muscles[0]}").adr[0]
    planar = m.joint(0).type != mujoco.mjtJoint.mjJNT_FREE
    root = _planar_root(m) if planar else _free_root(m)
    return ModelIndex(
        n_dof=m.nv,
        actuated_dofs=np.array([m.joint(j).dofadr[0] for j in joints]),
        actuated_qpos=np.array([m.joint(j).qposadr[0] for j in joints]),
        muscle_names=muscles,
        sensor_length=slice(int(first), int(last + 1)),
        sensor_velocity=slice(int(vfirst), int(vfirst + len(muscles))),
        sensor_com_pos=_sensor_slice(m, "com_pos"),
        sensor_com_vel=_sensor_slice(m, "com_vel"),
        sensor_body_pos=np.array([np.arange(3) + m.sensor(f"pos/{b}").adr[0] for b in bodies]),
        sensor_body_vel=np.array([np.arange(3) + m.sensor(f"vel/{b}").adr[0] for b in bodies]),
        sensor_head=_sensor_slice(m, "pos/head"),
        foot_bodies=(m.body("foot_r").id, m.body("foot_l").id),
        pelvis_joint="planar" if planar else "free",
        **root,
    )


def _planar_root(m: mujoco.MjModel) -> dict:
    translations = [m.joint(name) for name in ("pelvis_tx", "pelvis_ty")]
    tilt = m.joint("pelvis_tilt")
    return {
        "pelvis_height_qpos": int(m.joint("pelvis_ty").qposadr[0]),
        "pelvis_tilt_qpos": int(tilt.qposadr[0]),
        "pelvis_quat_qpos": None,
        "pelvis_translation_qpos": np.array([j.qposadr[0] for j in translations]),
        "pelvis_translation_dofs": np.array([j.dofadr[0] for j in translations]),
        "pelvis_translation_axes": np.array([int(np.argmax(np.abs(j.axis))) for j in translations]),
        "pelvis_rotation_dofs": np.array([tilt.dofadr[0]]),
    }


def _free_root(m: mujoco.MjModel) -> dict:
    free = m.joint(0)  # qpos: position (3), quaternion (4); dofs: linear velocity (world), angular (body frame)
    qpos, dof = int(free.qposadr[0]), int(free.dofadr[0])
    return {
        "pelvis_height_qpos": qpos + 2,
        "pelvis_tilt_qpos": None,
        "pelvis_quat_qpos": qpos + 3,
        "pelvis_translation_qpos": qpos + np.arange(3),
        "pelvis_translation_dofs": dof + np.arange(3),
        "pelvis_translation_axes": np.arange(3),
        "pelvis_rotation_dofs": dof + 3 + np.arange(3),
    }


def tendon_jacobian_scatter(m: mujoco.MjModel) -> np.ndarray:
    """Flat indices (nnz,) of `data.ten_J`'s sparse entries in a dense (ntendon, nv) matrix.

    MuJoCo 4 stores the tendon Jacobian row-sparse with a structure fixed at compile time, so a
    dense copy is one scatter: dense.reshape(-1)[scatter] = data.ten_J.
    """
    rows = np.repeat(np.arange(m.ntendon), m.ten_J_rownnz)
    return rows * m.nv + m.ten_J_colind[: rows.size]


def moment_entries(m: mujoco.MjModel, actuated_dofs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which of `data.ten_J`'s sparse entries fall on the actuated dofs (k,), and where each lands in the
    flat (n_actuated * ntendon) moment matrix (k,): the entries that a muscle crossing a joint fills."""
    tendon, dof = np.divmod(tendon_jacobian_scatter(m), m.nv)
    slot = np.full(m.nv, -1)
    slot[actuated_dofs] = np.arange(actuated_dofs.size)
    entries = np.flatnonzero(slot[dof] >= 0)
    return entries, slot[dof[entries]] * m.ntendon + tendon[entries]


@cache
def moment_support(pelvis_joint: PelvisJoint = "planar") -> np.ndarray:
    """Flat indices into the (6, 18) moment matrix of the entries that can be nonzero, sorted: those of the
    tendon Jacobian's structure, every dof between a muscle's attachments and the root (38 of 108; the other
    leg's joints never). Every other entry is exactly zero in every state."""
    m = load_model(pelvis_joint)
    support = np.unique(moment_entries(m, model_index(m).actuated_dofs)[1])
    support.setflags(write=False)
    return support


def dense_tendon_jacobian(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """dL/dq of every tendon, (ntendon, nv), for the positions last computed in `d`."""
    dense = np.zeros(m.ntendon * m.nv)
    dense[tendon_jacobian_scatter(m)] = d.ten_J
    return dense.reshape(m.ntendon, m.nv)


def pose_legs(m: mujoco.MjModel, d: mujoco.MjData, pose_deg: np.ndarray, legs: int = 1) -> None:
    """Reset `d` to the upright keyframe, set hip flexion, knee and ankle (3,) in degrees on the right leg
    (legs=1) or on both (legs=2), and compute positions (tendon lengths and Jacobians included)."""
    qpos = model_index(m).actuated_qpos
    mujoco.mj_resetDataKeyframe(m, d, m.key("upright").id)
    d.qpos[qpos[: 3 * legs]] = np.radians(np.tile(pose_deg, legs))
    mujoco.mj_fwdPosition(m, d)

"""The model scaled to a Body: lengths by height, masses by mass, inertias by mass x length^2, in place.

Scaling is uniform: every position in a body frame (bodies, COMs, joints, geoms, sites), every geom size and
bounding volume, and every muscle length (the tendon paths follow their sites; optimal fibre and tendon slack
lengths are multiplied alike) take the length scale s = height / 1.80 m; every segment mass takes the mass
scale mu = mass / 75.16 kg and every inertia mu s^2. Joint angles, normalised fibre lengths and the COM's
angle over the feet are unchanged at every pose, the COM height and the foot length take s, the total mass is
mass_kg. mj_setConst then recomputes what MuJoCo derives from these (subtree masses, inverse weights, tendon
lengths at qpos0), and the two statistics the solver reads (mean inertia and mean mass) are recomputed as
MuJoCo's compiler does; a test checks all of it against MuJoCo's own compilation of a scaled MjSpec. Only the
statistics for rendering (meansize, extent, center) are left as compiled.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from engine.model.compiled import PelvisJoint, load_model, model_index
from engine.sim.human.body import Body
from engine.sim.muscles import MuscleParameters


@dataclass(frozen=True)
class CopyElements:
    """The element ids of one copy of the single model in a MjModel (the single model itself, or a world)."""

    body: np.ndarray  # (nbody - 1,) every body but the world
    geom: np.ndarray  # (k,) every geom but the floor
    site: np.ndarray  # (nsite,)
    joint: np.ndarray  # (njnt,)
    tendon: np.ndarray  # (ntendon,)
    actuator: np.ndarray  # (nu,)


def single_elements(m: mujoco.MjModel) -> CopyElements:
    """The biped's own elements of a single model: the pelvis's subtree (not the world, the floor or a
    platform), its geoms, sites and joints, and every tendon and actuator (the muscles)."""
    body = np.flatnonzero(m.body_rootid == m.body("pelvis").id)
    return CopyElements(
        body=body,
        geom=np.flatnonzero(np.isin(m.geom_bodyid, body)),
        site=np.flatnonzero(np.isin(m.site_bodyid, body)),
        joint=np.flatnonzero(np.isin(m.jnt_bodyid, body)),
        tendon=np.arange(m.ntendon),
        actuator=np.arange(m.nu),
    )


def world_copy_elements(single: mujoco.MjModel, world: mujoco.MjModel, i: int) -> CopyElements:
    """Copy i's biped elements in a world of engine.model.world (or engine.model.platform): the single model's,
    found by name under the copy's prefix `b{i}/`."""
    own = single_elements(single)
    kinds = {
        "body": mujoco.mjtObj.mjOBJ_BODY,
        "geom": mujoco.mjtObj.mjOBJ_GEOM,
        "site": mujoco.mjtObj.mjOBJ_SITE,
        "joint": mujoco.mjtObj.mjOBJ_JOINT,
        "tendon": mujoco.mjtObj.mjOBJ_TENDON,
        "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
    }
    ids = {}
    for field, kind in kinds.items():
        names = (mujoco.mj_id2name(single, kind, int(k)) for k in getattr(own, field))
        ids[field] = np.array([mujoco.mj_name2id(world, kind, f"b{i}/{name}") for name in names], dtype=int)
        if np.any(ids[field] < 0):
            raise ValueError(f"copy {i} of the world lacks some of the single model's {field}s")
    return CopyElements(**ids)


def scale_elements(m: mujoco.MjModel, e: CopyElements, body: Body) -> None:
    """Scale one copy's elements of m in place to `body` (from the paper model's values). Call mj_setConst
    afterwards (scale_model and scale_world_copies do)."""
    s, mu = body.length_scale, body.mass_scale
    m.body_pos[e.body] *= s
    m.body_ipos[e.body] *= s
    m.body_mass[e.body] *= mu
    m.body_inertia[e.body] *= mu * s * s
    m.jnt_pos[e.joint] *= s
    for field in ("geom_pos", "geom_size", "geom_rbound", "geom_aabb"):
        getattr(m, field)[e.geom] *= s
    m.site_pos[e.site] *= s
    m.site_size[e.site] *= s
    m.tendon_lengthspring[e.tendon] *= s
    m.actuator_lengthrange[e.actuator] *= s
    for b in e.body:  # each body's bounding-volume hierarchy (midphase collision), in its own frame
        first = m.body_bvhadr[b]
        if first >= 0:
            m.bvh_aabb[first : first + m.body_bvhnum[b]] *= s


def set_constants(m: mujoco.MjModel) -> None:
    """mj_setConst, then the solver's statistics as the compiler sets them: the mean diagonal of the mass
    matrix at qpos0 (its convergence scale) and the mean body mass."""
    d = mujoco.MjData(m)
    mujoco.mj_setConst(m, d)
    mujoco.mj_forward(m, d)
    diagonal = d.M[m.M_rowadr + m.M_rownnz - 1]  # each row of the sparse lower triangle ends on its diagonal
    m.stat.meaninertia = float(diagonal.mean())
    m.stat.meanmass = float(m.body_mass[1:].sum() / (m.nbody - 1))


def scale_model(m: mujoco.MjModel, body: Body) -> None:
    """Scale a single model (load_model's) in place to `body`, its upright keyframe's pelvis height included."""
    scale_elements(m, single_elements(m), body)
    height = model_index(m).pelvis_height_qpos
    m.key_qpos[:, height] *= body.length_scale
    set_constants(m)


def body_model(body: Body, pelvis_joint: PelvisJoint = "planar") -> mujoco.MjModel:
    """A fresh single model scaled to `body` (the committed model itself for the paper model's size)."""
    m = load_model(pelvis_joint)
    if not body.is_paper_size():
        scale_model(m, body)
    return m


def scale_world_copies(single: mujoco.MjModel, world: mujoco.MjModel, bodies: Sequence[Body | None]) -> None:
    """Scale copy i of a world (engine.model.world.load_world) in place to bodies[i] (None or the paper size:
    left as it is), then recompute the world's constants once. `single` is the unscaled single model."""
    scaled = [i for i, body in enumerate(bodies) if body is not None and not body.is_paper_size()]
    if not scaled:
        return
    first = world_copy_elements(single, world, 0)
    step = world_copy_elements(single, world, 1) if len(bodies) > 1 else first
    strides = {f: getattr(step, f) - getattr(first, f) for f in vars(first)}
    for i in scaled:  # the copies repeat one layout: copy i's ids are copy 0's plus i strides (checked by name)
        e = CopyElements(**{f: getattr(first, f) + i * strides[f] for f in strides})
        if mujoco.mj_id2name(world, mujoco.mjtObj.mjOBJ_BODY, int(e.body[0])) != f"b{i}/pelvis":
            e = world_copy_elements(single, world, i)
        scale_elements(world, e, bodies[i])  # type: ignore[arg-type]
    if scaled:
        set_constants(world)


def scale_env_models(single: mujoco.MjModel, world: mujoco.MjModel, body: Body, n_copies: int) -> None:
    """Scale an environment's single model and the n_copies copies of its world to one body, in place
    (nothing for the paper model's size)."""
    if body.is_paper_size():
        return
    scale_world_copies(single, world, [body] * n_copies)
    scale_model(single, body)


def body_muscles(body: Body, muscles: MuscleParameters | None = None) -> MuscleParameters:
    """The muscles (the tables' by default) with optimal fibre and tendon slack lengths scaled by height, so
    that every normalised fibre length and velocity at a pose is the paper model's. Peak forces unchanged."""
    p = muscles or MuscleParameters.from_tables()
    s = body.length_scale
    return replace(p, optimal_length=p.optimal_length * s, tendon_slack=p.tendon_slack * s)

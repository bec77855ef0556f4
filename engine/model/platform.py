"""The model standing on a platform that translates along x: the support surface of a platform perturbation.

Built at load time from the committed MJCF, which stays as it is: a `platform` body (a 100 kg box whose top is
the ground plane, z = 0) on a slide joint `platform_x` after the biped, so that every biped index is the
paper model's and the platform's dof is the last one. The floor no longer collides; explicit contact pairs
join each foot's contact spheres to its own copy's platform (geom filtering would let every copy's feet
touch every platform, since the copies stand in the same place), with the parameters MuJoCo would mix for a
sphere on the floor. The environment drives the slide kinematically, setting its position and velocity
between steps (engine.sim.support), so the contacts see the platform's true velocity and friction carries
the feet.
"""

from __future__ import annotations

import copy
from functools import cache

import mujoco
import numpy as np

from engine.model.compiled import PelvisJoint, model_path
from engine.model.world import compile_world

PLATFORM_BODY, PLATFORM_JOINT = "platform", "platform_x"
PLATFORM_MASS = 100.0
"""kg: heavy against the feet's forces within a step (its state is prescribed after each step anyway)."""
PLATFORM_HALF_SIZE = (1.0, 0.5, 0.05)
"""m: the box's half lengths along x, y, z."""


def platform_spec(pelvis_joint: PelvisJoint = "planar") -> mujoco.MjSpec:
    """The model's spec with the platform body, its slide, the contact pairs and the keyframe extended."""
    spec = mujoco.MjSpec.from_file(str(model_path(pelvis_joint)))
    floor = spec.geom("floor")
    floor.contype = floor.conaffinity = 0
    spheres = [g for g in spec.geoms if g.contype and g.name.startswith("foot_")]
    hx, hy, hz = PLATFORM_HALF_SIZE
    inertia = PLATFORM_MASS / 3.0 * np.array([hy**2 + hz**2, hx**2 + hz**2, hx**2 + hy**2])
    # The committed model takes no inertia from geoms: the body's is given (a uniform box's).
    body = spec.worldbody.add_body(name=PLATFORM_BODY, mass=PLATFORM_MASS, ipos=[0.0, 0.0, -hz], inertia=inertia)
    body.add_joint(name=PLATFORM_JOINT, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0], limited=False)
    body.add_geom(
        name="platform_top",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[hx, hy, hz],
        pos=[0.0, 0.0, -hz],
        contype=0,
        conaffinity=0,
        rgba=[0.6, 0.6, 0.65, 1.0],
    )
    for sphere in spheres:
        friction = np.maximum(np.asarray(sphere.friction), np.asarray(floor.friction))
        spec.add_pair(
            geomname1=sphere.name,
            geomname2="platform_top",
            condim=max(sphere.condim, floor.condim),
            friction=[friction[0], friction[0], friction[1], friction[2], friction[2]],
            solref=list(sphere.solref),
            solimp=list(sphere.solimp),
        )
    key = spec.key("upright")
    key.qpos = [*key.qpos, 0.0]
    return spec


def load_platform_model(pelvis_joint: PelvisJoint = "planar") -> mujoco.MjModel:
    """One copy of the model on its platform."""
    return copy.copy(_compiled_single(pelvis_joint))


@cache
def _compiled_single(pelvis_joint: PelvisJoint) -> mujoco.MjModel:
    return platform_spec(pelvis_joint).compile()


@cache
def _compiled_world(n: int, pelvis_joint: PelvisJoint) -> mujoco.MjModel:
    return compile_world(n, lambda: platform_spec(pelvis_joint), ("pairs",))


def load_platform_world(n: int, pelvis_joint: PelvisJoint = "planar") -> mujoco.MjModel:
    """n copies of the model, each on its own platform, in one world (as engine.model.world.load_world)."""
    return copy.copy(_compiled_world(n, pelvis_joint))


def platform_dof(m: mujoco.MjModel) -> int:
    """The platform slide's dof (and qpos) index in a single model: its last."""
    return int(m.jnt_dofadr[m.joint(PLATFORM_JOINT).id])

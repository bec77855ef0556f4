"""The human model's body: scaling keeps mass and COM height in proportion, in place as MuJoCo would compile it."""

import mujoco
import numpy as np
import pytest

from engine.model.compiled import load_model, model_path
from engine.model.constants import MODEL_STATURE_M
from engine.model.world import load_world, world_views
from engine.sim.balance_env import BatchedBalanceEnv
from engine.sim.config import EnvConfig
from engine.sim.human.body import PAPER_BODY, PAPER_HEIGHT_M, PAPER_MASS_KG, Body
from engine.sim.human.scaling import body_model, body_muscles, scale_world_copies, world_copy_elements
from engine.sim.muscles import MuscleParameters, muscle_state

BODIES = [Body(1.40, 35.0, "female"), Body(1.62, 64.0, "female"), Body(2.10, 150.0)]
FIELDS = ("body_pos", "body_ipos", "body_mass", "body_inertia", "body_iquat", "geom_pos", "geom_size", "geom_rbound")
FIELDS += ("geom_aabb", "site_pos", "bvh_aabb", "body_subtreemass", "dof_invweight0", "tendon_length0", "key_qpos")


def _upright(m: mujoco.MjModel) -> mujoco.MjData:
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("upright").id)
    mujoco.mj_forward(m, d)
    return d


def _foot(m: mujoco.MjModel, d: mujoco.MjData) -> tuple[float, float, float]:
    """Heel and toe sphere x and the COM x, relative to the right ankle."""
    ankle = d.xpos[m.body("foot_r").id][0]
    heel, toe = (d.geom(f"foot_r_{g}").xpos[0] - ankle for g in ("heel", "toe_medial"))
    return heel, toe, d.subtree_com[m.body("pelvis").id][0] - ankle


def test_the_default_body_is_the_paper_model():
    m = load_model()
    assert m.body_subtreemass[m.body("pelvis").id] == pytest.approx(PAPER_MASS_KG, abs=1e-9)
    assert PAPER_HEIGHT_M == MODEL_STATURE_M
    scaled = body_model(PAPER_BODY)
    for field in FIELDS:
        assert np.array_equal(getattr(scaled, field), getattr(m, field)), field


def test_body_ranges_are_named_in_the_error():
    with pytest.raises(ValueError, match=r"height_m must be a finite number in \[1.4, 2.1\] m, got 2.5"):
        Body(height_m=2.5)
    with pytest.raises(ValueError, match=r"mass_kg must be a finite number in \[35, 150\] kg"):
        Body(mass_kg=20.0)


@pytest.mark.parametrize("body", BODIES)
def test_mass_com_height_and_feet_scale_with_the_body(body):
    paper, m = load_model(), body_model(body)
    d0, d = _upright(paper), _upright(m)
    pelvis = m.body("pelvis").id
    assert m.body_subtreemass[pelvis] == pytest.approx(body.mass_kg, rel=5e-3)
    com_ratio = d.subtree_com[pelvis][2] / d0.subtree_com[pelvis][2]
    assert com_ratio == pytest.approx(body.height_m / PAPER_HEIGHT_M, rel=5e-3)
    heel0, toe0, com0 = _foot(paper, d0)
    heel, toe, com = _foot(m, d)
    assert toe - heel == pytest.approx((toe0 - heel0) * body.length_scale, rel=5e-3)  # foot length
    assert heel < com < toe  # standing upright, the COM is over the feet, in the same place along them
    assert (com - heel) / (toe - heel) == pytest.approx((com0 - heel0) / (toe0 - heel0), abs=1e-9)
    assert d.ncon == d0.ncon == 6  # every contact sphere touches the ground, none sinks
    assert np.allclose(d.contact.dist, d0.contact.dist * body.length_scale, atol=1e-12)  # as the paper's, scaled


def _compiled_scaled_spec(body: Body) -> mujoco.MjModel:
    """MuJoCo's own compilation of the committed model with every length, mass and inertia scaled."""
    spec = mujoco.MjSpec.from_file(str(model_path("planar")))
    s, mu = body.length_scale, body.mass_scale
    for b in spec.bodies[1:]:
        b.pos, b.ipos, b.mass = np.array(b.pos) * s, np.array(b.ipos) * s, b.mass * mu
        b.fullinertia = np.array(b.fullinertia) * mu * s * s
    for g in spec.geoms:
        if g.name != "floor":
            g.fromto = np.array(g.fromto) * s  # NaN (unused) for the spheres
            g.pos, g.size = np.array(g.pos) * s, np.array(g.size) * s
    for site in spec.sites:
        site.pos, site.size = np.array(site.pos) * s, np.array(site.size) * s
    key = spec.key("upright")
    key.qpos = np.array(key.qpos) * np.array([1.0, s, *np.ones(7)])
    return spec.compile()


@pytest.mark.parametrize("body", BODIES[1:])
def test_scaling_in_place_is_what_mujoco_compiles(body):
    m, ref = body_model(body), _compiled_scaled_spec(body)
    for field in FIELDS:
        assert np.allclose(getattr(m, field), getattr(ref, field), rtol=1e-12, atol=1e-14), field
    assert m.stat.meaninertia == pytest.approx(ref.stat.meaninertia, rel=1e-12)
    assert m.stat.meanmass == pytest.approx(ref.stat.meanmass, rel=1e-12)


def test_copies_of_one_world_may_have_different_bodies(rng):
    single, world = load_model(), load_world(3)
    bodies = [None, BODIES[1], BODIES[2]]
    scale_world_copies(single, world, bodies)
    models = [load_model(), body_model(BODIES[1]), body_model(BODIES[2])]
    for i, m in enumerate(models):
        e = world_copy_elements(single, world, i)
        assert np.array_equal(world.body_mass[e.body], m.body_mass[1:])
        assert np.allclose(world.geom_size[e.geom], m.geom_size[1:], rtol=1e-15)
    data, alone = mujoco.MjData(world), [mujoco.MjData(m) for m in models]
    views = world_views(single, world, data)
    for i, (m, d) in enumerate(zip(models, alone, strict=True)):
        mujoco.mj_resetDataKeyframe(m, d, m.key("upright").id)
        views.qpos[i] = d.qpos
    for _ in range(200):  # muscles pulling at random: each copy moves as its own body alone
        u = rng.uniform(0.0, 300.0, (3, single.nu))
        views.ctrl[:] = u
        mujoco.mj_step(world, data)
        for i, (m, d) in enumerate(zip(models, alone, strict=True)):
            d.ctrl[:] = u[i]
            mujoco.mj_step(m, d)
    for i, d in enumerate(alone):
        assert np.allclose(views.qpos[i], d.qpos, atol=1e-9)


@pytest.mark.parametrize("body", BODIES)
def test_muscle_lengths_scale_so_fibres_stand_as_the_paper_models(body):
    paper, m = load_model(), body_model(body)
    p0, p = MuscleParameters.from_tables(), body_muscles(body)
    l0, l = _upright(paper).ten_length.copy(), _upright(m).ten_length.copy()
    assert np.allclose(l, l0 * body.length_scale, rtol=1e-12)
    s0, s = muscle_state(p0, l0, np.zeros(18)), muscle_state(p, l, np.zeros(18))
    assert np.allclose(s.fiber_length, s0.fiber_length, rtol=1e-12)


def test_environment_takes_the_body_and_keeps_the_paper_model_without_one():
    paper = BatchedBalanceEnv(2, EnvConfig(), seed=0)
    assert paper.healthy.max_force.tolist() == MuscleParameters.from_tables().max_force.tolist()
    body = BODIES[1]
    env = BatchedBalanceEnv(2, EnvConfig(body=body), seed=0)
    for e in (paper, env):
        e.reset(initial_ankle=np.zeros((2, 2)))
    com_z = [e.sensors[:, e.index.sensor_com_pos.start + 2] for e in (paper, env)]
    assert np.allclose(com_z[1], com_z[0] * body.length_scale, rtol=1e-9)
    assert env.omega == pytest.approx(paper.omega / np.sqrt(body.length_scale), rel=1e-12)
    assert env.views.qpos[1, 1] == pytest.approx(0.965 * body.length_scale)  # the pelvis's upright height

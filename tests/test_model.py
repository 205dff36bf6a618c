"""The humanoid model: masses, names, the committed XML, the home stance, MJX agreement."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from mjx_landing.plant import model as model_lib

G = 9.81


@pytest.fixture(scope="module")
def m() -> mujoco.MjModel:
    return model_lib.load_model()


@pytest.fixture(scope="module")
def home(m) -> mujoco.MjData:
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(model_lib.HOME_KEY).id)
    mujoco.mj_forward(m, d)
    return d


def _corner_geoms(m) -> list[int]:
    return [m.geom(f"{s}_{c}").id for s in model_lib.SIDES for c in model_lib.CONTACT_CORNERS]


def _subtree_mass(m, body: str) -> float:
    return float(m.body_subtreemass[m.body(body).id])


def test_masses(m):
    assert abs(m.body_mass.sum() - 67.2) < 1e-6
    for side in model_lib.SIDES:
        assert abs(_subtree_mass(m, f"{side}_hip_yaw_link") - 14.5) < 1e-6
        assert abs(_subtree_mass(m, f"{side}_shoulder_pitch_link") - 6.0) < 1e-6
    upper = sum(m.body(b).mass[0] for b in ("pelvis", "waist", "torso", "head"))
    assert abs(upper - 26.2) < 1e-6
    assert abs(model_lib.HumanoidParams().total_mass - 67.2) < 1e-9
    # every moving body has explicit, positive inertia
    assert np.all(m.body_mass[1:] > 0) and np.all(m.body_inertia[1:] > 0)


def test_dofs_names_and_options(m):
    assert (m.nq, m.nv, m.nu) == (29, 28, 22)
    assert m.joint("root").type == mujoco.mjtJoint.mjJNT_FREE
    assert m.body(m.jnt_bodyid[m.joint("root").id]).name == "pelvis"
    hinges = [
        m.joint(j).name for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    names = model_lib.joint_names()
    assert len(names) == 22 and hinges == names  # model order == qpos order
    assert np.all(np.diff([m.joint(n).qposadr[0] for n in names]) == 1)
    assert [m.actuator(a).name for a in range(m.nu)] == names
    for a, name in enumerate(names):
        assert m.actuator_trnid[a, 0] == m.joint(name).id
        assert m.actuator_gear[a, 0] == 1.0 and m.actuator_ctrllimited[a]
        lim = m.actuator_ctrlrange[a]
        assert lim[0] == -lim[1] > -1e9 and lim[1] > 0
    assert m.opt.timestep == 0.0005
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert m.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON


def test_committed_xml_matches_builder():
    committed = model_lib.DEFAULT_XML_PATH.read_text()
    assert committed == model_lib.to_xml(), (
        "models/humanoid.xml is out of date with mjx_landing/model.py: "
        "run `python -m mjx_landing.plant.model` and commit the result"
    )


def test_builder_and_xml_models_are_identical(m):
    # the builder rounds every computed number to the 6 digits the XML keeps
    b = model_lib.build_model()
    for f in (
        "body_mass",
        "body_inertia",
        "body_ipos",
        "body_pos",
        "key_qpos",
        "geom_pos",
        "geom_size",
        "site_pos",
        "jnt_range",
        "dof_armature",
        "actuator_ctrlrange",
    ):
        np.testing.assert_array_equal(getattr(m, f), getattr(b, f), err_msg=f)


def test_home_contacts_are_exactly_the_foot_spheres(m, home):
    """At `home` the 8 sole spheres penetrate the floor by (0, 1e-6] m; nothing else touches.

    The pelvis height is rounded down on the XML's 6-digit grid (1e-6 m at 0.8 m), so the
    penetration is positive and every sphere gives a contact (dist < 0) in `mj_forward`.
    """
    floor = m.geom("floor").id
    corners = _corner_geoms(m)
    pairs = {tuple(sorted((c.geom1, c.geom2))) for c in home.contact[: home.ncon]}
    assert home.ncon == 8
    assert pairs == {tuple(sorted((floor, g))) for g in corners}
    dist = home.contact.dist[: home.ncon]
    assert np.all(dist < 0) and np.all(dist >= -1e-6)
    bottoms = home.geom_xpos[corners, 2] - m.geom_size[corners, 0]
    np.testing.assert_allclose(bottoms, 0.0, atol=1e-6)


def test_collision_filter(m):
    """Robot geoms collide with the floor only: MuJoCo's (ct1 & ca2) | (ct2 & ca1) rule."""
    floor = m.geom("floor").id
    ct, ca = m.geom_contype, m.geom_conaffinity
    robot = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0 and (ct[g] or ca[g])]
    assert set(_corner_geoms(m)) <= set(robot) and len(robot) <= 8 + 10
    for g in robot:
        assert (ct[g] & ca[floor]) or (ct[floor] & ca[g])
        for h in robot:
            assert not ((ct[g] & ca[h]) or (ct[h] & ca[g]))


def test_home_pose_geometry(m, home):
    names = model_lib.joint_names()
    q = model_lib.home_joint_angles()
    assert list(q) == names
    for s in model_lib.SIDES:
        assert 0.6 <= q[f"{s}_knee"] <= 0.8
        hip = home.xpos[m.body(f"{s}_thigh").id]
        knee = home.xpos[m.body(f"{s}_shank").id]
        ankle = home.xpos[m.body(f"{s}_foot").id]
        # positive knee: knee ahead of hip and ankle; ankle straight under the hip
        assert knee[0] > hip[0] + 0.05 and abs(ankle[0] - hip[0]) < 1e-9
        # sole frame level and aligned with the world; sole site at the sphere bottoms' centre
        np.testing.assert_allclose(home.site(f"{s}_sole").xmat.reshape(3, 3), np.eye(3), atol=1e-12)
        corners = [m.geom(f"{s}_{c}").id for c in model_lib.CONTACT_CORNERS]
        centre = home.geom_xpos[corners].mean(axis=0) - [0, 0, m.geom_size[corners[0], 0]]
        np.testing.assert_allclose(home.site(f"{s}_sole").xpos, centre, atol=1e-12)
        ft = home.site(f"{s}_ft").xpos
        assert abs(ft[0] - ankle[0]) < 1e-12 and ankle[2] - 0.08 < ft[2] < ankle[2]
    pelvis_quat = home.xquat[m.body("pelvis").id]
    np.testing.assert_allclose(pelvis_quat, [1, 0, 0, 0], atol=1e-12)
    # qpos0 stands straight-legged on the floor too
    d0 = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d0)
    corners = _corner_geoms(m)
    np.testing.assert_allclose(d0.geom_xpos[corners, 2] - m.geom_size[corners, 0], 0, atol=1e-9)


def test_ft_sensors_carry_the_weight_above_the_ankles(m):
    """Holding `home` with joint PD for 0.25 s: each F/T site reads ~half the weight above it.

    MuJoCo's force sensor is the force the parent (shank) exerts on the foot, in the site
    frame: at rest it points down, -(M - 2 m_foot) g / 2 per foot (the foot's own weight is
    carried by the ground below the sensor). 5 % tolerance covers the residual sway.
    """
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    names = model_lib.joint_names()
    qa = np.array([m.joint(n).qposadr[0] for n in names])
    va = np.array([m.joint(n).dofadr[0] for n in names])
    q0 = d.qpos[qa].copy()
    for _ in range(500):
        d.ctrl[:] = 2000.0 * (q0 - d.qpos[qa]) - 50.0 * d.qvel[va]
        mujoco.mj_step(m, d)
    assert d.ncon == 8
    p = model_lib.HumanoidParams()
    expected = (p.total_mass - 2 * p.foot_mass) * G
    fz = np.array([d.sensor(f"{s}_ft_force").data[2] for s in model_lib.SIDES])
    assert np.all(fz < 0)
    assert abs(-fz.sum() - expected) < 0.05 * expected
    np.testing.assert_allclose(-fz, expected / 2, rtol=0.05)


def test_params_validation():
    with pytest.raises(ValueError, match="thigh_mass"):
        model_lib.HumanoidParams(thigh_mass=-1.0)
    with pytest.raises(ValueError, match="home angle of left_knee"):
        model_lib.HumanoidParams(home_knee=3.0)
    with pytest.raises(ValueError, match="lower < upper"):
        model_lib.JointParams(range=(1.0, -1.0), torque_limit=1.0, armature=0.0, damping=0.0)
    # parameters change the model: a longer shank raises the pelvis at home
    p = dataclasses.replace(model_lib.HumanoidParams(), shank_length=0.40)
    mb = model_lib.build_model(p)
    assert mb.key_qpos[0, 2] > model_lib.build_model().key_qpos[0, 2] + 0.04


@pytest.fixture(scope="module")
def m8() -> mujoco.MjModel:
    """The model with solver caps 8/8, at which both solvers converge on `_perturbed_home`."""
    return model_lib.build_model(model_lib.HumanoidParams(solver_iterations=8, ls_iterations=8))


def test_mjx_step_matches_mujoco(m8):
    """One and 20 `mjx.step`s (float32) from a perturbed `home` agree with `mj_step` (float64).

    With solver caps at which both converge (8/8). This state has no warm start, and
    MuJoCo C needs 5 Newton iterations on it; the default caps (4/4, tuned for the
    warm-started steps of a walk, where C needs 1 on 91-94 % of them) stop both solvers
    one iteration early, about 2e-3 from the converged qvel after one step, and the two
    line searches, cut off, then differ by 5e-5. `test_default_caps_stop_early_here`
    checks that, and benchmarks/solver_caps_check.py what the caps cost on walk states.

    Tolerances: float32 has eps 1.2e-7, so qpos ~ 1 carries ~1e-7 rounding per step; qvel
    changes by h * qacc with |qacc| up to a few 100 rad/s^2, and qacc comes from a
    float32 factorisation of M (condition ~1e4 from 0.02 kg m^2 arm dofs to the 67 kg
    base) and the constraint solve, giving ~1e-6 relative error, i.e. ~1e-5 in qvel after
    one step. Observed: 4e-8 / 3e-7 after one step, 1.3e-7 / 4e-6 after 20. Limits are
    ~20x above that: qpos 1e-6, qvel 2e-5 after one step; qpos 5e-6, qvel 1e-4 after 20.
    """
    import jax
    from mujoco import mjx

    m = m8
    d = _perturbed_home(m)
    mx = mjx.put_model(m)
    dx = mjx.put_data(m, d)
    # Low XLA optimisation: compiles in ~1/3 of the time (the test is compile-bound).
    step = (
        jax.jit(mjx.step)
        .lower(mx, dx)
        .compile(
            compiler_options={
                "xla_backend_optimization_level": 0,
                "xla_llvm_disable_expensive_passes": True,
            }
        )
    )
    dx = step(mx, dx)
    mujoco.mj_step(m, d)
    np.testing.assert_allclose(np.asarray(dx.qpos), d.qpos, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(dx.qvel), d.qvel, rtol=0, atol=2e-5)
    for _ in range(19):
        dx = step(mx, dx)
        mujoco.mj_step(m, d)
    np.testing.assert_allclose(np.asarray(dx.qpos), d.qpos, rtol=0, atol=5e-6)
    np.testing.assert_allclose(np.asarray(dx.qvel), d.qvel, rtol=0, atol=1e-4)
    # F/T sensors agree too (N, N m)
    np.testing.assert_allclose(np.asarray(dx.sensordata), d.sensordata, rtol=1e-3, atol=1e-2)


def _perturbed_home(m) -> mujoco.MjData:
    """`home` with random joint speeds and torques (seed 0), no solver warm start."""
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    rng = np.random.default_rng(0)
    d.qvel[:] = 0.1 * rng.standard_normal(m.nv)
    d.ctrl[:] = 0.1 * m.actuator_ctrlrange[:, 1] * rng.uniform(-1, 1, m.nu)
    return d


def test_default_caps_stop_early_here(m, m8):
    """The reason `test_mjx_step_matches_mujoco` sets its own caps: on its cold state
    MuJoCo C's Newton solver runs into the default cap of 4, where with caps 8/8 it stops
    by itself after 5, and its step then lies measurably off the converged one."""
    assert (m.opt.iterations, m.opt.ls_iterations) == (4, 4)
    d = _perturbed_home(m)
    mujoco.mj_step(m, d)
    d8 = _perturbed_home(m8)
    mujoco.mj_step(m8, d8)
    assert d.solver_niter[0] == 4 and d8.solver_niter[0] == 5
    assert np.abs(d.qvel - d8.qvel).max() > 1e-3


def test_body_ground_gap_is_mujocos_own_contact_distance():
    """Body geoms make no contacts by default; the fall check that replaces them,
    `robot.body_ground_gap`, equals MuJoCo's plane-box/capsule/sphere distance of the same
    geoms when they do make contacts, over random poses, touching or not."""
    from mjx_landing.plant.robot import RobotIndex, body_ground_gap

    m_off = model_lib.build_model()
    body_off = [g for g in range(m_off.ngeom) if m_off.geom_group[g] == model_lib.GROUP_COLLISION]
    assert len(body_off) == 7 and np.all(m_off.geom_contype[body_off] == 0)
    m = model_lib.build_model(model_lib.HumanoidParams(body_contacts=True))
    idx = RobotIndex.from_model(m)
    np.testing.assert_array_equal(idx.body_geoms, RobotIndex.from_model(m_off).body_geoms)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    touching = 0
    for _ in range(60):
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.qpos[2] = rng.uniform(0.05, 0.9)  # pelvis height: from lying to standing
        quat = rng.normal(size=4)
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        d.qpos[7:] += rng.uniform(-0.5, 0.5, size=m.nq - 7)
        mujoco.mj_forward(m, d)
        gap = body_ground_gap(idx, d.geom_xpos, d.geom_xmat)
        con = d.contact[: d.ncon]
        body = np.isin(con.geom1, idx.body_geoms) | np.isin(con.geom2, idx.body_geoms)
        if body.any():
            touching += 1
            np.testing.assert_allclose(gap, con.dist[body].min(), atol=1e-9)
        else:
            assert gap >= 0.0
    assert 10 <= touching <= 50  # both cases were exercised

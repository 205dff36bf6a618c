"""Impact map of section III (`mjx_landing.paper.impact`): eq. (9) in MuJoCo C and MJX, Fig. 3.

Compiled MJX functions are shared: every float32 MJX call below uses B = 4
configurations and K = 3 contact points (one XLA compilation), the float64 test one more.
"""

import math

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_landing.paper import impact
from mjx_landing.plant import model as model_lib

# cond(M) of this model is ~2.8e3 at the touchdown configurations (min eigenvalue
# 0.024 kg m^2 from the armature of the light distal joints, max 68 kg). The first-order
# bound of the relative error of n^T Phi M^-1 Phi^T n computed in float32 is then
# cond(M) * u32 = 2.8e3 * 6e-8 = 1.7e-4 (kinematics adds only O(10 u32)); observed ~1e-6.
F32_RTOL = 2e-4
# float64: the same bound with u64 = 1.1e-16 is 3e-13; allow for summation-order noise.
F64_RTOL = 1e-10
IK_ATOL = 1e-9  # m and rad; the IK stops at impact.IK_TOL = 1e-11

CASES = [(0.0, 0.0), (0.1, 5.0), (0.3, 12.0), (0.4, 18.0)]  # (stride m, heel angle deg)
N = impact.NORMAL


@pytest.fixture(scope="module")
def m():
    return model_lib.load_model()


@pytest.fixture(scope="module")
def specs(m):
    heel, sole = impact.contact_spec(m, "heel"), impact.contact_spec(m, "sole")
    ankle = impact.ContactSpec(heel.body, np.zeros(3), 0.0, "ankle")
    return (heel, sole, ankle)


@pytest.fixture(scope="module")
def cases(m):
    tds = [impact.touchdown(m, s, math.radians(a)) for s, a in CASES]
    dirs = np.array([impact.approach_direction(m, td) for td in tds])
    return tds, dirs


def _c_point(m, qpos, spec):
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    return d.xpos[spec.body] + d.xmat[spec.body].reshape(3, 3) @ spec.local + spec.offset * N


def _c_gamma(m, qpos, v, spec, e=0.0):
    return impact.impulse_gamma_mujoco(m, qpos, v, _c_point(m, qpos, spec), spec.body, N, e)


@pytest.fixture(scope="module")
def mjx_f32(m, cases, specs):
    """(B=4, K=3) float32 MJX result for CASES x (heel, sole, ankle)."""
    tds, dirs = cases
    Q = np.array([td.qpos for td in tds])
    return impact.impulse_gamma_mjx(mjx.put_model(m), Q, dirs, specs)


# ------------------------------------------------------------------ MuJoCo C reference


def test_reference_solve_m_equals_dense_inverse(m, cases, specs):
    tds, _ = cases
    for td in tds:
        d = mujoco.MjData(m)
        d.qpos[:] = td.qpos
        mujoco.mj_fwdPosition(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        for spec in specs:
            p = _c_point(m, td.qpos, spec)
            meff, mx_inv = impact.effective_mass_mujoco(m, td.qpos, p, spec.body)
            phi = np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, phi, None, p, spec.body)
            dense = phi @ np.linalg.inv(M) @ phi.T
            np.testing.assert_allclose(mx_inv, dense, rtol=1e-10, atol=1e-13)
            assert meff == pytest.approx(1.0 / dense[2, 2], rel=1e-10)


def test_gamma_positive_restitution_and_normalization(m, cases, specs):
    tds, dirs = cases
    for td, v in zip(tds, dirs, strict=True):
        for spec in specs:
            g0 = _c_gamma(m, td.qpos, v, spec)
            assert g0 > 0
            assert _c_gamma(m, td.qpos, v, spec, e=0.5) == pytest.approx(1.5 * g0, rel=1e-14)
            assert _c_gamma(m, td.qpos, 7.0 * v, spec) == pytest.approx(g0, rel=1e-14)
            # vertical approach: gamma = effective mass = gamma / cos
            gv = _c_gamma(m, td.qpos, -N, spec)
            p = _c_point(m, td.qpos, spec)
            assert gv == pytest.approx(impact.effective_mass_mujoco(m, td.qpos, p, spec.body)[0])
            assert g0 == pytest.approx(gv * float(-v @ N), rel=1e-12)
    with pytest.raises(ValueError, match="nonzero"):
        _c_gamma(m, tds[0].qpos, np.zeros(3), specs[0])
    with pytest.raises(ValueError, match="restitution"):
        _c_gamma(m, tds[0].qpos, -N, specs[0], e=-0.1)


def test_welded_stance_barely_changes_the_effective_mass(m, cases, specs):
    tds, _ = cases
    stance = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "left_sole")
    for td in tds:
        p = _c_point(m, td.qpos, specs[0])
        free, _ = impact.effective_mass_mujoco(m, td.qpos, p, specs[0].body)
        welded, _ = impact.effective_mass_mujoco(m, td.qpos, p, specs[0].body, stance_site=stance)
        assert free <= welded <= free * 1.002  # a constraint can only add mass


# ------------------------------------------------------------------ MJX vs C


def test_mjx_float32_matches_mujoco(m, cases, specs, mjx_f32):
    tds, dirs = cases
    assert mjx_f32.gamma.shape == (4, 3) and mjx_f32.gamma.dtype == np.float32
    for i, (td, v) in enumerate(zip(tds, dirs, strict=True)):
        for k, spec in enumerate(specs):
            ref = _c_gamma(m, td.qpos, v, spec)
            assert float(mjx_f32.gamma[i, k]) == pytest.approx(ref, rel=F32_RTOL)
            np.testing.assert_allclose(mjx_f32.point[i, k], _c_point(m, td.qpos, spec), atol=1e-6)


def test_mjx_restitution_scaling(m, cases, specs, mjx_f32):
    tds, dirs = cases
    Q = np.array([td.qpos for td in tds])
    out = impact.impulse_gamma_mjx(mjx.put_model(m), Q, dirs, specs, e=0.5)  # same compile
    np.testing.assert_allclose(out.gamma, 1.5 * np.asarray(mjx_f32.gamma), rtol=1e-6)
    np.testing.assert_allclose(out.effective_mass, mjx_f32.effective_mass, rtol=1e-6)


def test_mjx_float64_matches_mujoco(m, cases, specs):
    tds, dirs = cases
    with jax.enable_x64(True):
        mx = mjx.put_model(m)
        # one configuration per call (B = 1 compiles faster than B = 4 on a CPU)
        gamma = np.concatenate(
            [impact.impulse_gamma_mjx(mx, td.qpos[None], v[None], specs).gamma for td, v in
             zip(tds, dirs, strict=True)]
        )  # fmt: skip
    assert gamma.dtype == np.float64 and gamma.shape == (4, 3)
    for i, (td, v) in enumerate(zip(tds, dirs, strict=True)):
        for k, spec in enumerate(specs):
            assert gamma[i, k] == pytest.approx(_c_gamma(m, td.qpos, v, spec), rel=F64_RTOL)


def test_mjx_rejects_points_on_two_bodies(m, specs):
    other = impact.contact_spec(m, "heel", swing="left")
    with pytest.raises(ValueError, match="same body"):
        impact.impulse_gamma_mjx(None, np.zeros((1, m.nq)), -N[None], [specs[0], other])


# ------------------------------------------------------------------ touchdown IK


def test_touchdown_configuration(m, cases, specs):
    tds, _ = cases
    sid = {
        s: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{s}_sole") for s in ("left", "right")
    }
    root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    home = m.key_qpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")]
    legs = [f"{s}_{j}" for s in ("left", "right") for j in model_lib.LEG_JOINTS]
    others = [j for j in model_lib.joint_names() if j not in legs]
    adr = lambda n: m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]  # noqa: E731
    for (stride, deg), td in zip(CASES, tds, strict=True):
        d = mujoco.MjData(m)
        d.qpos[:] = td.qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        heel = _c_point(m, td.qpos, specs[0])
        # heel contact: the flat footstep's heel line at x = stride - 0.11, on the floor
        np.testing.assert_allclose(heel, [stride - 0.11, -0.09, 0.0], atol=IK_ATOL)
        np.testing.assert_allclose(heel, td.heel_target, atol=IK_ATOL)
        Rs = d.site_xmat[sid["right"]].reshape(3, 3)
        pitch = math.atan2(Rs[0, 2], Rs[0, 0])
        assert pitch == pytest.approx(-math.radians(deg), abs=IK_ATOL)
        np.testing.assert_allclose(Rs, impact._ry(-math.radians(deg)), atol=IK_ATOL)
        # stance foot flat at its place
        np.testing.assert_allclose(d.site_xpos[sid["left"]], [0.0, 0.09, 0.0], atol=IK_ATOL)
        np.testing.assert_allclose(d.site_xmat[sid["left"]].reshape(3, 3), np.eye(3), atol=IK_ATOL)
        # CoM where the walking pattern has it; pelvis upright; trunk and arms at home
        np.testing.assert_allclose(d.subtree_com[root], td.com_target, atol=IK_ATOL)
        assert td.com_target[2] == pytest.approx(0.75)
        assert 0.2 * stride <= td.com_target[0] <= 0.5 * stride + 1e-12
        np.testing.assert_array_equal(td.qpos[3:7], [1.0, 0.0, 0.0, 0.0])
        np.testing.assert_array_equal(
            td.qpos[[adr(j) for j in others]], home[[adr(j) for j in others]]
        )
        # sphere bottoms: heel spheres touch, toe spheres above the floor unless flat
        for c in model_lib.CONTACT_CORNERS:
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"right_{c}")
            z = d.geom_xpos[g, 2] - m.geom_size[g, 0]
            if c.startswith("heel") or deg == 0:
                assert z == pytest.approx(0.0, abs=IK_ATOL)
            else:
                assert z > 0.2 * math.sin(math.radians(deg))
        assert td.ik_error < IK_ATOL


def test_touchdown_is_cached_and_validated(m):
    a = impact.touchdown(m, 0.1, math.radians(5.0))
    assert impact.touchdown(m, 0.1, math.radians(5.0)) is a
    q = impact.touchdown_configuration(m, 0.1, math.radians(5.0))
    q[0] += 1.0
    assert impact.touchdown(m, 0.1, math.radians(5.0)).qpos[0] != q[0]  # a copy
    with pytest.raises(ValueError, match="read-only"):
        a.qpos[0] = 0.0
    with pytest.raises(ValueError, match="stride"):
        impact.touchdown(m, -0.1, 0.0)
    with pytest.raises(ValueError, match="heel_angle"):
        impact.touchdown(m, 0.1, -0.1)
    with pytest.raises(ValueError, match="swing"):
        impact.touchdown(m, 0.1, 0.0, swing="middle")
    with pytest.raises(ValueError, match="contact"):
        impact.contact_spec(m, "toe")
    with pytest.raises(RuntimeError, match="IK|limit|knee"):
        impact.touchdown(m, 1.0, 0.0)  # out of reach


def test_left_swing_mirrors_right(m, specs):
    for stride, deg in [(0.2, 10.0), (0.4, 0.0)]:
        r = impact.touchdown(m, stride, math.radians(deg))
        lt = impact.touchdown(m, stride, math.radians(deg), swing="left")
        lspec = impact.contact_spec(m, "heel", swing="left")
        np.testing.assert_allclose(
            _c_point(m, lt.qpos, lspec), _c_point(m, r.qpos, specs[0]) * [1, -1, 1], atol=1e-9
        )
        vr = impact.approach_direction(m, r)
        vl = impact.approach_direction(m, lt, swing="left")
        np.testing.assert_allclose(vl, vr * [1, -1, 1], atol=1e-12)
        assert _c_gamma(m, lt.qpos, vl, lspec) == pytest.approx(
            _c_gamma(m, r.qpos, vr, specs[0]), rel=1e-9
        )


# ------------------------------------------------------------------ approach direction


def test_approach_direction_is_the_swing_reference_limit(m, cases):
    tds, dirs = cases
    h = impact.gait.GaitConfig().swing_height
    for (stride, _), v in zip(CASES, dirs, strict=True):
        assert np.linalg.norm(v) == pytest.approx(1.0)
        # s -> 1: heel x ~ 30 (1-s)^2 dx, z ~ -192 (1-s)^2 h (quintic and bump), dx = 2 L
        lim = np.array([30.0 * 2.0 * stride, 0.0, -192.0 * h])
        np.testing.assert_allclose(v, lim / np.linalg.norm(lim), atol=2e-3)
    np.testing.assert_allclose(dirs[0], -N, atol=1e-12)  # stepping in place: vertical
    # the pitch is settled before touchdown: same direction for every angle and point
    for deg in (0.0, 18.0):
        td = impact.touchdown(m, 0.4, math.radians(deg))
        for contact in ("heel", "sole"):
            np.testing.assert_allclose(
                impact.approach_direction(m, td, contact), dirs[3], atol=1e-9
            )


# ------------------------------------------------------------------ the map


def test_trend_with_heel_angle_for_this_model(m, specs):
    """Pins the finding of the module docstring (NOT the paper's Fig. 3 claim).

    At the heel contact point gamma grows with the heel-strike angle (the heel's lever
    behind the ankle shrinks); at the sole centre and at the ankle it falls.
    """
    for stride in (0.0, 0.2, 0.4):
        tds = [impact.touchdown(m, stride, math.radians(a)) for a in (0.0, 9.0, 18.0)]
        meff = np.array(
            [
                [
                    impact.effective_mass_mujoco(m, td.qpos, _c_point(m, td.qpos, s), s.body)[0]
                    for s in specs
                ]
                for td in tds
            ]
        )
        assert np.all(np.diff(meff[:, 0]) > 0), meff  # heel: increasing
        assert np.all(np.diff(meff[:, 1]) < 0), meff  # sole centre: decreasing
        assert np.all(np.diff(meff[:, 2]) < 0), meff  # ankle: decreasing


def test_impact_map_and_write_fig3(m, tmp_path, mjx_f32):
    png, csv = impact.write_fig3(tmp_path, strides=(0.0, 0.4), angles_deg=(0.0, 18.0), m=m)
    assert png.name == "fig3_impact_map.png" and png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import pandas as pd

    df = pd.read_csv(csv)
    assert list(df.columns[:5]) == [
        "stride_m",
        "heel_angle_deg",
        "gamma",
        "gamma_vertical",
        "effective_mass_kg",
    ]
    assert {"contact_x", "contact_y", "contact_z", "gamma_sole", "approach_cos"} <= set(df.columns)
    assert len(df) == 4 and (df["gamma"] > 0).all() and (df["contact"] == "heel").all()
    ref = impact.impact_map((0.0, 0.4), (0.0, 18.0), m=m, backend="mujoco")
    for col in ("gamma", "gamma_vertical", "effective_mass_kg", "gamma_sole"):
        np.testing.assert_allclose(df[col], ref[col], rtol=F32_RTOL)
    np.testing.assert_allclose(df["gamma"], df["approach_cos"] * df["effective_mass_kg"])
    np.testing.assert_allclose(df["contact_z"], 0.0, atol=IK_ATOL)
    e = impact.impact_map((0.0,), (0.0,), 0.3, m=m, backend="mujoco")
    assert e["gamma"][0] == pytest.approx(1.3 * ref["gamma"][0], rel=1e-12)
    with pytest.raises(ValueError, match="backend"):
        impact.impact_map((0.0,), (0.0,), m=m, backend="gpu")

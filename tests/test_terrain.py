"""Terrain presets, sampling, scene building and per-rollout tile poses in MJX."""

import copy
import math
import re

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_landing.control import gait
from mjx_landing.errors import InvalidConfig
from mjx_landing.plant import model, terrain

# Sole centres of the default plan's initial feet (the brief's 0.03 m ankle-to-sole-centre
# offset is irrelevant here: only the footstep layout matters).
LEFT0, RIGHT0 = (0.03, 0.09, 0.0), (0.03, -0.09, 0.0)

# MJX runs in float32: positions of O(1) m carry ~1e-7 m of rounding, the box and
# sphere formulas a few more ulps; MuJoCo C is float64. 1e-5 m is 100x that margin and
# 1000x smaller than the 2 cm raise being checked.
CONTACT_DIST_TOL = 1e-5
# MJCF keeps 6 significant digits of a pose (spec.to_xml).
XML_TOL = 1e-5


@pytest.fixture(scope="module")
def plan():
    return gait.plan(gait.GaitConfig(n_steps=10), LEFT0, RIGHT0)


@pytest.fixture(scope="module")
def exp2():
    return terrain.load_preset("exp2")


@pytest.fixture(scope="module")
def exp2_layout(exp2, plan):
    return terrain.tile_layout(exp2, plan.footstep_pos, plan.footstep_foot)


# ----------------------------------------------------------------------------- presets


def test_packaged_presets_match_the_paper():
    assert set(terrain.PRESETS) >= {"flat", "exp1", "exp2", "obstacle"}
    e1, e2 = terrain.load_preset("exp1"), terrain.load_preset("exp2")
    # section V-B: Experiment 1 0-1.2 cm, 0-2 deg; Experiment 2 0-3 cm, 0-5 deg
    assert (e1.kind, e1.height_range, e1.tilt_range_deg) == ("tiles", (0.0, 0.012), (0.0, 2.0))
    assert (e2.kind, e2.height_range, e2.tilt_range_deg) == ("tiles", (0.0, 0.03), (0.0, 5.0))
    for p in (e1, e2):  # uneven section in the middle: flat landings before and after
        assert p.landings == (3, 4, 5, 6, 7, 8)
    ob = terrain.load_preset("obstacle")  # Fig. 5: one flat 1 cm obstacle
    assert (ob.kind, ob.height, ob.n_tiles) == ("obstacle", 0.01, 1)
    assert terrain.load_preset("flat").n_tiles == 0


def test_load_preset_by_path(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('kind = "tiles"\nheight_range = [0.0, 0.02]\n')
    p = terrain.load_preset(f)
    assert (p.name, p.height_range, p.tilt_range_deg) == ("mine", (0.0, 0.02), (0.0, 0.0))


def _one_sentence(msg: str) -> None:
    assert msg.endswith("."), msg
    assert len(re.findall(r"[.;] [A-Z]", msg)) == 0, f"more than one sentence: {msg}"


@pytest.mark.parametrize(
    "text, match",
    [
        ('kind = "tiles"\nheight_range = [0.0, 0.02\n', "not valid TOML"),
        ('kind = "tiles"\nheigth_range = [0.0, 0.02]\n', "unknown key.*heigth_range.*allowed"),
        ('kind = "tiles"\nheight_range = [-0.01, 0.02]\n', "height_range"),
        ('kind = "tiles"\ntilt_range_deg = [3.0, 2.0]\n', "tilt_range_deg.*min <= max"),
        ('kind = "tiles"\ntile_length = 0.0\n', "tile_length.*positive"),
        ('kind = "tiles"\nfirst_footstep = 0\n', "first_footstep"),
        ('kind = "ramp"\n', "kind.*unknown"),
        ('kind = "obstacle"\ntilt_range_deg = [0.0, 1.0]\n', "unknown key.*tilt_range_deg"),
        ('kind = "tiles"\nheight_range = [0.0, 0.2]\n', "tile_thickness.*too thin"),
    ],
)
def test_bad_preset_files_name_file_and_field(tmp_path, text, match):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(InvalidConfig, match=match) as e:
        terrain.load_preset(f)
    msg = str(e.value)
    assert str(f) in msg
    _one_sentence(msg)


def test_missing_preset():
    with pytest.raises(InvalidConfig, match="not found.*packaged presets: .*exp1") as e:
        terrain.load_preset("no_such_terrain")
    _one_sentence(str(e.value))
    assert isinstance(e.value, ValueError)


def test_direct_construction_is_validated():
    with pytest.raises(InvalidConfig, match="height_range"):
        terrain.TerrainPreset(name="x", height_range=(0.02, 0.01))


# ----------------------------------------------------------------------- layout, sampling


def test_layout_under_the_middle_landings(exp2, exp2_layout, plan):
    lay = exp2_layout
    assert lay.center.shape == (6, 2) and lay.half_size.shape == (6, 3)
    np.testing.assert_array_equal(lay.footstep, np.arange(4, 10))  # landings 3..8
    np.testing.assert_allclose(lay.center, plan.footstep_pos[4:10, :2])
    np.testing.assert_array_equal(lay.foot, plan.footstep_foot[4:10])
    np.testing.assert_allclose(lay.half_size, np.tile([0.15, 0.09, 0.05], (6, 1)))
    with pytest.raises(InvalidConfig, match="only 3 landings"):
        terrain.tile_layout(exp2, plan.footstep_pos[:5], plan.footstep_foot[:5])


def test_same_trial_same_terrain_whatever_the_batch(exp2, exp2_layout):
    a = terrain.sample_batch(exp2, exp2_layout, 7, np.arange(10))
    b = terrain.sample_batch(exp2, exp2_layout, 7, np.array([9, 3, 5]))
    one = terrain.sample_terrain(exp2, exp2_layout, 7, 5)
    for fa, fb, f1 in zip(a, b, one, strict=True):
        np.testing.assert_array_equal(fa[[9, 3, 5]], fb)
        np.testing.assert_array_equal(fa[5], f1)
    # different trials, seeds or presets differ
    assert not np.allclose(a.height[0], a.height[1])
    other = terrain.sample_terrain(exp2, exp2_layout, 8, 5)
    assert not np.allclose(other.height, one.height)
    renamed = terrain.TerrainPreset(**{**vars(exp2), "name": "exp2b"})
    assert not np.allclose(terrain.sample_terrain(renamed, exp2_layout, 7, 5).height, one.height)
    assert terrain.stable_hash("exp2") == 0x90B6C9B3  # crc32, fixed forever


@pytest.mark.parametrize("name", ["exp1", "exp2"])
def test_ranges(name, plan):
    p = terrain.load_preset(name)
    lay = terrain.tile_layout(p, plan.footstep_pos, plan.footstep_foot)
    s = terrain.sample_batch(p, lay, 0, np.arange(2000))
    (h0, h1), (t0, t1) = p.height_range, np.radians(p.tilt_range_deg)
    assert h0 <= s.height.min() and s.height.max() <= h1
    for t in (s.tilt_x, s.tilt_y):
        assert t0 <= np.abs(t).min() and np.abs(t).max() <= t1
        assert 0.45 < (t > 0).mean() < 0.55  # random sign
        assert np.abs(t).max() > 0.98 * t1  # the range is used, not a sub-range
    assert s.height.max() > 0.98 * h1
    np.testing.assert_array_equal(s.max_height, s.height.max(axis=1))
    np.testing.assert_array_equal(
        s.max_tilt, np.maximum(np.abs(s.tilt_x), np.abs(s.tilt_y)).max(axis=1)
    )


def test_flat_and_obstacle(plan):
    flat = terrain.load_preset("flat")
    lay = terrain.tile_layout(flat, plan.footstep_pos, plan.footstep_foot)
    s = terrain.sample_batch(flat, lay, 0, np.arange(3))
    assert s.height.shape == (3, 0) and np.all(s.max_height == 0)
    m, _, ids = terrain.build_terrain_model(flat, plan.footstep_pos, plan.footstep_foot)
    assert ids.size == 0 and m.npair == 0 and m.nnumeric == 0

    ob = terrain.load_preset("obstacle")
    lay = terrain.tile_layout(ob, plan.footstep_pos, plan.footstep_foot)
    np.testing.assert_array_equal(lay.footstep, [6])  # landing 5
    s = terrain.sample_batch(ob, lay, 3, np.arange(4))
    np.testing.assert_array_equal(s.height, 0.01)
    np.testing.assert_array_equal(s.tilt_x, 0.0)
    np.testing.assert_array_equal(s.tilt_y, 0.0)


def test_tile_pose_puts_the_top_centre_at_the_height(exp2, exp2_layout):
    s = terrain.sample_terrain(exp2, exp2_layout, 1, 2)
    pos, quat = terrain.tile_poses(exp2_layout.center, exp2_layout.half_size[:, 2], s)
    for i in range(pos.shape[0]):
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, quat[i])
        mat = mat.reshape(3, 3)
        expect = np.zeros(9)  # R_x(tilt_x) R_y(tilt_y)
        qx, qy, q = np.zeros(4), np.zeros(4), np.zeros(4)
        mujoco.mju_axisAngle2Quat(qx, [1.0, 0, 0], s.tilt_x[i])
        mujoco.mju_axisAngle2Quat(qy, [0, 1.0, 0], s.tilt_y[i])
        mujoco.mju_mulQuat(q, qx, qy)
        mujoco.mju_quat2Mat(expect, q)
        np.testing.assert_allclose(mat, expect.reshape(3, 3), atol=1e-12)
        top = pos[i] + mat @ [0.0, 0.0, exp2_layout.half_size[i, 2]]
        np.testing.assert_allclose(top, [*exp2_layout.center[i], s.height[i]], atol=1e-12)


# ------------------------------------------------------------------------------ scene


def test_pairs_are_per_lane_and_pruned(exp2, plan, exp2_layout):
    m, lay, ids = terrain.build_terrain_model(exp2, plan.footstep_pos, plan.footstep_foot)
    assert m.npair == 4 * lay.center.shape[0] == 24
    for i in range(m.npair):
        g1, g2 = m.pair_geom1[i], m.pair_geom2[i]  # the compiler may swap the two
        tile_geom, sphere = (g1, g2) if g1 in ids else (g2, g1)
        tile = int(np.flatnonzero(ids == tile_geom)[0])
        side = model.SIDES[int(lay.foot[tile])]
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, sphere)
        assert name.startswith(side + "_") and m.geom_type[sphere] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert m.pair_dim[i] == 3 and m.pair_friction[i, 0] == 1.0
    assert np.all(m.geom_contype[ids] == 0) and np.all(m.geom_conaffinity[ids] == 0)
    # MuJoCo C would ignore geom_quat of a tile compiled at the identity orientation
    assert np.all(m.geom_sameframe[ids] == mujoco.mjtSameFrame.mjSAMEFRAME_NONE)
    # one tile per sphere within bounding range: 8 nearest pairs suffice
    assert m.numeric("max_geom_pairs").data[0] == 8
    # MJX's contact slots: a floor and a tile for each of the 8 sole spheres
    flat = model.load_model()
    assert mjx.make_data(flat)._impl.contact.dist.shape[0] == 8
    assert mjx.make_data(m)._impl.contact.dist.shape[0] == 16
    assert m.numeric("max_contact_points").data[0] == 16
    # with body contacts the cap is the flat scene's 23 slots (15 of them body geoms')
    p = model.HumanoidParams(body_contacts=True)
    mb, _, _ = terrain.build_terrain_model(exp2, plan.footstep_pos, plan.footstep_foot, p)
    assert mjx.make_data(mb)._impl.contact.dist.shape[0] == 23
    assert mb.numeric("max_contact_points").data[0] == 23
    # abutting tiles: a sphere may reach two tiles of its lane
    long = terrain.TerrainPreset(name="long", height_range=(0, 0.01), tile_length=0.6)
    lay2 = terrain.tile_layout(long, plan.footstep_pos, plan.footstep_foot)
    assert terrain.max_tile_pairs(lay2, long, 0.01) == 24


def _under_feet_scene():
    """The real humanoid at `home`, three tiles per lane, the first under each foot."""
    m0 = model.load_model()
    d0 = mujoco.MjData(m0)
    d0.qpos[:] = m0.key(model.HOME_KEY).qpos
    mujoco.mj_kinematics(m0, d0)
    feet = []
    for side in model.SIDES:
        gid = [m0.geom(f"{side}_{c}").id for c in model.CONTACT_CORNERS]
        feet.append(d0.geom_xpos[gid].mean(axis=0) * [1, 1, 0])
    steps = [feet[0], feet[1]] + [f + [0.6 * k, 0, 0] for k in range(3) for f in feet]
    pos, foot = np.array(steps), np.array([0, 1] * 4)
    preset = terrain.TerrainPreset(
        name="under_feet", height_range=(0.0, 0.03), tilt_range_deg=(0.0, 5.0),
        first_footstep=1, n_footsteps=6,
    )  # fmt: skip
    return preset, *terrain.build_terrain_model(preset, pos, foot)


def _samples(height, tilt_x, tilt_y):
    h, tx, ty = (np.asarray(x, float) for x in (height, tilt_x, tilt_y))
    return terrain.TerrainSample(
        h, tx, ty, h.max(axis=-1), np.maximum(abs(tx), abs(ty)).max(axis=-1)
    )


def test_batched_tiles_collide_like_mujoco_c():
    """Tiles moved per rollout through geom_pos/geom_quat collide in MJX as in MuJoCo C."""
    preset, m, layout, ids = _under_feet_scene()
    assert m.npair == 24 and m.numeric("max_geom_pairs").data[0] == 8  # pruning active
    d = mujoco.MjData(m)
    d.qpos[:] = m.key(model.HOME_KEY).qpos
    deg = math.radians
    batch = _samples(  # tiles 0 (left foot), 1 (right foot), then the far ones
        height=[[0.02, 0.0, 0.03, 0.01, 0.0, 0.02], [0.006, 0.012, 0.0, 0.0, 0.03, 0.03]],
        tilt_x=[[0.0] * 6, [deg(2), deg(-1), 0.0, deg(5), 0.0, 0.0]],
        tilt_y=[[0.0] * 6, [deg(-3), deg(4), deg(5), 0.0, 0.0, 0.0]],
    )
    other = _samples(batch.height[::-1], batch.tilt_x[::-1], batch.tilt_y[::-1])

    traces = []

    def collide(mx, dx):
        traces.append(1)  # runs once per trace (compile), not per call
        return mjx.collision(mx, mjx.kinematics(mx, dx))

    mx = mjx.put_model(m)
    dx = mjx.put_data(m, d)
    mxb, in_axes = terrain.batch_model(mx, ids, batch)
    fn = jax.jit(jax.vmap(collide, in_axes=(in_axes, None)))
    out = fn(mxb, dx)
    fn(terrain.batch_model(mx, ids, other)[0], dx)  # another terrain: no recompile
    assert len(traces) == 1

    con = out._impl.contact
    pos, quat = terrain.tile_poses(layout.center, layout.half_size[:, 2], batch)
    floor_pen = -min(c.dist for c in _c_contacts(m, d))  # sphere bottoms at home, ~1e-6
    for b in range(2):
        mc = copy.copy(m)
        mc.geom_pos[ids], mc.geom_quat[ids] = pos[b], quat[b]
        # keys (sphere, tile): C and MJX may order a pair's geoms differently
        ref = {_key(c.geom1, c.geom2, ids): c.dist for c in _c_contacts(mc, d)}
        ref.pop(None, None)
        mjx_dist = {}
        for g1, g2, dist in zip(con.geom1[b], con.geom2[b], con.dist[b], strict=True):
            if (k := _key(int(g1), int(g2), ids)) is not None:
                mjx_dist[k] = float(dist)
        assert ref, "the raised tiles under the feet must touch the sole spheres"
        for k, v in ref.items():  # every C contact is in MJX's pruned set, same depth
            assert k in mjx_dist, f"pair {k} pruned away by max_geom_pairs"
            assert abs(mjx_dist[k] - v) < CONTACT_DIST_TOL, (k, mjx_dist[k], v)
        for k, v in mjx_dist.items():  # and MJX reports no contact that C does not have
            if k not in ref:
                assert v > -CONTACT_DIST_TOL
        if b == 0:  # left foot on a tile raised 2 cm: four contacts 2 cm deep
            left = [v for (_, tile), v in ref.items() if tile == ids[0]]
            assert len(left) == 4
            np.testing.assert_allclose(left, -0.02 - floor_pen, atol=CONTACT_DIST_TOL)
            # right tile flush with the floor: as deep as the floor contacts, ~1e-6
            right = [v for (_, tile), v in ref.items() if tile == ids[1]]
            np.testing.assert_allclose(right, -floor_pen, atol=CONTACT_DIST_TOL)


def _key(g1, g2, ids):
    """(sphere, tile) for a sphere-tile contact, None for any other."""
    if g2 in ids:
        return (g1, g2)
    if g1 in ids:
        return (g2, g1)
    return None


def _c_contacts(m, d):
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    return list(d.contact[: d.ncon])


# ---------------------------------------------------------------------------- exports


def test_export_scene_loads_with_posed_tiles(tmp_path, exp1, plan):
    path = terrain.export_scene(exp1, 4, 11, tmp_path / "s.xml", plan.footstep_pos,
                                plan.footstep_foot)  # fmt: skip
    m = mujoco.MjModel.from_xml_path(str(path))
    layout = terrain.tile_layout(exp1, plan.footstep_pos, plan.footstep_foot)
    s = terrain.sample_terrain(exp1, layout, 4, 11)
    pos, quat = terrain.tile_poses(layout.center, layout.half_size[:, 2], s)
    ids = terrain.tile_geom_ids(m, layout.center.shape[0])
    np.testing.assert_allclose(m.geom_pos[ids], pos, atol=XML_TOL)
    np.testing.assert_allclose(m.geom_quat[ids], quat, atol=XML_TOL)
    assert m.npair == 24 and len(set(map(tuple, m.geom_rgba[ids]))) > 1  # coloured by height
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)


@pytest.fixture(scope="module")
def exp1():
    return terrain.load_preset("exp1")


def test_heightmap_png(tmp_path, exp1, plan):
    layout = terrain.tile_layout(exp1, plan.footstep_pos, plan.footstep_foot)
    s = terrain.sample_terrain(exp1, layout, 0, 0)
    path = terrain.heightmap_png(
        exp1, s, layout, tmp_path / "h.png", plan.footstep_pos, plan.footstep_foot
    )
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_experiments_1_and_2_share_one_chunk_program():
    """Table II's two experiments differ only in what each rollout draws, so a chunk may
    mix them (``mix_experiments``); each job still draws from its own preset."""
    import types

    from mjx_landing import campaign
    from mjx_landing.errors import InvalidConfig
    from mjx_landing.sim import runner as experiment

    p1, p2, ob = (terrain.load_preset(n) for n in ("exp1", "exp2", "obstacle"))
    s1, s2, so = (experiment.terrain_structure(p, 10) for p in (p1, p2, ob))
    assert s1 == s2 != so
    t2 = campaign.load_sweep("table2", overrides={"terrains": 2})
    assert experiment.experiments_share_program(t2)
    other = campaign.SweepSpec.from_dict(
        {**t2.to_dict(), "experiments": [{"name": "exp2"}, {"name": "obstacle"}]}
    )
    assert not experiment.experiments_share_program(other)

    jobs = campaign.expand(t2)
    mixed = jobs.iloc[[0, len(jobs) - 1]]  # an exp1 job and an exp2 job
    assert list(mixed.experiment) == ["exp1", "exp2"]
    runner = experiment.ChunkRunner(2, verbose=False)
    compiled = types.SimpleNamespace(preset=p2, structure=s2)  # a program built from exp2
    assert runner.chunk_presets(mixed, compiled) == [p1, p2]
    bad = campaign.expand(other).iloc[[0, -1]]
    with pytest.raises(InvalidConfig, match="cannot share a chunk"):
        runner.chunk_presets(bad, compiled)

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
        ('kind = "flat"\nseverity = -0.5\n', "severity.*from 0 to 10"),
        ("", "no field .kind."),
        ('kind = "tiles"\ntilt_range_deg = [0.0, 5.0]\nseverity = 9.0\n', "severity.*45 deg"),
        ('kind = "tiles"\nheight_range = [0.0, 0.03]\nseverity = 4.0\n', "too thin.*severity 4"),
        ('kind = "tiles"\nlayout = "hex"\n', "layout.*unknown"),
        ('kind = "obstacle"\nlayout = "grid"\n', "unknown key.*layout"),
        ('kind = "tiles"\nlayout = "grid"\ngrid_margin = [0.1, -0.1]\n', "grid_margin"),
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


# ---------------------------------------------------------------------------- severity


@pytest.fixture(scope="module")
def exp2_grid():
    return terrain.load_preset("exp2_grid")


def _at(preset, severity):
    return terrain.load_with_overrides(preset.name, {"severity": severity})


def _old_draws(preset, n, seed, trial):
    """The footstep layout's draws as the stream gives them: heights, then tilt
    magnitudes, then signs (the order every committed result was drawn in)."""
    rng = np.random.default_rng([seed, trial, terrain.stable_hash(preset.name)])
    height = rng.uniform(*preset.height_range, size=n)
    mag = np.radians(rng.uniform(*preset.tilt_range_deg, size=(2, n)))
    sign = rng.choice(np.array([-1.0, 1.0]), size=(2, n))
    return height, mag * sign, rng


@pytest.mark.parametrize("name", ["exp2", "exp2_grid"])
def test_severity_scales_the_same_draws(name, plan):
    p1 = terrain.load_preset(name)
    assert p1.severity == 1.0
    lay = terrain.tile_layout(p1, plan.footstep_pos, plan.footstep_foot)
    n = lay.center.shape[0]
    trials = np.arange(5)
    s1, s0, s05 = (terrain.sample_batch(_at(p1, s), lay, 3, trials) for s in (1, 0, 0.5))
    for t in trials:  # severity 1: exactly the unscaled stream
        h, (tx, ty), rng = _old_draws(p1, n, 3, int(t))
        np.testing.assert_array_equal(s1.height[t], h)
        np.testing.assert_array_equal(s1.tilt_x[t], tx)
        np.testing.assert_array_equal(s1.tilt_y[t], ty)
        if p1.layout == "grid":  # the grid offset comes after, from the same stream
            np.testing.assert_array_equal(s1.offset[t], rng.uniform(0, 1, 2) * 0.1)
    for f in ("height", "tilt_x", "tilt_y", "max_height", "max_tilt"):
        a1, a0, a05 = (getattr(x, f) for x in (s1, s0, s05))
        np.testing.assert_array_equal(a0, 0.0)  # flat: tops at the floor, untilted
        np.testing.assert_array_equal(a05, 0.5 * a1)
        assert np.abs(a1).max() > 0
    for x in (s0, s05):  # the grid stays where it was
        np.testing.assert_array_equal(x.offset, s1.offset)
    pos, quat = terrain.tile_poses(lay.center, lay.half_size[:, 2], s0)
    np.testing.assert_allclose(pos[..., 2], np.broadcast_to(-lay.half_size[:, 2], (5, n)))
    np.testing.assert_array_equal(np.abs(quat), np.broadcast_to([1.0, 0, 0, 0], quat.shape))


def test_severity_of_the_obstacle_and_the_checks(plan, exp2_grid):
    ob = _at(terrain.load_preset("obstacle"), 0.5)
    lay = terrain.tile_layout(ob, plan.footstep_pos, plan.footstep_foot)
    np.testing.assert_array_equal(terrain.sample_terrain(ob, lay, 0, 0).height, [0.005])
    e2 = terrain.load_preset("exp2")
    assert (e2.max_tilt_deg, e2.max_top_height) == (5.0, 0.03)
    assert _at(e2, 1.5).max_tilt_deg == 7.5 and _at(e2, 1.5).max_rise() > e2.max_rise()
    for bad, match in ((-0.1, "severity.*from 0 to 10"), (math.nan, "severity.*finite"),
                       (math.inf, "severity"), (10.5, "severity"), (True, "severity"),
                       (9.0, "severity.*scales the largest tilt 5 deg to 45 deg")):  # fmt: skip
        with pytest.raises(InvalidConfig, match=match) as e:
            terrain.TerrainPreset(**{**vars(e2), "severity": bad})
        _one_sentence(str(e.value))
    # the thickness check holds at the preset's severity: 6 cm grid tiles up to ~1.5
    assert _at(exp2_grid, 1.5).severity == 1.5
    with pytest.raises(InvalidConfig, match="tile_thickness.*severity 1.6.*at least") as e:
        _at(exp2_grid, 1.6)
    _one_sentence(str(e.value))
    with pytest.raises(InvalidConfig, match="grid layout.*tile_layout") as e:
        exp2_grid.n_tiles
    _one_sentence(str(e.value))


def test_tile_bottoms_stay_under_the_floor(plan, exp2_grid):
    """The thinnest tile `min_thickness` allows keeps every bottom corner under z = 0, on
    random draws and on the worst one (highest tile, largest tilt about both axes)."""
    corners = np.array([[u, v, -1.0] for u in (-1, 1) for v in (-1, 1)])
    for p in (terrain.load_preset("exp2"), _at(exp2_grid, 1.5)):
        thin = terrain.TerrainPreset(**{**vars(p), "tile_thickness": p.min_thickness()})
        lay = terrain.tile_layout(thin, plan.footstep_pos, plan.footstep_foot)
        s = terrain.sample_batch(thin, lay, 0, np.arange(50))
        n, t = lay.center.shape[0], np.radians(p.max_tilt_deg)
        signs = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], float)  # all four tilt signs
        s = s._replace(
            height=np.concatenate([s.height, np.full((4, n), p.max_top_height)]),
            tilt_x=np.concatenate([s.tilt_x, np.repeat(signs[:, :1] * t, n, axis=1)]),
            tilt_y=np.concatenate([s.tilt_y, np.repeat(signs[:, 1:] * t, n, axis=1)]),
            offset=np.concatenate([s.offset, np.zeros((4, 2))]),
        )
        pos, quat = terrain.tile_poses(lay.center, lay.half_size[:, 2], s)
        mats = np.zeros(quat.shape[:-1] + (9,))
        for idx in np.ndindex(quat.shape[:-1]):
            mujoco.mju_quat2Mat(mats[idx], quat[idx])
        mats = mats.reshape(quat.shape[:-1] + (3, 3))
        z = pos[..., None, 2] + np.einsum("bnij,cj->bnci", mats, corners * lay.half_size[0])[..., 2]
        assert z.max() <= 1e-12 and z.max() > -1e-4  # under the floor, and just so


# -------------------------------------------------------------------------------- grid


def test_grid_covers_the_uneven_section(exp2_grid, plan):
    lay = terrain.tile_layout(exp2_grid, plan.footstep_pos, plan.footstep_foot)
    nx, ny = lay.grid_shape
    assert (nx, ny) == (19, 6) and lay.center.shape == (114, 2)
    np.testing.assert_array_equal(lay.foot, -1)
    np.testing.assert_array_equal(lay.footstep, -1)
    np.testing.assert_allclose(lay.half_size, np.tile([0.05, 0.05, 0.03], (114, 1)))
    grid = lay.center.reshape(nx, ny, 2)  # column by column along the path
    np.testing.assert_allclose(np.diff(grid[:, :, 0], axis=0), 0.1)
    np.testing.assert_allclose(np.diff(grid[:, :, 1], axis=1), 0.1)
    soles = plan.footstep_pos[4:10, :2]  # landings 3..8
    lo, hi = soles.min(axis=0) - [0.12, 0.16], soles.max(axis=0) + [0.12, 0.16]
    np.testing.assert_allclose([lo[1], hi[1]], [-0.25, 0.25])
    for u in (0.0, 0.1 - 1e-12):  # any offset in [0, cell): the field covers [lo, hi]
        first, last = lay.center.min(axis=0) - 0.05 + u, lay.center.max(axis=0) + 0.05 + u
        assert np.all(first <= lo + 1e-12) and np.all(last >= hi - 1e-12)
    # the spare cell's slack is shared by both ends
    first, last = lay.center.min(axis=0) - 0.05, lay.center.max(axis=0) + 0.05
    np.testing.assert_allclose(lo - (first + 0.1), last - hi, atol=1e-12)
    assert terrain.grid_cells(0.5, 0.1) == 6 and terrain.grid_cells(0.51, 0.1) == 7
    tiny = terrain.TerrainPreset(**{**vars(exp2_grid), "tile_length": 0.01, "tile_width": 0.01,
                                    "tile_thickness": 0.04})  # fmt: skip
    with pytest.raises(InvalidConfig, match="grid of .* tiles, more than 1024"):
        terrain.tile_layout(tiny, plan.footstep_pos, plan.footstep_foot)
    foot_layout = terrain.tile_layout(terrain.load_preset("exp2"), plan.footstep_pos,
                                      plan.footstep_foot)  # fmt: skip
    with pytest.raises(InvalidConfig, match="not those of preset 'exp2_grid'"):
        terrain.sample_terrain(exp2_grid, foot_layout, 0, 0)


def test_grid_draws_are_per_trial(exp2_grid, plan):
    lay = terrain.tile_layout(exp2_grid, plan.footstep_pos, plan.footstep_foot)
    a = terrain.sample_batch(exp2_grid, lay, 7, np.arange(8))
    b = terrain.sample_batch(exp2_grid, lay, 7, np.array([5, 1, 5, 7]))
    again = terrain.sample_batch(exp2_grid, lay, 7, np.arange(8))
    for fa, fb, fc in zip(a, b, again, strict=True):
        np.testing.assert_array_equal(fa[[5, 1, 5, 7]], fb)
        np.testing.assert_array_equal(fa, fc)
    assert a.offset.shape == (8, 2) and np.all((a.offset >= 0) & (a.offset < 0.1))
    assert len({tuple(o) for o in a.offset}) == 8  # every trial its own grid position
    assert not np.allclose(a.height[0], a.height[1])
    poses = [terrain.tile_poses(lay.center, lay.half_size[:, 2], x) for x in (a, again)]
    np.testing.assert_array_equal(poses[0][0], poses[1][0])
    np.testing.assert_array_equal(poses[0][1], poses[1][1])
    shift = poses[0][0][3, :, :2] - lay.center - a.offset[3]  # box centre vs top centre
    assert np.abs(shift).max() < 0.03 * math.sqrt(2) * math.sin(math.radians(5)) + 1e-12
    # the footstep layout draws what it always drew: no offset, stream unchanged
    e2 = terrain.load_preset("exp2")
    lay2 = terrain.tile_layout(e2, plan.footstep_pos, plan.footstep_foot)
    s = terrain.sample_terrain(e2, lay2, 7, 5)
    h, (tx, ty), _ = _old_draws(e2, 6, 7, 5)
    np.testing.assert_array_equal(s.height, h)
    np.testing.assert_array_equal(s.tilt_x, tx)
    np.testing.assert_array_equal(s.tilt_y, ty)
    np.testing.assert_array_equal(s.offset, 0.0)
    np.testing.assert_allclose(s.height[:2], [0.011917633, 0.010137832], atol=1e-11)


def _tiles_under(rect_lo, rect_hi, cell_lo, cell_hi):
    """(..., n) True where a cell overlaps the rectangle with positive area."""
    over = np.minimum(rect_hi[..., None, :], cell_hi) - np.maximum(rect_lo[..., None, :], cell_lo)
    return np.all(over > 1e-9, axis=-1)


@pytest.mark.parametrize("name", ["exp2", "exp2_grid"])
def test_soles_land_across_tile_edges(name, plan, capsys):
    """The fraction of planned soles (0.22 m x 0.12 m) with two or more tiles under them:
    none on the footstep layout (one tile per sole), nearly every one on the grid."""
    p = terrain.load_preset(name)
    params = model.HumanoidParams()
    size = np.array([params.foot_front + params.foot_back, params.foot_width])
    lay = terrain.tile_layout(p, plan.footstep_pos, plan.footstep_foot)
    s = terrain.sample_batch(p, lay, 0, np.arange(200))
    centre = lay.center + s.offset[:, None, :]  # (T, n, 2)
    cell_lo, cell_hi = centre - lay.half_size[:, :2], centre + lay.half_size[:, :2]
    soles = plan.footstep_pos[[j + 1 for j in p.landings], :2]  # (L, 2)
    under = _tiles_under(soles - size / 2, soles + size / 2, cell_lo[:, None], cell_hi[:, None])
    count = under.sum(axis=-1)  # (T, L) tiles under each planned sole
    corners = soles[:, None] + size / 2 * np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]])
    on = _tiles_under(
        corners - 1e-6, corners + 1e-6, cell_lo[:, None, None], cell_hi[:, None, None]
    )
    distinct = np.array([[len({int(np.flatnonzero(c)[0]) for c in lnd}) for lnd in t] for t in on])
    frac = float((count >= 2).mean())
    with capsys.disabled():
        print(
            f"\n{name}: soles over >= 2 tiles {frac:.3f} of {count.size} planned landings; "
            f"tiles per sole {np.bincount(count.ravel()).tolist()} (index = count); sole "
            f"corners on distinct tiles {np.bincount(distinct.ravel()).tolist()}"
        )
    assert np.all(count >= 1)  # every planned landing of the section is on tiles
    if p.layout == "grid":
        assert frac > 0 and count.max() >= 8 and np.all(distinct >= 2)
    else:
        assert frac == 0 and np.all(distinct == 1)


# ------------------------------------------------------------------------- grid scene


@pytest.fixture(scope="module")
def grid_scene(exp2_grid, plan):
    return terrain.build_terrain_model(exp2_grid, plan.footstep_pos, plan.footstep_foot)


def test_grid_pairs_and_bounds(exp2_grid, grid_scene, plan):
    m, lay, ids = grid_scene
    n = lay.center.shape[0]
    assert m.npair == 8 * n == 912  # every tile with every sole sphere of both feet
    spheres = {m.geom(f"{s}_{c}").id for s in model.SIDES for c in model.CONTACT_CORNERS}
    pairs = {(int(a), int(b)) for a, b in zip(m.pair_geom1, m.pair_geom2, strict=True)}
    for tile in ids[[0, n // 2, n - 1]]:
        assert {g for g in spheres if (g, tile) in pairs or (tile, g) in pairs} == spheres
    assert m.numeric("max_geom_pairs").data[0] == 32  # 8 spheres x 4 tiles at a corner
    assert m.numeric("max_contact_points").data[0] == 24  # of 8 floor + 32 tile slots
    assert mjx.make_data(m)._impl.contact.dist.shape[0] == 24
    p = model.HumanoidParams(body_contacts=True)
    assert terrain.contact_cap(lay, exp2_grid, p, 23) == 24
    assert terrain.contact_cap(lay, exp2_grid, p, 30) == 30  # never below the flat scene
    # the bound depends on the tile thickness and the severity, not on the trial
    exp1_grid = terrain.load_preset("exp1_grid")
    lay1 = terrain.tile_layout(exp1_grid, plan.footstep_pos, plan.footstep_foot)
    assert terrain.max_tile_pairs(lay1, exp1_grid, 0.01) == 32
    for s in (0.0, 0.5, 1.5):
        assert terrain.max_tile_pairs(lay, _at(exp2_grid, s), 0.01) == 32
    thick = terrain.TerrainPreset(**{**vars(exp2_grid), "tile_thickness": 0.10})
    assert terrain.max_tile_pairs(lay._replace(half_size=lay.half_size * [1, 1, 0.1 / 0.06]),
                                  thick, 0.01) == 72  # fmt: skip


def _sphere_box_dist(p, pos, quat, half):
    """(N, n) signed-free distance from points p (N, 3) to the boxes (n) (0 inside)."""
    mats = np.zeros((len(quat), 9))
    for i, q in enumerate(quat):
        mujoco.mju_quat2Mat(mats[i], q)
    mats = mats.reshape(-1, 3, 3)
    local = np.einsum("nji,pnj->pni", mats, p[:, None, :] - pos[None])  # R^T (p - c)
    return np.linalg.norm(local - np.clip(local, -half, half), axis=-1)


def test_pair_bound_holds_for_random_feet(exp2_grid, grid_scene):
    """No two random foot poses over the field give more sphere-tile pairs with a
    bounding-sphere gap <= 0 (what MJX ranks) than `max_tile_pairs`, nor more touching
    pairs; one sphere reaches at most 4 tiles, and 4 is reached at corners."""
    m, lay, ids = grid_scene
    r = model.HumanoidParams().contact_sphere_radius
    k = int(m.numeric("max_geom_pairs").data[0])
    big_r = float(m.geom_rbound[ids[0]])
    params = model.HumanoidParams()
    corners = np.array([[x, y, 0.0] for x in (params.foot_front - 0.03, -params.foot_back - 0.03)
                        for y in (params.foot_width / 2, -params.foot_width / 2)])  # fmt: skip
    rng = np.random.default_rng(0)
    lo, hi = lay.center.min(axis=0), lay.center.max(axis=0) + 0.1
    worst_pairs = worst_touch = worst_one = 0
    for trial in range(12):
        s = terrain.sample_terrain(_at(exp2_grid, 1.5), lay, 1, trial)
        pos, quat = terrain.tile_poses(lay.center, lay.half_size[:, 2], s)
        n_pose = 400
        feet = []
        for _ in range(2):  # two feet per pose, anywhere over the field, low
            c = rng.uniform([lo[0], lo[1], -0.002], [hi[0], hi[1], 0.06], (n_pose, 3))
            yaw = rng.uniform(-0.4, 0.4, n_pose)
            rot = np.stack([np.cos(yaw), -np.sin(yaw), np.sin(yaw), np.cos(yaw)], -1)
            xy = np.einsum("pij,cj->pci", rot.reshape(-1, 2, 2), corners[:, :2])
            feet.append(np.concatenate([xy, np.zeros((n_pose, 4, 1))], -1) + c[:, None])
        sph = np.concatenate(feet, axis=1).reshape(-1, 3) + [0, 0, r]  # (P * 8, 3)
        # also single spheres right over grid corners, where 4 tiles meet
        grid_corner = lay.center[:8] + s.offset + [0.05, 0.05]
        sph = np.concatenate([sph, np.c_[grid_corner, np.full(8, r - 0.001)]])
        gap = np.linalg.norm(sph[:, None] - pos[None], axis=-1) - (r + big_r)
        touch = _sphere_box_dist(sph, pos, quat, lay.half_size) <= r
        assert not np.any(touch & (gap > 1e-12))  # a touching pair has a gap <= 0
        per = (gap <= 0).sum(axis=1)
        worst_one = max(worst_one, int(per.max()))
        per_pose = per[: 8 * n_pose].reshape(n_pose, 8).sum(axis=1)
        worst_pairs = max(worst_pairs, int(per_pose.max()))
        worst_touch = max(worst_touch, int(touch[: 8 * n_pose].reshape(n_pose, -1).sum(1).max()))
    assert worst_one == k // 8 == 4
    assert worst_touch <= worst_pairs <= k


def test_a_sphere_on_a_tile_edge_touches_both_tiles(exp2_grid, grid_scene):
    """MuJoCo C: with level tiles (severity 0), a sole sphere over an edge touches the two
    tiles beside it, one over a corner the four around it; both feet reach the tiles."""
    m0, lay, ids = grid_scene
    m = copy.copy(m0)
    nx, ny = lay.grid_shape
    s = terrain.sample_terrain(_at(exp2_grid, 0.0), lay, 2, 9)
    m.geom_pos[ids], m.geom_quat[ids] = terrain.tile_poses(lay.center, lay.half_size[:, 2], s)
    d = mujoco.MjData(m)
    home = m.key(model.HOME_KEY).qpos
    sphere = m.geom("left_toe_l").id
    cell = lambda i, j: lay.center[i * ny + j] + s.offset  # noqa: E731
    for where, expect in (("edge", 2), ("corner", 4)):
        i, j = 6, 3
        target = cell(i, j) + ([0.05, 0.0] if where == "edge" else [0.05, 0.05])
        d.qpos[:] = home
        mujoco.mj_kinematics(m, d)
        d.qpos[:2] += target - d.geom_xpos[sphere, :2]
        d.qpos[2] -= 0.001  # 1 mm into the level tiles
        mujoco.mj_forward(m, d)
        touched = {}
        for c in d.contact[: d.ncon]:
            key = _key(int(c.geom1), int(c.geom2), ids)
            if key is not None:
                touched.setdefault(key[0], set()).add(int(np.flatnonzero(ids == key[1])[0]))
        want = {i * ny + j, (i + 1) * ny + j}
        if where == "corner":
            want |= {i * ny + j + 1, (i + 1) * ny + j + 1}
        assert touched[sphere] == want and len(want) == expect
        feet = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g).split("_")[0] for g in touched}
        assert feet == {"left", "right"}


def test_grid_exports(tmp_path, exp2_grid, plan):
    path = terrain.export_scene(exp2_grid, 4, 11, tmp_path / "g.xml", plan.footstep_pos,
                                plan.footstep_foot)  # fmt: skip
    m = mujoco.MjModel.from_xml_path(str(path))
    layout = terrain.tile_layout(exp2_grid, plan.footstep_pos, plan.footstep_foot)
    s = terrain.sample_terrain(exp2_grid, layout, 4, 11)
    pos, quat = terrain.tile_poses(layout.center, layout.half_size[:, 2], s)
    ids = terrain.tile_geom_ids(m, layout.center.shape[0])
    np.testing.assert_allclose(m.geom_pos[ids], pos, atol=XML_TOL)  # at the trial's offset
    np.testing.assert_allclose(m.geom_quat[ids], quat, atol=XML_TOL)
    assert np.abs(pos[:, :2] - layout.center).max() > 0.01
    png = terrain.heightmap_png(exp2_grid, s, layout, tmp_path / "g.png", plan.footstep_pos,
                                plan.footstep_foot)  # fmt: skip
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_contact_cap_covers_feet_pressed_into_level_tiles(grid_scene):
    """Why the grid's cap is 3 per sole sphere (24): on level tiles (severity 0, the worst
    case: a sphere touches the floor and up to four tiles) both feet pressed 1 mm in at
    random places touch more than 16 times often, more than 24 rarely (MuJoCo C)."""
    m0, lay, ids = grid_scene
    m = copy.copy(m0)
    d = mujoco.MjData(m)
    home = m.key(model.HOME_KEY).qpos
    spheres = [m.geom(f"{s}_{c}").id for s in model.SIDES for c in model.CONTACT_CORNERS]
    p = _at(terrain.load_preset("exp2_grid"), 0.0)
    rng = np.random.default_rng(0)
    totals = []
    for t in range(60):
        s = terrain.sample_terrain(p, lay, 0, t)
        m.geom_pos[ids], m.geom_quat[ids] = terrain.tile_poses(lay.center, lay.half_size[:, 2], s)
        d.qpos[:] = home
        d.qpos[:2] += [rng.uniform(0.9, 2.3), rng.uniform(-0.05, 0.05)]
        d.qpos[2] -= 0.001
        mujoco.mj_forward(m, d)
        con = d.contact[: d.ncon]
        totals.append(sum(int(c.dist < 0) for c in con if {c.geom1, c.geom2} & set(spheres)))
    totals = np.array(totals)
    cap = int(m.numeric("max_contact_points").data[0])
    assert cap == 24 and totals.min() >= 16  # every sphere on the floor and a tile
    assert (totals > 16).mean() > 0.2 and (totals > cap).mean() < 0.1

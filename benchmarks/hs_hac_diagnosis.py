"""Why HS+HAC loses to FF+HAC on Experiment 2 with a stiffer swing foot (a study script).

    python benchmarks/hs_hac_diagnosis.py trace --trial 3 --variant HS+HAC --bandwidth 2 \
        --out reports/hs_hac_diagnosis/trace_t3_hshac_bw2.npz [--patch NAME]
    python benchmarks/hs_hac_diagnosis.py batch --bandwidth 2 --patch NAME --out DIR \
        [--trials 10] [--variants FF+HAC HS+HAC]
    python benchmarks/hs_hac_diagnosis.py plot TRACE.npz --out PNG [--t0 S --t1 S]

``trace`` runs one rollout on MuJoCo C (float64, tick by tick in Python, the path of
`sim.mujoco_c`) on the tiles of trial ``--trial`` of Experiment 2 under the calibration
seed 1, and records every tick: the HAC state (e, active, hold), the sensed wrench, the
sole pose against x_d* of eq. (11), the QP's contact set (``corner_active``) and its
planned corner forces, the physical corner contacts and their normal forces, torques
against the actuator limits, the ZMP and the tile under each foot.

``batch`` runs the same seed-1 terrains on MJX (one vmapped chunk, `sim.runner`), with
``--patch`` applied to the controller by monkeypatching (nothing in the package changes):

* ``none``: the package as it is;
* ``hold_free`` : HAC integrates eq. (13) through the heel roll (no hold);
* ``roll_contact``: through the heel roll every sole corner that touches the ground may
  carry force in the QP (corner_active = physical contact or heel), not only the heels;
* ``roll_admittance``: through the heel roll HAC holds only the z axis of eq. (13);
  roll and pitch keep integrating, with the moment about the heel contact line;
* ``lift_first``: the swing reference (`gait.swing_reference`) delays the heel's forward
  travel by a quarter of the swing, so the heel rises before it moves forward.

The swing-foot bandwidth ``s`` scales eq. (4)'s K_p by s^2 and K_v by s (translation and
rotation), as `benchmarks/baseline_sensitivity.py` does.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mjx_landing.control import controller as ctl  # noqa: E402
from mjx_landing.control import gait as gait_lib  # noqa: E402
from mjx_landing.control import hac as hac_lib  # noqa: E402
from mjx_landing.control import wbc  # noqa: E402
from mjx_landing.plant import terrain as terrain_lib  # noqa: E402
from mjx_landing.plant.robot import (  # noqa: E402
    N_FEET,
    corner_contact_mujoco,
    measure_mujoco,  # noqa: E402
)
from mjx_landing.sim import rollout  # noqa: E402
from mjx_landing.sim.walk import WalkSetup  # noqa: E402

SEED = 1  # the calibration seed; never the evaluation seeds 0 and 2
BASE = wbc.WBCConfig()
ORIG_WALK_REFS = ctl.walk_refs
ORIG_HAC_UPDATE = hac_lib.update


def wbc_config(bandwidth: float) -> wbc.WBCConfig:
    s = float(bandwidth)
    return wbc.WBCConfig(
        foot_kp=BASE.foot_kp * s * s,
        foot_kd=BASE.foot_kd * s,
        foot_kp_rot=BASE.foot_kp_rot * s * s,
        foot_kd_rot=BASE.foot_kd_rot * s,
    )


# ----------------------------------------------------------------------------- patches


def _hac_update_roll_admittance(heel_offset: float):
    """hac.update where the heel-roll hold keeps only the z axis of eq. (13) and the
    roll/pitch axes keep integrating, with the moment taken about the heel contact line
    (the contact point {C} of a heel strike) instead of the sole centre."""

    def update(gains, st, *, hold=None, sole_rot, force, moment, **kw):
        if hold is None:
            return ORIG_HAC_UPDATE(gains, st, sole_rot=sole_rot, force=force, moment=moment,
                                   **kw)  # fmt: skip
        # moment about the heel line p_h = sole - d x_foot: m_h = m + (d x_foot) x f
        arm = heel_offset * sole_rot[:, :, 0]
        m_heel = jnp.where(hold[:, None], moment + jnp.cross(arm, force), moment)
        free = ORIG_HAC_UPDATE(gains, st, hold=None, sole_rot=sole_rot, force=force,
                               moment=m_heel, **kw)  # fmt: skip
        held = ORIG_HAC_UPDATE(gains, st, hold=hold, sole_rot=sole_rot, force=force,
                               moment=m_heel, **kw)  # fmt: skip
        z_axis = jnp.array([True, False, False])
        pick = lambda a, b: jnp.where(z_axis[None, :], a, b)  # noqa: E731
        return free._replace(e=pick(held.e, free.e), e_dot=pick(held.e_dot, free.e_dot),
                             e_ddot=pick(held.e_ddot, free.e_ddot))  # fmt: skip

    return update


def _walk_refs_patched(mode: str):
    """walk_refs with one change (see the module docstring); same signature."""

    def with_update(upd, sp, row, rs, st, vp):
        orig = hac_lib.update
        hac_lib.update = upd
        try:
            return ORIG_WALK_REFS(sp, row, rs, st, vp)
        finally:
            hac_lib.update = orig

    def walk_refs(sp, row, rs, st, vp):
        if mode == "hold_free":
            return with_update(
                lambda *a, hold=None, **k: ORIG_HAC_UPDATE(*a, hold=None, **k), sp, row, rs, st, vp
            )
        if mode == "roll_admittance":
            return with_update(_hac_update_roll_admittance(sp.foot_heel_offset), sp, row, rs,
                               st, vp)  # fmt: skip
        refs, st2 = ORIG_WALK_REFS(sp, row, rs, st, vp)
        hs = (vp.heel_strike > 0.5) & (vp.hac > 0.5)
        swinging = jnp.stack([row.swing_foot == k for k in range(N_FEET)])
        rolling = ~swinging & (row.roll_phase < 1.0) & hs
        if mode == "roll_contact":
            heel = jnp.asarray(ctl.HEEL_CORNERS, refs.corner_active.dtype)
            touch = rs.corner_contact.astype(refs.corner_active.dtype)
            ca = jnp.where(rolling[:, None], jnp.maximum(heel, touch), refs.corner_active)
            return refs._replace(corner_active=ca), st2
        raise ValueError(f"unknown patch {mode!r}")

    return walk_refs


LIFT_DELAY = 0.25  # swing phase the heel rises before the foot moves forward


def _swing_reference_lift_first(
    start_pos, target_pos, phase, duration, *, swing_height, style_is_hs,
    heel_strike_angle, foot_heel_offset, start_pitch=0.0, landing_speed=0.0,
    pitch_reach=0.8,
):  # fmt: skip
    """gait.swing_reference with the heel's x/y travel delayed by LIFT_DELAY of the
    swing: the heel first rises with the z bump, then moves forward, so a heel standing
    behind a tile's rear face is lifted over it instead of dragged into it."""
    d = jnp.asarray(foot_heel_offset, jnp.result_type(float))
    start_pos, target_pos = jnp.asarray(start_pos), jnp.asarray(target_pos)
    theta_end = -jnp.where(style_is_hs, heel_strike_angle, 0.0)

    def centre(heel, pitch):
        return heel + d * jnp.stack([jnp.cos(pitch), jnp.zeros_like(pitch), -jnp.sin(pitch)])

    def clip01(x):
        return jnp.where(x > 1.0, 1.0, jnp.where(x < 0.0, 0.0, x))

    def quintic(x):
        return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))

    heel0 = start_pos - centre(jnp.zeros(3), start_pitch)
    heel1 = target_pos - jnp.stack([d, 0.0 * d, 0.0 * d])
    dz = heel1[2] - heel0[2]
    lift = swing_height + 0.5 * jnp.abs(dz)
    v_land = landing_speed * duration

    def profile(s):
        s = clip01(s)
        qz = quintic(s)
        qx = quintic(clip01((s - LIFT_DELAY) / (1.0 - LIFT_DELAY)))
        bump = 64.0 * (s * (1.0 - s)) ** 3
        land = v_land * s**3 * (s - 1.0) * (3.0 * s - 4.0)
        q = jnp.stack([qx, qx, qz])
        heel = heel0 + (heel1 - heel0) * q
        heel = heel.at[2].add(lift * bump + land)
        r = quintic(clip01(s / pitch_reach))
        pitch = start_pitch + (theta_end - start_pitch) * r
        return jnp.concatenate([centre(heel, pitch), pitch[None]])

    phase = jnp.asarray(phase, d.dtype)
    one = jnp.ones_like(phase)

    def d1(x):
        return jax.jvp(profile, (x,), (one,))[1]

    y = profile(phase)
    dy, ddy = jax.jvp(d1, (phase,), (one,))
    dy, ddy = dy / duration, ddy / duration**2
    return gait_lib.SwingRef(y[:3], dy[:3], ddy[:3], y[3], dy[3], ddy[3])


ORIG_SWING_REFERENCE = gait_lib.swing_reference
PATCHES = ("none", "hold_free", "roll_contact", "roll_admittance", "lift_first")


def apply_patch(mode: str) -> None:
    if mode not in PATCHES:
        raise SystemExit(f"--patch must be one of {', '.join(PATCHES)}, got {mode!r}.")
    gait_lib.swing_reference = ORIG_SWING_REFERENCE
    if mode == "lift_first":
        gait_lib.swing_reference = _swing_reference_lift_first
        ctl.walk_refs = ORIG_WALK_REFS
        return
    ctl.walk_refs = ORIG_WALK_REFS if mode == "none" else _walk_refs_patched(mode)


# ----------------------------------------------------------------------------- scene


def scene(trial: int, bandwidth: float, variant: str, steps: int = 10):
    """(WalkSetup on the posed tiles of trial ``trial``, tile poses dict)."""
    preset = terrain_lib.load_preset("exp2")
    base = WalkSetup.create("HS", steps)
    m_c, layout, ids = terrain_lib.build_terrain_model(
        preset, base.plan.footstep_pos, base.plan.footstep_foot
    )
    sample = terrain_lib.sample_terrain(preset, layout, SEED, int(trial))
    half = np.asarray(m_c.geom_size)[ids, 2]
    pos, quat = terrain_lib.tile_poses(layout.center, half, sample)
    m_c.geom_pos[ids] = pos
    m_c.geom_quat[ids] = quat
    style, hac = variant.split("+")[0], variant.endswith("+HAC")
    setup = WalkSetup.create(style, steps, hac=hac, m_c=m_c, wcfg=wbc_config(bandwidth))
    tiles = {
        "center": layout.center,
        "height": sample.height,
        "tilt_x": sample.tilt_x,
        "tilt_y": sample.tilt_y,
        "foot": layout.foot,
        "footstep": layout.footstep,
        "half": layout.half_size,
    }
    return setup, tiles


# ----------------------------------------------------------------------------- trace


def _tick_fn(setup: WalkSetup, w: rollout.Walker, mon: rollout.Monitor, vp):
    idx = w.idx

    @jax.jit
    def tick(rs, row, st, met):
        refs, st = ctl.walk_refs(w.sp, row, rs, st, vp)
        out = wbc.control(w.wcfg, idx, rs, refs, warm_start=st.warm, fallback_tau=st.tau)
        st = st._replace(warm=out.solution, tau=out.tau)
        code = mon.failure_code(rs, mon.finite(rs.qpos, rs.qvel))
        met, ok, sample = mon.update(
            met, rs, row, code, refs, out.tau, out.solution.primal_residual,
            out.solution.dual_residual, out.ok,
        )  # fmt: skip
        nv = rs.qvel.shape[0]
        U, JU = wbc.contact_maps(w.wcfg, rs)
        tau_full = (rs.M @ out.qdd + rs.h - JU @ out.solution.x[nv:])[jnp.asarray(idx.actuator_dof)]
        f, t = ctl.foot_wrench_world(rs, w.sp.ft_sign)
        moment = t + jnp.cross(rs.ft_pos - rs.sole_pos, f)
        # Swing-foot task acceleration demand of eq. (4) with x_d* (lin, ang).
        a_lin = (
            refs.foot_acc + w.wcfg.foot_kd * (refs.foot_vel - rs.sole_vel[:, :3])
            + w.wcfg.foot_kp * (refs.foot_pos - rs.sole_pos)
        )  # fmt: skip
        rot_err = jax.vmap(wbc.rotation_error)(refs.foot_rot, rs.sole_rot)
        a_ang = (
            refs.foot_angacc + w.wcfg.foot_kd_rot * (refs.foot_angvel - rs.sole_vel[:, 3:])
            + w.wcfg.foot_kp_rot * rot_err
        )  # fmt: skip
        diag = dict(
            time=rs.time,
            ok=ok,
            code=code,
            e=st.hac.e,
            e_dot=st.hac.e_dot,
            hac_active=st.hac.active,
            contact_pos=st.hac.contact_pos,
            force=f,
            moment=moment,
            sole_pos=rs.sole_pos,
            sole_rot=rs.sole_rot,
            sole_vel=rs.sole_vel,
            ref_pos=refs.foot_pos,
            ref_vel=refs.foot_vel,
            ref_rot=refs.foot_rot,
            rot_err=rot_err,
            a_lin=a_lin,
            a_ang=a_ang,
            foot_task=refs.foot_task,
            stance=refs.stance,
            corner_active=refs.corner_active,
            qp_force=out.contact_force,
            corner_pos=rs.corner_pos,
            corner_contact=rs.corner_contact,
            corner_contact_pos=rs.corner_contact_pos,
            tau=out.tau,
            tau_full=tau_full,
            zmp=sample.zmp,
            zmp_ref=row.zmp,
            com=rs.com,
            com_ref=row.com_pos,
            com_vel=rs.com_vel,
            pelvis_z=rs.qpos[2],
            tilt=rollout.trunk_tilt(rs),
            qp_primal=out.solution.primal_residual,
            qp_ok=out.ok,
            swing_foot=row.swing_foot,
            swing_phase=row.swing_phase,
            roll_phase=row.roll_phase,
        )
        return out.tau, st, met, ok, diag

    return tick


def _corner_normal_forces(m_c, d, idx) -> np.ndarray:
    """(2, 4) N physical normal force on each sole sphere (MuJoCo C contacts)."""
    out = np.zeros(idx.corner_geom.shape)
    cg = idx.corner_geom
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        hit = (cg == c.geom1) | (cg == c.geom2)
        if hit.any():
            mujoco.mj_contactForce(m_c, d, i, f6)
            out[hit] += f6[0]
    return out


def trace(trial: int, variant: str, bandwidth: float, patch: str, out: Path, t_max=None):
    apply_patch(patch)
    setup, tiles = scene(trial, bandwidth, variant)
    t0 = time.perf_counter()
    with jax.enable_x64(True):
        w = setup.walker(m=None)
        m_c = setup.m_c
        d = rollout.initial_data(m_c)
        mon = rollout.Monitor(w.idx, w.rcfg, w.swing_foot_id)
        vp = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), setup.variant)
        tick = _tick_fn(setup, w, mon, vp)
        sched = ctl.Schedule(*[np.asarray(a) for a in setup.schedule])
        T = sched.com_pos.shape[0] if t_max is None else int(t_max * 1000)

        def measure():
            cc, cp = corner_contact_mujoco(w.idx, d, np.zeros(w.idx.corner_geom.shape + (3,)))
            fn = _corner_normal_forces(m_c, d, w.idx)
            mujoco.mj_step1(m_c, d)
            rs = measure_mujoco(m_c, d, w.idx)
            cp = np.where(cc[..., None], cp, rs.corner_pos)
            return rs._replace(corner_contact=cc, corner_contact_pos=cp), fn

        rs, fn = measure()
        row0 = ctl.Schedule(*[a[0] for a in sched])
        st = ctl.initial_ctrl_state(jax.tree_util.tree_map(jnp.asarray, rs))
        refs, _ = jax.jit(lambda r, s: ctl.walk_refs(w.sp, row0, r, s, vp))(rs, st)
        warm = jax.jit(
            lambda r, f: wbc.cold_solution(w.wcfg, w.idx, r, f, rollout.COLD_ITERATIONS)
        )(rs, refs)
        st = st._replace(warm=warm)
        met = rollout.init_metrics(mon.n_slots, jnp.float64)
        rec = []
        for i in range(T):
            row = ctl.Schedule(*[a[i] for a in sched])
            tau, st, met, ok, diag = tick(rs, row, st, met)
            diag = {k: np.asarray(v) for k, v in diag.items()}
            diag["corner_fn"] = fn
            rec.append(diag)
            d.ctrl[:] = np.asarray(tau)
            mujoco.mj_step2(m_c, d)
            for _ in range(w.rcfg.physics_per_control - 1):
                mujoco.mj_step(m_c, d)
            if not bool(ok):
                break
            rs, fn = measure()
        summ = rollout.summarize(met, setup.plan, setup.rcfg)
    arrays = {k: np.stack([r[k] for r in rec]) for k in rec[0]}
    arrays.update({f"tile_{k}": np.asarray(v) for k, v in tiles.items()})
    arrays["torque_limit"] = np.asarray(setup.idx.torque_limit)
    arrays["swing_end_time"] = np.asarray(setup.plan.swing_end_time)
    arrays["swing_foot_id"] = np.asarray(setup.plan.swing_foot_id)
    arrays["swing_target"] = np.asarray(setup.plan.swing_target)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **arrays)
    summ.update(trial=trial, variant=variant, bandwidth=bandwidth, patch=patch,
                wall_s=time.perf_counter() - t0, seed=SEED)  # fmt: skip
    out.with_suffix(".json").write_text(json.dumps(summ, indent=1, default=float))
    print(json.dumps({k: summ[k] for k in ("success", "failure_mode", "failure_time_s",
                                           "steps_completed", "wall_s")}))  # fmt: skip
    return summ


# ----------------------------------------------------------------------------- batch


def batch(bandwidth: float, patch: str, trials: int, variants, out: Path, tile_length=None):
    from mjx_landing import campaign
    from mjx_landing.sim.runner import ChunkRunner

    apply_patch(patch)
    spec = campaign.load_sweep(
        "table2",
        overrides={
            "name": f"hs_hac_diag_{patch}",
            "seed": SEED,
            "terrains": trials,
            "variants": list(variants),
            "experiments": [
                {
                    "name": "exp2",
                    "terrain": "exp2",
                    "overrides": {} if tile_length is None else {"tile_length": tile_length},
                }
            ],
            "chunk_size": trials * len(variants),
        },
    )
    jobs = campaign.expand(spec)
    runner = ChunkRunner(len(jobs), wcfg=wbc_config(bandwidth), experiments=spec.experiments)
    t0 = time.perf_counter()
    res = runner(jobs)
    res = jobs[["job", "trial", "variant"]].merge(res, on="job")
    out.mkdir(parents=True, exist_ok=True)
    name = f"batch_bw{bandwidth:g}_{patch}" + (
        "" if tile_length is None else f"_tile{tile_length:g}"
    )
    name += ".csv"
    res.to_csv(out / name, index=False)
    print(f"{time.perf_counter() - t0:.0f} s")
    piv = res.pivot(index="trial", columns="variant", values="success")
    print(piv.astype(int).to_string())
    print(res.groupby("variant")["success"].sum().to_string())
    return res


# ----------------------------------------------------------------------------- plot


def pitch_of(rot):
    x = rot[..., :, 0]
    return np.arctan2(-x[..., 2], x[..., 0])


def plot(path: Path, out: Path, t0=None, t1=None, foot=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = dict(np.load(path))
    t = a["time"]
    if foot is None:  # the foot of the last landing before the end
        ends = a["swing_end_time"]
        s = int(np.searchsorted(ends, t[-1]) - 1)
        foot = int(a["swing_foot_id"][max(s, 0)])
    t0 = t[0] if t0 is None else t0
    t1 = t[-1] if t1 is None else t1
    sel = (t >= t0) & (t <= t1)
    t = t[sel]
    g = {k: v[sel] for k, v in a.items() if v.shape[:1] == a["time"].shape}
    k = foot
    fig, ax = plt.subplots(6, 1, figsize=(7, 11), sharex=True)
    ax[0].plot(t, g["force"][:, k, 2], label="sensor Fz")
    for c, nm in enumerate(("toe_l", "toe_r", "heel_l", "heel_r")):
        ax[0].plot(t, g["corner_fn"][:, k, c], lw=0.8, label=f"phys {nm}")
    ax[0].set_ylabel("N")
    ax[0].legend(fontsize=6, ncol=3)
    ax[1].plot(t, 1e3 * g["e"][:, k, 0], label="e_z mm")
    ax[1].plot(t, np.rad2deg(g["e"][:, k, 1]), label="e_roll deg")
    ax[1].plot(t, np.rad2deg(g["e"][:, k, 2]), label="e_pitch deg")
    ax[1].plot(t, g["hac_active"][:, k], "k:", label="active")
    ax[1].legend(fontsize=6)
    ax[2].plot(t, np.rad2deg(pitch_of(g["sole_rot"][:, k])), label="sole pitch")
    ax[2].plot(t, np.rad2deg(pitch_of(g["ref_rot"][:, k])), "--", label="ref pitch")
    ax[2].set_ylabel("deg")
    ax[2].legend(fontsize=6)
    ax[3].plot(t, 1e3 * g["sole_pos"][:, k, 2], label="sole z")
    ax[3].plot(t, 1e3 * g["ref_pos"][:, k, 2], "--", label="ref z*")
    ax[3].set_ylabel("mm")
    ax[3].legend(fontsize=6)
    ax[4].imshow(
        np.concatenate([g["corner_active"][:, k].T, g["corner_contact"][:, k].T]),
        aspect="auto", extent=(t[0], t[-1], 7.5, -0.5), interpolation="nearest", cmap="Greys",
    )  # fmt: skip
    ax[4].set_yticks(range(8))
    ax[4].set_yticklabels([f"QP {n}" for n in "tl tr hl hr".split()]
                          + [f"phys {n}" for n in "tl tr hl hr".split()], fontsize=6)  # fmt: skip
    r = np.abs(g["tau_full"]) / a["torque_limit"]
    ax[5].plot(t, r.max(axis=1), label="max |tau|/limit (unclipped)")
    ax[5].plot(t, np.rad2deg(g["tilt"]) / 30, label="trunk tilt / 30 deg")
    ax[5].legend(fontsize=6)
    ax[5].set_xlabel("s")
    fig.suptitle(f"{path.stem} foot {k}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=70)
    print(out)


# ----------------------------------------------------------------------------- landings


def tile_top(a, foot: int, xy: np.ndarray):
    """(height at xy of the tile under that foot's lane nearest in x, its pitch, roll)."""
    c, h = a["tile_center"], a["tile_height"]
    on = np.flatnonzero(a["tile_foot"] == foot)
    j = on[np.argmin(np.abs(c[on, 0] - xy[0]))]
    if abs(c[j, 0] - xy[0]) > a["tile_half"][j, 0]:
        return 0.0, 0.0, 0.0
    tx, ty = a["tile_tilt_x"][j], a["tile_tilt_y"][j]
    n = np.array([np.sin(ty), -np.sin(tx) * np.cos(ty), np.cos(tx) * np.cos(ty)])
    dx, dy = xy - c[j]
    z = h[j] - (n[0] * dx + n[1] * dy) / n[2]
    return float(z), float(ty), float(tx)


def landings(path: Path) -> list[dict]:
    """Per landing: contact time vs plan, HAC state, pose vs tile, forces, QP contact set."""
    a = dict(np.load(path))
    t = a["time"]
    rows = []
    lim = a["torque_limit"]
    for s, (te, k) in enumerate(zip(a["swing_end_time"], a["swing_foot_id"], strict=True)):
        if te - 0.7 > t[-1]:
            break
        win = (t >= te - 0.6) & (t < te + 0.3)
        if not win.any():
            continue
        i_win = np.flatnonzero(win)
        fz = a["force"][i_win, k, 2]
        hit = i_win[fz > 30.0]
        i_c = int(hit[0]) if hit.size else None
        i_td = int(np.searchsorted(t, te))
        i_end = min(int(np.searchsorted(t, te + 0.1)), t.size - 1)  # end of the heel roll
        roll = (t >= te) & (t < te + 0.1)
        tgt = a["swing_target"][s]
        zt, ty, tx = tile_top(a, k, tgt[:2])
        # physical force on corners the QP keeps at zero
        fn = a["corner_fn"][:, k]
        off = a["corner_active"][:, k] < 0.5
        hidden = np.where(off, fn, 0.0).sum(axis=1)
        rr = np.abs(a["tau_full"]) / lim
        r = dict(
            swing=s, foot=int(k), t_td=float(te), tile_z_mm=1e3 * zt,
            tile_pitch_deg=float(np.rad2deg(ty)), tile_roll_deg=float(np.rad2deg(tx)),
            contact_early_ms=(1e3 * (te - t[i_c])) if i_c is not None else None,
            e_td=(a["e"][min(i_td, t.size - 1), k] * [1e3, 57.2958, 57.2958]).round(2).tolist(),
            pitch_td_deg=float(np.rad2deg(pitch_of(a["sole_rot"][min(i_td, t.size - 1), k]))),
            pitch_end_deg=float(np.rad2deg(pitch_of(a["sole_rot"][i_end, k]))),
            ref_pitch_end_deg=float(np.rad2deg(pitch_of(a["ref_rot"][max(i_end - 1, 0), k]))),
            z_err_td_mm=float(1e3 * (a["ref_pos"][min(i_td, t.size - 1), k, 2]
                                     - a["sole_pos"][min(i_td, t.size - 1), k, 2])),
            fz_peak=float(fz.max()),
            fz_peak_roll=float(a["force"][roll, k, 2].max()) if roll.any() else None,
            hidden_force_max=float(hidden[win].max()),
            hidden_force_roll_max=float(hidden[roll].max()) if roll.any() else None,
            tau_ratio_max=float(rr[win].max()),
            tau_sat_ticks=int((rr[win] > 1.0).any(axis=1).sum()),
            zmp_err_max_mm=float(1e3 * np.linalg.norm(a["zmp"][win] - a["zmp_ref"][win],
                                                      axis=1).max()),
            com_err_max_mm=float(1e3 * np.linalg.norm(a["com"][win, :2] - a["com_ref"][win, :2],
                                                      axis=1).max()),
        )  # fmt: skip
        rows.append(r)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("trace")
    p.add_argument("--trial", type=int, required=True)
    p.add_argument("--variant", default="HS+HAC")
    p.add_argument("--bandwidth", type=float, default=2.0)
    p.add_argument("--patch", default="none")
    p.add_argument("--t-max", type=float, default=None)
    p.add_argument("--out", type=Path, required=True)
    b = sub.add_parser("batch")
    b.add_argument("--bandwidth", type=float, default=2.0)
    b.add_argument("--patch", default="none")
    b.add_argument("--trials", type=int, default=10)
    b.add_argument("--variants", nargs="+", default=["FF+HAC", "HS+HAC"])
    b.add_argument("--out", type=Path, required=True)
    b.add_argument("--tile-length", type=float, default=None, help="m, exp2 override")
    q = sub.add_parser("plot")
    q.add_argument("trace", type=Path)
    q.add_argument("--out", type=Path, required=True)
    q.add_argument("--t0", type=float, default=None)
    q.add_argument("--t1", type=float, default=None)
    q.add_argument("--foot", type=int, default=None)
    la = sub.add_parser("landings")
    la.add_argument("trace", type=Path)
    a = ap.parse_args(argv)
    if a.cmd == "trace":
        trace(a.trial, a.variant, a.bandwidth, a.patch, a.out, a.t_max)
    elif a.cmd == "batch":
        batch(a.bandwidth, a.patch, a.trials, a.variants, a.out, a.tile_length)
    elif a.cmd == "landings":
        for r in landings(a.trace):
            print(json.dumps(r))
    else:
        plot(a.trace, a.out, a.t0, a.t1, a.foot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

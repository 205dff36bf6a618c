"""The humanoid of the paper (section V), built from code with `mujoco.MjSpec`.

67.2 kg in all: upper body 26.2 kg (pelvis, waist, torso, head), each leg 14.5 kg, each
arm 6.0 kg. 28 DoF: a free joint `root` on `pelvis` and 22 hinges (6 per leg, 2 in the
trunk, 4 per arm), one torque motor per hinge. The robot stands on a flat floor; the
keyframe `home` is a bent-knee stance with both soles flat on the floor.

Frames and signs (world and every body at qpos = 0): x forward, y left, z up. At qpos = 0
the robot stands straight with vertical legs and hanging arms. Hinge axes:

* ``hip_yaw``, ``trunk_yaw``, ``shoulder_yaw``: +z. Positive turns the toe (the hand's
  front) to the left (+y).
* ``hip_roll``, ``ankle_roll``, ``shoulder_roll``: +x. Positive moves the foot (hand) to
  +y: abduction on the left side, adduction on the right. Ranges of roll and yaw joints
  are given for the left side in `HumanoidParams`; the right side is mirrored,
  (lo, hi) -> (-hi, -lo).
* ``hip_pitch``, ``knee``, ``ankle_pitch``, ``trunk_pitch``, ``shoulder_pitch``,
  ``elbow``: +y. Positive rotates a link hanging down so its far end goes backward (-x):
  negative hip pitch swings the thigh forward (flexion), positive knee bends the knee
  the natural way (foot behind), positive ankle pitch puts the toe down, positive trunk
  pitch leans the torso forward (its top goes +x), negative shoulder pitch raises the arm
  forward, negative elbow flexes the elbow (forearm forward and up).

A bent-knee stance with level feet under the hips is therefore
``hip_pitch = -a, knee = +2a, ankle_pitch = -a``.

Each foot body `{side}_foot` carries both ankle hinges (pitch first, then roll: roll is
the distal axis); its origin is the ankle joint centre, `ankle_height` above the sole.
Contact with the ground is through four spheres per foot at the sole corners
(`CONTACT_CORNERS`), whose bottoms lie in the sole plane, plus a few coarse collision
geoms on the rest of the body (group 3). Those detect a fall by their distance to the
floor; they make contacts only with `HumanoidParams.body_contacts` on.

`python -m mjx_landing.plant.model` regenerates `models/humanoid.xml`, which is committed and
checked against the builder by the tests.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from mjx_landing.config import paths
from mjx_landing.plant.params import (
    ARM_JOINTS,
    CONTACT_CORNERS,
    CORNER_SENSOR_SLOTS,
    HOME_KEY,
    LEG_JOINTS,
    SIDES,
    TRUNK_JOINTS,
    HumanoidParams,
    JointParams,
    home_joint_angles,
    joint_names,
    side_range,
)

__all__ = [
    "ARM_JOINTS",
    "CONTACT_CORNERS",
    "DEFAULT_XML_PATH",
    "HOME_KEY",
    "HumanoidParams",
    "JointParams",
    "LEG_JOINTS",
    "SIDES",
    "TRUNK_JOINTS",
    "build_model",
    "build_spec",
    "corner_sensor_name",
    "home_joint_angles",
    "joint_names",
    "load_model",
    "to_xml",
    "write_xml",
]


DEFAULT_XML_PATH = paths.models_dir() / "humanoid.xml"

# Collision filtering. MuJoCo tests a geom pair when (contype1 & conaffinity2) or
# (contype2 & conaffinity1) is nonzero. Foot spheres (1, 0) and body geoms (2, 0) have
# conaffinity 0, so no two robot geoms ever match; the floor (0, 3) matches both. Body
# geoms get contype 0 unless `HumanoidParams.body_contacts` is on.
FOOT_CONTYPE = 1
BODY_CONTYPE = 2
FLOOR_CONAFFINITY = FOOT_CONTYPE | BODY_CONTYPE
# Geom groups (the viewer shows 0-2 by default): floor 0, visual meshes 1, foot spheres 2,
# coarse body collision geoms 3 (hidden).
GROUP_VISUAL = 1
GROUP_FOOT = 2
GROUP_COLLISION = 3


def _r6(x: float) -> float:
    """`x` rounded to the 6 significant digits that `MjSpec.to_xml` writes.

    Every computed number put into the spec goes through this, so the model compiled from
    the spec and the one loaded from the written XML are identical to the last bit.
    """
    return float(f"{float(x):.6g}")


# ---------------------------------------------------------------------------------------
# inertia of simple shapes (principal moments about the centre of mass)


def _box_inertia(m: float, size: tuple[float, float, float]) -> list[float]:
    x, y, z = size
    return [
        _r6(m * (y * y + z * z) / 12),
        _r6(m * (x * x + z * z) / 12),
        _r6(m * (x * x + y * y) / 12),
    ]


def _cylinder_inertia(m: float, r: float, length: float) -> list[float]:
    """Solid cylinder along z."""
    ixx = m * (3 * r * r + length * length) / 12
    return [_r6(ixx), _r6(ixx), _r6(m * r * r / 2)]


def _sphere_inertia(m: float, r: float) -> list[float]:
    i = _r6(0.4 * m * r * r)
    return [i, i, i]


# ---------------------------------------------------------------------------------------
# builder

_GEOM = mujoco.mjtGeom
_VIS_RGBA = (0.7, 0.72, 0.78, 1.0)
_JOINT_RGBA = (0.35, 0.37, 0.42, 1.0)
_FOOT_RGBA = (0.25, 0.25, 0.3, 1.0)


def _add_body(parent, name: str, pos, mass: float, inertia, ipos):
    return parent.add_body(
        name=name,
        pos=[_r6(x) for x in pos],
        mass=_r6(mass),
        inertia=inertia,
        ipos=[_r6(x) for x in ipos],
    )


def _visual(body, name: str, gtype, size, pos=(0.0, 0.0, 0.0), rgba=_VIS_RGBA, quat=None):
    kw = {}
    if quat is not None:
        kw["quat"] = quat
    return body.add_geom(
        name=name,
        type=gtype,
        size=[_r6(x) for x in size] + [0.0] * (3 - len(size)),
        pos=[_r6(x) for x in pos],
        contype=0,
        conaffinity=0,
        group=GROUP_VISUAL,
        rgba=list(rgba),
        **kw,
    )


def _friction(sliding: float, p: HumanoidParams) -> list[float]:
    return [_r6(sliding), _r6(p.torsional_friction), _r6(p.rolling_friction)]


def _collision(body, name: str, gtype, size, pos, p: HumanoidParams):
    return body.add_geom(
        name=name,
        type=gtype,
        size=[_r6(x) for x in size] + [0.0] * (3 - len(size)),
        pos=[_r6(x) for x in pos],
        contype=BODY_CONTYPE if p.body_contacts else 0,
        conaffinity=0,
        condim=3,
        group=GROUP_COLLISION,
        friction=_friction(p.body_friction, p),
        rgba=[0.8, 0.3, 0.3, 0.4],
    )


def _add_hinge(body, name: str, axis, p: HumanoidParams):
    jp = p.joint_params(name)
    lo, hi = side_range(name, jp.range)
    return body.add_joint(
        name=name,
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=list(axis),
        range=[_r6(lo), _r6(hi)],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=_r6(jp.armature),
        damping=_r6(jp.damping),
        frictionloss=0.0,
    )


_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)


def _build_leg(pelvis, side: str, p: HumanoidParams) -> None:
    """One leg below the pelvis: hip yaw, hip roll, thigh and shank links, then the foot."""
    sy = 1.0 if side == "left" else -1.0
    r = p.hip_link_radius
    # hip yaw link: motor housing just above the hip centre
    hy = _add_body(
        pelvis,
        f"{side}_hip_yaw_link",
        (0.0, sy * p.hip_offset_y, -p.hip_offset_z),
        p.hip_yaw_link_mass,
        _cylinder_inertia(p.hip_yaw_link_mass, r, 2 * r),
        (0.0, 0.0, r),
    )
    _add_hinge(hy, f"{side}_hip_yaw", _Z, p)
    _visual(hy, f"{side}_hip_yaw_vis", _GEOM.mjGEOM_CYLINDER, (r, r), (0, 0, r), _JOINT_RGBA)
    # hip roll link: housing around the hip centre
    box = (2 * r, 1.6 * r, 1.6 * r)
    hr = _add_body(
        hy,
        f"{side}_hip_roll_link",
        (0.0, 0.0, 0.0),
        p.hip_roll_link_mass,
        _box_inertia(p.hip_roll_link_mass, box),
        (0.0, 0.0, 0.0),
    )
    _add_hinge(hr, f"{side}_hip_roll", _X, p)
    _visual(hr, f"{side}_hip_roll_vis", _GEOM.mjGEOM_BOX, [x / 2 for x in box], rgba=_JOINT_RGBA)
    # thigh: centre of mass a bit above mid-length (motors near the hip)
    L, rt = p.thigh_length, p.thigh_radius
    th = _add_body(
        hr,
        f"{side}_thigh",
        (0.0, 0.0, 0.0),
        p.thigh_mass,
        _cylinder_inertia(p.thigh_mass, rt, L),
        (0.0, 0.0, -0.45 * L),
    )
    _add_hinge(th, f"{side}_hip_pitch", _Y, p)
    _visual(th, f"{side}_thigh_vis", _GEOM.mjGEOM_CAPSULE, (rt, L / 2 - rt), (0, 0, -L / 2))
    # shank
    L, rs = p.shank_length, p.shank_radius
    sh = _add_body(
        th,
        f"{side}_shank",
        (0.0, 0.0, -p.thigh_length),
        p.shank_mass,
        _cylinder_inertia(p.shank_mass, rs, L),
        (0.0, 0.0, -0.4 * L),
    )
    _add_hinge(sh, f"{side}_knee", _Y, p)
    _visual(sh, f"{side}_shank_vis", _GEOM.mjGEOM_CAPSULE, (rs, L / 2 - rs), (0, 0, -L / 2))
    # knee / upper-shank collision capsule: from the knee down to ~70 % of the shank
    half = 0.35 * L - rs
    _collision(sh, f"{side}_shank_col", _GEOM.mjGEOM_CAPSULE, (rs, half), (0, 0, -0.35 * L), p)
    _build_foot(sh, side, p)


def _build_foot(shank, side: str, p: HumanoidParams) -> None:
    """The foot body below ``shank``: ankle pitch then ankle roll, both at the body
    origin; the sole's four contact spheres and the F/T and sole sites."""
    ha = p.ankle_height
    xc = 0.5 * (p.foot_front - p.foot_back)  # sole centre, x
    flen = p.foot_front + p.foot_back
    ft = _add_body(
        shank,
        f"{side}_foot",
        (0.0, 0.0, -p.shank_length),
        p.foot_mass,
        _box_inertia(p.foot_mass, (flen, p.foot_width, ha)),
        (xc, 0.0, -0.6 * ha),
    )
    _add_hinge(ft, f"{side}_ankle_pitch", _Y, p)
    _add_hinge(ft, f"{side}_ankle_roll", _X, p)
    t = p.foot_thickness
    _visual(
        ft,
        f"{side}_foot_vis",
        _GEOM.mjGEOM_BOX,
        (flen / 2, p.foot_width / 2, t / 2),
        (xc, 0.0, -ha + t / 2),
        _FOOT_RGBA,
    )
    _visual(
        ft,
        f"{side}_ankle_vis",
        _GEOM.mjGEOM_CYLINDER,
        (0.035, (ha - t) / 2),
        (0.0, 0.0, -(ha - t) / 2),
        _JOINT_RGBA,
    )
    rc = p.contact_sphere_radius
    corners = {
        "toe_l": (p.foot_front, p.foot_width / 2),
        "toe_r": (p.foot_front, -p.foot_width / 2),
        "heel_l": (-p.foot_back, p.foot_width / 2),
        "heel_r": (-p.foot_back, -p.foot_width / 2),
    }
    for corner in CONTACT_CORNERS:
        cx, cy = corners[corner]
        ft.add_geom(
            name=f"{side}_{corner}",
            type=_GEOM.mjGEOM_SPHERE,
            size=[rc, 0.0, 0.0],
            pos=[_r6(cx), _r6(cy), _r6(-ha + rc)],
            contype=FOOT_CONTYPE,
            conaffinity=0,
            condim=3,
            group=GROUP_FOOT,
            friction=_friction(p.foot_friction, p),
            rgba=[0.9, 0.5, 0.1, 1.0],
        )
    ft.add_site(name=f"{side}_ft", pos=[0.0, 0.0, _r6(-p.ft_site_depth)], size=[0.015, 0, 0])
    ft.add_site(name=f"{side}_sole", pos=[_r6(xc), 0.0, _r6(-ha)], size=[0.01, 0, 0])


def _build_arm(torso, side: str, p: HumanoidParams) -> None:
    sy = 1.0 if side == "left" else -1.0
    ra = p.upper_arm_radius
    sp = _add_body(
        torso,
        f"{side}_shoulder_pitch_link",
        (0.0, sy * p.shoulder_offset_y, p.shoulder_height),
        p.shoulder_pitch_link_mass,
        _sphere_inertia(p.shoulder_pitch_link_mass, 1.2 * ra),
        (0.0, 0.0, 0.0),
    )
    _add_hinge(sp, f"{side}_shoulder_pitch", _Y, p)
    _visual(sp, f"{side}_shoulder_vis", _GEOM.mjGEOM_SPHERE, (1.2 * ra,), rgba=_JOINT_RGBA)
    sr = _add_body(
        sp,
        f"{side}_shoulder_roll_link",
        (0.0, 0.0, 0.0),
        p.shoulder_roll_link_mass,
        _cylinder_inertia(p.shoulder_roll_link_mass, ra, 2 * ra),
        (0.0, 0.0, -ra),
    )
    _add_hinge(sr, f"{side}_shoulder_roll", _X, p)
    L = p.upper_arm_length
    ua = _add_body(
        sr,
        f"{side}_upper_arm",
        (0.0, 0.0, 0.0),
        p.upper_arm_mass,
        _cylinder_inertia(p.upper_arm_mass, ra, L),
        (0.0, 0.0, -0.5 * L),
    )
    _add_hinge(ua, f"{side}_shoulder_yaw", _Z, p)
    _visual(ua, f"{side}_upper_arm_vis", _GEOM.mjGEOM_CAPSULE, (ra, L / 2 - ra), (0, 0, -L / 2))
    L, rf = p.forearm_length, p.forearm_radius
    fa = _add_body(
        ua,
        f"{side}_forearm",
        (0.0, 0.0, -p.upper_arm_length),
        p.forearm_mass,
        _cylinder_inertia(p.forearm_mass, rf, L),
        (0.0, 0.0, -0.55 * L),
    )
    _add_hinge(fa, f"{side}_elbow", _Y, p)
    _visual(fa, f"{side}_forearm_vis", _GEOM.mjGEOM_CAPSULE, (rf, L / 2 - rf), (0, 0, -L / 2))
    _visual(fa, f"{side}_hand_vis", _GEOM.mjGEOM_SPHERE, (p.hand_radius,), (0, 0, -L))
    _collision(fa, f"{side}_hand_col", _GEOM.mjGEOM_SPHERE, (p.hand_radius,), (0, 0, -L), p)


def _set_options(spec: mujoco.MjSpec, p: HumanoidParams) -> None:
    """Physics options (integrator, cone, solver caps) and the offscreen buffer size."""
    opt = spec.option
    opt.timestep = _r6(p.timestep)
    opt.gravity = [0.0, 0.0, -9.81]
    # Euler: semi-implicit, and MuJoCo (and MJX) integrate joint damping implicitly in
    # it, so damping + armature are unconditionally stable. With pure torque motors there
    # is no velocity-dependent actuator force, so implicitfast would add nothing but cost.
    opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    # MJX loops the solver up to these caps in every batched step, and under vmap the
    # batch waits for its slowest rollout, so the cost grows with them. Newton converges
    # in a few iterations on this problem (<= 8 contacts, warm-started at 2 kHz): MuJoCo C
    # needs 1 on 91-94 % of a walk's steps, and MJX's accelerations with caps 4/4 are
    # within 0.5 % of those with 8/8 (benchmarks/solver_caps_check.py). 4/4 ran the loop
    # 1.15x faster than 8/8 on an H100 with Table II's verdicts kept; a sweep's [physics]
    # sets other caps.
    opt.iterations = p.solver_iterations
    opt.ls_iterations = p.ls_iterations

    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960


def _add_world(spec: mujoco.MjSpec, p: HumanoidParams) -> None:
    """The floor with its checker material, the light and the tracking camera."""
    spec.add_texture(
        name="grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.2, 0.3, 0.4],
        rgb2=[0.3, 0.4, 0.5],
        width=512,
        height=512,
        mark=mujoco.mjtMark.mjMARK_EDGE,
        markrgb=[0.8, 0.8, 0.8],
    )
    mat = spec.add_material(name="grid", texrepeat=[8.0, 8.0], reflectance=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"

    wb = spec.worldbody
    wb.add_light(
        name="sun",
        pos=[0.0, -1.0, 4.0],
        dir=[0.0, 0.25, -1.0],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
    )
    wb.add_geom(
        name="floor",
        type=_GEOM.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],
        contype=0,
        conaffinity=FLOOR_CONAFFINITY,
        condim=3,
        friction=_friction(p.floor_friction, p),
        material="grid",
        group=0,
    )
    # side view, following the robot's centre of mass
    ang = math.radians(80.0)
    wb.add_camera(
        name="track",
        mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
        pos=[0.0, -3.0, 1.2],
        quat=[_r6(math.cos(ang / 2)), _r6(math.sin(ang / 2)), 0.0, 0.0],
    )


def _build_trunk(pelvis, p: HumanoidParams) -> None:
    """Waist (trunk yaw), torso (trunk pitch), head and both arms above the pelvis."""
    waist = _add_body(
        pelvis,
        "waist",
        (0.0, 0.0, p.waist_height),
        p.waist_mass,
        _cylinder_inertia(p.waist_mass, p.waist_radius, p.waist_length),
        (0.0, 0.0, 0.5 * p.waist_length),
    )
    _add_hinge(waist, "trunk_yaw", _Z, p)
    _visual(
        waist,
        "waist_vis",
        _GEOM.mjGEOM_CYLINDER,
        (p.waist_radius, 0.5 * p.waist_length),
        (0.0, 0.0, 0.5 * p.waist_length),
        _JOINT_RGBA,
    )
    tz = p.torso_size[2]
    torso = _add_body(
        waist,
        "torso",
        (0.0, 0.0, p.waist_length),
        p.torso_mass,
        _box_inertia(p.torso_mass, p.torso_size),
        (0.0, 0.0, 0.5 * tz),
    )
    _add_hinge(torso, "trunk_pitch", _Y, p)
    thalf = [x / 2 for x in p.torso_size]
    _visual(torso, "torso_vis", _GEOM.mjGEOM_BOX, thalf, (0.0, 0.0, 0.5 * tz))
    _collision(torso, "torso_col", _GEOM.mjGEOM_BOX, thalf, (0.0, 0.0, 0.5 * tz), p)
    hz = p.neck_length + p.head_radius
    head = _add_body(
        torso,
        "head",
        (0.0, 0.0, tz),
        p.head_mass,
        _sphere_inertia(p.head_mass, p.head_radius),
        (0.0, 0.0, hz),
    )
    _visual(head, "head_vis", _GEOM.mjGEOM_SPHERE, (p.head_radius,), (0.0, 0.0, hz))
    _collision(head, "head_col", _GEOM.mjGEOM_SPHERE, (p.head_radius,), (0.0, 0.0, hz), p)
    for side in SIDES:
        _build_arm(torso, side, p)


def _add_actuators_and_sensors(spec: mujoco.MjSpec, p: HumanoidParams) -> None:
    """One torque motor per hinge (gear 1) and a six-axis F/T sensor below each ankle."""
    for name in joint_names():
        tau = _r6(p.joint_params(name).torque_limit)
        act = spec.add_actuator(
            name=name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            ctrlrange=[-tau, tau],
        )
        act.set_to_motor()

    for side in SIDES:
        spec.add_sensor(
            name=f"{side}_ft_force",
            type=mujoco.mjtSensor.mjSENS_FORCE,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"{side}_ft",
        )
        spec.add_sensor(
            name=f"{side}_ft_torque",
            type=mujoco.mjtSensor.mjSENS_TORQUE,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"{side}_ft",
        )
    if p.impl == "warp":
        _add_corner_sensors(spec)


def corner_sensor_name(side: str, corner: str) -> str:
    return f"{side}_{corner}_contact"


def _add_corner_sensors(spec: mujoco.MjSpec) -> None:
    """A contact sensor per sole sphere, after the force/torque sensors (their addresses
    stay): its `CORNER_SENSOR_SLOTS` deepest contacts, each as (found, dist, pos, normal).

    MJX's Warp implementation keeps one contact buffer for a whole batch, which a
    rollout under vmap cannot pick its own contacts from; its sensor data is per rollout.
    `robot.corner_contact_sensors` reads these as `robot.corner_contact_mjx` reads a
    contact list.
    """
    F = mujoco.mjtConDataField
    fields = (F.mjCONDATA_FOUND, F.mjCONDATA_DIST, F.mjCONDATA_POS, F.mjCONDATA_NORMAL)
    dataspec = sum(1 << int(f) for f in fields)
    for side in SIDES:
        for corner in CONTACT_CORNERS:
            spec.add_sensor(
                name=corner_sensor_name(side, corner),
                type=mujoco.mjtSensor.mjSENS_CONTACT,
                objtype=mujoco.mjtObj.mjOBJ_GEOM,
                objname=f"{side}_{corner}",
                # intprm: data fields, reduction (1: the smallest distances first), slots
                intprm=[dataspec, 1, CORNER_SENSOR_SLOTS],
            )


def _build_unkeyed(p: HumanoidParams) -> mujoco.MjSpec:
    """The humanoid on its floor, without the `home` keyframe (`build_spec` adds it)."""
    spec = mujoco.MjSpec()
    spec.modelname = "mjx_landing_humanoid"
    spec.compiler.degree = False
    # Inertias are explicit on every body (simple box/cylinder/sphere shapes below);
    # geoms never contribute mass.
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.autolimits = True

    _set_options(spec, p)
    _add_world(spec, p)
    # --- pelvis (floating base) ---
    pelvis = _add_body(
        spec.worldbody,
        "pelvis",
        # qpos0 (all hinges zero) stands straight-legged with the soles on the floor
        (0.0, 0.0, p.hip_offset_z + p.thigh_length + p.shank_length + p.ankle_height),
        p.pelvis_mass,
        _box_inertia(p.pelvis_mass, p.pelvis_size),
        (0.0, 0.0, 0.0),
    )
    pelvis.add_freejoint(name="root")
    half = [x / 2 for x in p.pelvis_size]
    _visual(pelvis, "pelvis_vis", _GEOM.mjGEOM_BOX, half)
    _collision(pelvis, "pelvis_col", _GEOM.mjGEOM_BOX, half, (0.0, 0.0, 0.0), p)
    pelvis.add_site(name="imu", size=[0.01, 0, 0])

    for side in SIDES:
        _build_leg(pelvis, side, p)

    _build_trunk(pelvis, p)
    _add_actuators_and_sensors(spec, p)
    return spec


def _home_qpos(spec: mujoco.MjSpec, p: HumanoidParams) -> np.ndarray:
    """`home` qpos: joint angles from `home_joint_angles`, pelvis height by kinematics.

    The pelvis height is chosen on the 6-significant-digit grid that the XML keeps, just
    below the height at which the lowest sphere bottoms touch z = 0, so every sole sphere
    penetrates the floor by a tiny amount in (0, 1e-6] m (a definite contact, no visible
    overlap).
    """
    m = spec.compile()
    d = mujoco.MjData(m)
    qpos = np.zeros(m.nq)
    qpos[3] = 1.0
    for name, value in home_joint_angles(p).items():
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        qpos[m.jnt_qposadr[j]] = value
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    gids = [
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_{c}")
        for s in SIDES
        for c in CONTACT_CORNERS
    ]
    bottoms = d.geom_xpos[gids, 2] - m.geom_size[gids, 0]
    if np.ptp(bottoms) > 1e-9:
        raise ValueError("home pose does not put the soles flat (internal error)")
    z0 = -float(bottoms.min())  # pelvis height that puts the sphere bottoms at z = 0
    step = 10.0 ** (math.floor(math.log10(z0)) - 5)  # resolution of 6 significant digits
    z = _r6((math.ceil(z0 / step - 1e-9) - 1) * step)
    qpos[2] = z
    return qpos


def build_spec(params: HumanoidParams = HumanoidParams()) -> mujoco.MjSpec:
    """The humanoid standing on a flat floor, with the keyframe `home`, as an MjSpec."""
    spec = _build_unkeyed(params)
    qpos = _home_qpos(spec, params)
    spec.add_key(name=HOME_KEY, qpos=qpos.tolist(), qvel=[0.0] * 28, ctrl=[0.0] * 22)
    return spec


def build_model(params: HumanoidParams = HumanoidParams()) -> mujoco.MjModel:
    """The compiled `build_spec(params)`."""
    return build_spec(params).compile()


def to_xml(params: HumanoidParams = HumanoidParams()) -> str:
    """MJCF text of `build_spec(params)` (what `models/humanoid.xml` holds)."""
    return build_spec(params).to_xml()


def write_xml(
    path: str | Path = DEFAULT_XML_PATH, params: HumanoidParams = HumanoidParams()
) -> Path:
    """Write `to_xml(params)` to `path` (default: the committed `models/humanoid.xml`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(to_xml(params))
    return path


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """Load the humanoid from XML (default: the committed `models/humanoid.xml`).

    Falls back to `build_model()` when no path is given and the default file does not
    exist (an installed wheel without the repository checkout).
    """
    if path is None:
        if not DEFAULT_XML_PATH.exists():
            return build_model()
        path = DEFAULT_XML_PATH
    return mujoco.MjModel.from_xml_path(str(path))


if __name__ == "__main__":
    print(f"wrote {write_xml()}")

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
from dataclasses import dataclass, fields
from pathlib import Path

import mujoco
import numpy as np

from mjx_landing.config import paths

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
    "home_joint_angles",
    "joint_names",
    "load_model",
    "to_xml",
    "write_xml",
]

SIDES = ("left", "right")
LEG_JOINTS = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
TRUNK_JOINTS = ("trunk_yaw", "trunk_pitch")
ARM_JOINTS = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow")
# Sole corners, named in the foot frame: toe = front (+x), heel = back (-x);
# l = +y edge of the foot, r = -y edge (for either foot).
CONTACT_CORNERS = ("toe_l", "toe_r", "heel_l", "heel_r")
HOME_KEY = "home"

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

_SIGNED_JOINTS = ("hip_yaw", "hip_roll", "ankle_roll", "shoulder_roll", "shoulder_yaw")
"""Roll and yaw joints, whose axis flips under the left/right mirror (y -> -y)."""


def _r6(x: float) -> float:
    """`x` rounded to the 6 significant digits that `MjSpec.to_xml` writes.

    Every computed number put into the spec goes through this, so the model compiled from
    the spec and the one loaded from the written XML are identical to the last bit.
    """
    return float(f"{float(x):.6g}")


def _home_angles(params: HumanoidParams) -> dict[str, float]:
    a = 0.5 * params.home_knee
    q = dict.fromkeys(joint_names(), 0.0)
    for s, sign in zip(SIDES, (1.0, -1.0), strict=True):
        q[f"{s}_hip_pitch"] = -a
        q[f"{s}_knee"] = params.home_knee
        q[f"{s}_ankle_pitch"] = -a
        q[f"{s}_shoulder_pitch"] = params.home_shoulder_pitch
        q[f"{s}_shoulder_roll"] = sign * params.home_shoulder_roll
        q[f"{s}_elbow"] = params.home_elbow
    return q


@dataclass(frozen=True)
class JointParams:
    """One hinge type (applied to both sides where the joint is paired)."""

    range: tuple[float, float]
    """rad, (lower, upper) joint limit; for roll/yaw joints the left side's."""
    torque_limit: float
    """N m, motor torque limit, also the actuator's ctrlrange (+-)."""
    armature: float
    """kg m^2, reflected rotor inertia of the geared motor."""
    damping: float
    """N m s/rad, viscous joint damping."""

    def __post_init__(self) -> None:
        lo, hi = self.range
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(
                f"joint range {self.range} must be two finite numbers with lower < upper (rad)"
            )
        if not self.torque_limit > 0:
            raise ValueError(f"torque_limit {self.torque_limit} must be positive (N m)")
        if not self.armature >= 0:
            raise ValueError(f"armature {self.armature} must be >= 0 (kg m^2)")
        if not self.damping >= 0:
            raise ValueError(f"damping {self.damping} must be >= 0 (N m s/rad)")


def _jp(lo: float, hi: float, tau: float, arm: float, damp: float) -> JointParams:
    return JointParams(range=(lo, hi), torque_limit=tau, armature=arm, damping=damp)


@dataclass(frozen=True)
class HumanoidParams:
    """Every number of the humanoid: SI units (m, kg, rad, s, N m)."""

    # --- masses (defaults sum to 26.2 + 2 x 14.5 + 2 x 6.0 = 67.2 kg) ---
    pelvis_mass: float = 7.0
    """kg, pelvis (floating base)."""
    waist_mass: float = 1.2
    """kg, waist link between the trunk yaw and trunk pitch joints."""
    torso_mass: float = 14.0
    """kg, torso (chest)."""
    head_mass: float = 4.0
    """kg, head (rigidly attached to the torso)."""
    hip_yaw_link_mass: float = 1.0
    """kg, link between hip yaw and hip roll, per leg."""
    hip_roll_link_mass: float = 1.5
    """kg, link between hip roll and hip pitch, per leg."""
    thigh_mass: float = 6.0
    """kg, thigh, per leg."""
    shank_mass: float = 4.0
    """kg, shank, per leg."""
    foot_mass: float = 2.0
    """kg, foot (everything below the ankle, incl. the F/T sensor), per leg."""
    shoulder_pitch_link_mass: float = 0.5
    """kg, link between shoulder pitch and shoulder roll, per arm."""
    shoulder_roll_link_mass: float = 0.5
    """kg, link between shoulder roll and shoulder yaw, per arm."""
    upper_arm_mass: float = 2.5
    """kg, upper arm, per arm."""
    forearm_mass: float = 2.5
    """kg, forearm with hand, per arm."""

    # --- dimensions ---
    pelvis_size: tuple[float, float, float] = (0.16, 0.26, 0.14)
    """m, pelvis box (x depth, y width, z height), centred on the pelvis origin."""
    hip_offset_y: float = 0.09
    """m, lateral offset of each hip joint centre from the pelvis origin."""
    hip_offset_z: float = 0.08
    """m, hip joint centre below the pelvis origin (the three hip axes intersect there)."""
    hip_link_radius: float = 0.05
    """m, radius of the hip yaw/roll link shapes (inertia and visual)."""
    thigh_length: float = 0.35
    """m, hip centre to knee axis."""
    thigh_radius: float = 0.06
    """m, thigh cylinder radius."""
    shank_length: float = 0.35
    """m, knee axis to ankle centre."""
    shank_radius: float = 0.05
    """m, shank cylinder radius."""
    ankle_height: float = 0.08
    """m, ankle centre (both ankle axes) above the sole plane."""
    foot_front: float = 0.14
    """m, sole extends this far forward (+x) of the ankle axis."""
    foot_back: float = 0.08
    """m, sole extends this far back (-x) of the ankle axis."""
    foot_width: float = 0.12
    """m, sole width (y)."""
    foot_thickness: float = 0.03
    """m, thickness of the visual sole plate."""
    contact_sphere_radius: float = 0.01
    """m, radius of the four sole-corner contact spheres (centred over the corners)."""
    ft_site_depth: float = 0.03
    """m, F/T sensor site below the ankle centre (between ankle and sole)."""
    waist_height: float = 0.07
    """m, trunk yaw axis above the pelvis origin."""
    waist_length: float = 0.03
    """m, trunk pitch axis above the trunk yaw axis."""
    waist_radius: float = 0.06
    """m, waist cylinder radius."""
    torso_size: tuple[float, float, float] = (0.18, 0.30, 0.38)
    """m, torso box (x, y, z); its bottom is at the trunk pitch axis."""
    head_radius: float = 0.09
    """m, head sphere radius."""
    neck_length: float = 0.03
    """m, gap between the torso top and the bottom of the head sphere."""
    shoulder_offset_y: float = 0.20
    """m, lateral offset of each shoulder joint centre from the torso axis."""
    shoulder_height: float = 0.33
    """m, shoulder joint centre above the trunk pitch axis."""
    upper_arm_length: float = 0.25
    """m, shoulder centre to elbow axis."""
    upper_arm_radius: float = 0.04
    """m, upper arm cylinder radius."""
    forearm_length: float = 0.25
    """m, elbow axis to hand centre."""
    forearm_radius: float = 0.035
    """m, forearm cylinder radius."""
    hand_radius: float = 0.04
    """m, hand sphere radius (collision and visual)."""

    # --- joints: range (rad; left side for roll/yaw), torque limit (N m),
    #     armature (kg m^2), damping (N m s/rad) ---
    hip_yaw: JointParams = _jp(-0.5, 0.8, 150.0, 0.05, 1.0)
    """Hip yaw (+z)."""
    hip_roll: JointParams = _jp(-0.4, 0.8, 300.0, 0.1, 1.0)
    """Hip roll (+x); left range, positive = abduction."""
    hip_pitch: JointParams = _jp(-2.0, 0.6, 300.0, 0.1, 1.0)
    """Hip pitch (+y); negative = flexion (thigh forward)."""
    knee: JointParams = _jp(0.0, 2.4, 300.0, 0.1, 1.0)
    """Knee (+y); positive = flexion (foot goes behind)."""
    ankle_pitch: JointParams = _jp(-1.0, 0.8, 200.0, 0.05, 1.0)
    """Ankle pitch (+y); positive = toe down (plantarflexion)."""
    ankle_roll: JointParams = _jp(-0.5, 0.5, 150.0, 0.05, 1.0)
    """Ankle roll (+x, distal to ankle pitch); positive lifts the foot's +y edge."""
    trunk_yaw: JointParams = _jp(-0.8, 0.8, 200.0, 0.1, 1.0)
    """Trunk yaw (+z)."""
    trunk_pitch: JointParams = _jp(-0.3, 0.8, 200.0, 0.1, 1.0)
    """Trunk pitch (+y); positive = lean forward."""
    shoulder_pitch: JointParams = _jp(-3.0, 1.0, 80.0, 0.02, 0.5)
    """Shoulder pitch (+y); negative = raise the arm forward."""
    shoulder_roll: JointParams = _jp(-0.3, 2.5, 80.0, 0.02, 0.5)
    """Shoulder roll (+x); left range, positive = abduction."""
    shoulder_yaw: JointParams = _jp(-1.5, 1.5, 80.0, 0.02, 0.5)
    """Shoulder yaw (+z, along the upper arm)."""
    elbow: JointParams = _jp(-2.4, 0.0, 60.0, 0.02, 0.5)
    """Elbow (+y); negative = flexion."""

    # --- contact ---
    foot_friction: float = 1.0
    """-, sliding friction coefficient of the foot spheres (MuJoCo takes the max of a pair)."""
    floor_friction: float = 1.0
    """-, sliding friction coefficient of the floor."""
    body_friction: float = 1.0
    """-, sliding friction coefficient of the non-foot collision geoms."""
    body_contacts: bool = False
    """Whether the non-foot collision geoms make contacts with the floor. Off by default:
    a rollout ends at the first touch of one (failure ``body_contact``), which
    `robot.body_ground_gap` detects from the geoms' poses alone, so their contacts would
    only add 15 always-present constraint slots (nefc 114 -> 86) to every physics step.
    Turn on to watch a fall land physically (the viewer, renders after a failure)."""
    torsional_friction: float = 0.005
    """m, torsional friction of all collision geoms (irrelevant with condim 3)."""
    rolling_friction: float = 0.0001
    """m, rolling friction of all collision geoms (irrelevant with condim 3)."""

    # --- simulation options ---
    timestep: float = 0.0005
    """s, physics step (2 kHz, as in the paper)."""
    solver_iterations: int = 4
    """-, max Newton iterations of the constraint solver (8 before engine version 2)."""
    ls_iterations: int = 4
    """-, max line-search iterations per Newton iteration (8 before engine version 2)."""

    # --- home keyframe ---
    home_knee: float = 0.7
    """rad, knee flexion at `home`; hip pitch = ankle pitch = -home_knee / 2."""
    home_shoulder_pitch: float = 0.0
    """rad, shoulder pitch at `home`."""
    home_shoulder_roll: float = 0.1
    """rad, shoulder abduction at `home` (left value; the right side is mirrored)."""
    home_elbow: float = -0.3
    """rad, elbow at `home` (slightly flexed)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.endswith("_mass") and not (isinstance(v, int | float) and v > 0):
                raise ValueError(f"{f.name} = {v!r} must be a positive mass in kg")
        sizes = ("pelvis_size", "torso_size")
        for name in sizes:
            v = getattr(self, name)
            if len(v) != 3 or not all(x > 0 for x in v):
                raise ValueError(f"{name} = {v!r} must be three positive lengths in m")
        positive = (
            "hip_offset_y",
            "hip_link_radius",
            "thigh_length",
            "thigh_radius",
            "shank_length",
            "shank_radius",
            "ankle_height",
            "foot_front",
            "foot_back",
            "foot_width",
            "foot_thickness",
            "contact_sphere_radius",
            "ft_site_depth",
            "waist_height",
            "waist_length",
            "waist_radius",
            "head_radius",
            "shoulder_offset_y",
            "shoulder_height",
            "upper_arm_length",
            "upper_arm_radius",
            "forearm_length",
            "forearm_radius",
            "hand_radius",
            "foot_friction",
            "floor_friction",
            "body_friction",
            "timestep",
        )
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v!r} must be a positive finite number")
        for name in ("hip_offset_z", "neck_length", "torsional_friction", "rolling_friction"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} = {getattr(self, name)!r} must be >= 0")
        for name in ("solver_iterations", "ls_iterations"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"{name} = {v!r} must be an integer >= 1")
        for name in LEG_JOINTS + TRUNK_JOINTS + ARM_JOINTS:
            if not isinstance(getattr(self, name), JointParams):
                raise ValueError(f"{name} must be a JointParams(range, torque_limit, ...)")
        if self.contact_sphere_radius >= min(self.ankle_height, self.foot_width / 2):
            raise ValueError(
                "contact_sphere_radius must be smaller than ankle_height and foot_width / 2"
            )
        if self.ft_site_depth >= self.ankle_height:
            raise ValueError("ft_site_depth must be less than ankle_height (site above the sole)")
        if self.foot_width / 2 >= self.hip_offset_y:
            raise ValueError(
                "foot_width / 2 must be less than hip_offset_y, or the feet overlap at home"
            )
        if self.shoulder_offset_y <= self.upper_arm_radius:
            raise ValueError("shoulder_offset_y must exceed upper_arm_radius")
        for name, value in _home_angles(self).items():
            jp = self.joint_params(name)
            lo, hi = _side_range(name, jp.range)
            if not lo <= value <= hi:
                raise ValueError(
                    f"home angle of {name} ({value:.3f} rad) is outside its range "
                    f"[{lo}, {hi}]: change the home_* fields or the joint range"
                )

    def joint_params(self, joint: str) -> JointParams:
        """The `JointParams` of a hinge, by full name (`left_knee`) or type (`knee`)."""
        base = joint.removeprefix("left_").removeprefix("right_")
        if base not in LEG_JOINTS + TRUNK_JOINTS + ARM_JOINTS:
            raise ValueError(f"unknown joint {joint!r}; expected one of {joint_names()}")
        return getattr(self, base)

    @property
    def total_mass(self) -> float:
        """kg, total robot mass."""
        upper = self.pelvis_mass + self.waist_mass + self.torso_mass + self.head_mass
        return upper + 2 * self.leg_mass + 2 * self.arm_mass

    @property
    def leg_mass(self) -> float:
        """kg, one leg (hip yaw link down to the foot)."""
        return (
            self.hip_yaw_link_mass
            + self.hip_roll_link_mass
            + self.thigh_mass
            + self.shank_mass
            + self.foot_mass
        )

    @property
    def arm_mass(self) -> float:
        """kg, one arm (shoulder pitch link down to the hand)."""
        return (
            self.shoulder_pitch_link_mass
            + self.shoulder_roll_link_mass
            + self.upper_arm_mass
            + self.forearm_mass
        )


def joint_names() -> list[str]:
    """The 22 hinge names in qpos (and qvel, actuator) order."""
    legs = [f"{s}_{j}" for s in SIDES for j in LEG_JOINTS]
    arms = [f"{s}_{j}" for s in SIDES for j in ARM_JOINTS]
    return legs + list(TRUNK_JOINTS) + arms


def _side_range(joint: str, rng: tuple[float, float]) -> tuple[float, float]:
    """Joint range for a full joint name: roll/yaw ranges mirrored on the right side."""
    lo, hi = rng
    base = joint.removeprefix("left_").removeprefix("right_")
    if joint.startswith("right_") and base in _SIGNED_JOINTS:
        return (-hi, -lo)
    return (lo, hi)


def home_joint_angles(params: HumanoidParams = HumanoidParams()) -> dict[str, float]:
    """Hinge angles of the `home` keyframe (rad), by joint name, in qpos order.

    Bent knees with level feet: hip pitch = ankle pitch = -knee / 2, so each ankle is
    straight below its hip and each sole is parallel to the floor; arms hang slightly
    abducted with the elbows a little flexed.
    """
    return _home_angles(params)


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
    lo, hi = _side_range(name, jp.range)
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
    # foot: ankle pitch then ankle roll, both at the body origin
    ha = p.ankle_height
    xc = 0.5 * (p.foot_front - p.foot_back)  # sole centre, x
    flen = p.foot_front + p.foot_back
    ft = _add_body(
        sh,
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


def _build_unkeyed(p: HumanoidParams) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.modelname = "mjx_landing_humanoid"
    spec.compiler.degree = False
    # Inertias are explicit on every body (simple box/cylinder/sphere shapes below);
    # geoms never contribute mass.
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.autolimits = True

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

    # --- pelvis (floating base) ---
    pelvis = _add_body(
        wb,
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

    # --- trunk ---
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

    # --- actuators: one torque motor per hinge, gear 1 ---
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

    # --- sensors: six-axis F/T below each ankle ---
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

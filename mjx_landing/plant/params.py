"""Parameters of the humanoid (section V): dimensions, masses, joints, physics settings.

`HumanoidParams` holds every number the model builder (`mjx_landing.plant.model`) uses,
checked on construction; `home_joint_angles` is the bent-knee stance of the ``home``
keyframe. Joint sign conventions are in `mjx_landing.plant.model`'s docstring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

__all__ = [
    "ARM_JOINTS",
    "CONTACT_CORNERS",
    "HOME_KEY",
    "CORNER_SENSOR_SLOTS",
    "PHYSICS_FIELDS",
    "PHYSICS_IMPLS",
    "HumanoidParams",
    "JointParams",
    "LEG_JOINTS",
    "SIDES",
    "TRUNK_JOINTS",
    "home_joint_angles",
    "joint_names",
    "side_range",
]

# The physics settings a sweep may change: MJX's constraint-solver caps. Anything else of
# the robot model (masses, friction, timestep) would change the experiment itself.
PHYSICS_FIELDS = ("solver_iterations", "ls_iterations", "impl")
PHYSICS_IMPLS = ("jax", "warp")  # MJX implementations (`sim.physics`)
CORNER_SENSOR_SLOTS = 4  # contacts each sole sphere's contact sensor reports (impl warp)

SIDES = ("left", "right")
LEG_JOINTS = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
TRUNK_JOINTS = ("trunk_yaw", "trunk_pitch")
ARM_JOINTS = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow")
# Sole corners, named in the foot frame: toe = front (+x), heel = back (-x);
# l = +y edge of the foot, r = -y edge (for either foot).
CONTACT_CORNERS = ("toe_l", "toe_r", "heel_l", "heel_r")
HOME_KEY = "home"

_SIGNED_JOINTS = ("hip_yaw", "hip_roll", "ankle_roll", "shoulder_roll", "shoulder_yaw")
"""Roll and yaw joints, whose axis flips under the left/right mirror (y -> -y)."""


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
    """-, max Newton iterations of the constraint solver (engine version 1: 8)."""
    ls_iterations: int = 4
    """-, max line-search iterations per Newton iteration (engine version 1: 8)."""
    impl: str = "jax"
    """MJX implementation that steps the model: "jax" or "warp" (MuJoCo Warp, `sim.physics`).
    A "warp" model has a contact sensor on each sole sphere (what its controller reads
    the sole contacts from); the dynamics are the same."""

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
        if self.impl not in PHYSICS_IMPLS:
            raise ValueError(f"impl = {self.impl!r} must be one of {', '.join(PHYSICS_IMPLS)}")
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
            lo, hi = side_range(name, jp.range)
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


def side_range(joint: str, rng: tuple[float, float]) -> tuple[float, float]:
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

"""What the controller knows about the robot, measured from MJX or from MuJoCo C.

Names are resolved to indices once, outside jit (`RobotIndex.from_model`). Each control
tick the physics state is reduced to a `RobotState`: mass matrix, bias forces, the
Jacobians of eq. (1)-(4) and their time derivatives, CoM and centroidal momentum, and
the force/torque sensor readings. `measure_mjx` builds it inside jit from MJX data;
`measure_mujoco` builds the same thing from MuJoCo C in float64, so the one controller
runs on both paths and the two can be compared field by field.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import math as mjx_math
from mujoco.mjx._src import support as mjx_support

from mjx_landing.plant import model as model_lib

N_FEET = 2  # index 0 left, 1 right, everywhere
N_CORNERS = len(model_lib.CONTACT_CORNERS)
N_TRUNK = 2  # orientation-tracked bodies: pelvis, torso


@dataclass(frozen=True)
class RobotIndex:
    """Ids and constants of the humanoid, looked up by name once (outside jit)."""

    nq: int
    nv: int
    nu: int
    mass: float  # kg, total
    foot_mass: float  # kg, one foot body (what the ankle sensor does not see)
    foot_body: tuple[int, int]  # body ids of the left/right foot
    sole_site: tuple[int, int]  # site ids at the sole centres
    ft_site: tuple[int, int]  # site ids of the force/torque sensors
    ft_force_adr: tuple[int, int]  # sensordata address of each 3-axis force sensor
    ft_torque_adr: tuple[int, int]  # sensordata address of each 3-axis torque sensor
    corner_geom: np.ndarray  # (2, 4) geom ids of the sole contact spheres
    corner_radius: np.ndarray  # (2, 4) m sphere radii
    trunk_body: tuple[int, int]  # pelvis, torso body ids
    root_body: int  # the floating base (pelvis), whose subtree is the whole robot
    actuator_dof: np.ndarray  # (nu,) dof driven by each motor
    torque_limit: np.ndarray  # (nu,) N m
    joint_dof: np.ndarray  # (22,) dof address of each hinge, qvel index
    joint_qpos: np.ndarray  # (22,) qpos address of each hinge
    joint_range: np.ndarray  # (22, 2) rad
    q_home: np.ndarray  # (nq,) keyframe `home`
    foot_geoms: frozenset[int]  # geoms allowed to touch the ground
    floor_geom: int
    body_geoms: np.ndarray  # (k,) collision geoms of the robot that are not feet
    # (k, 3) m and (k,) m: a body geom's lowest point is its centre minus
    # sum_i |R[2, i]| body_geom_reach[i] minus body_geom_radius (`body_ground_gap`)
    body_geom_reach: np.ndarray
    body_geom_radius: np.ndarray
    floor_height: float  # m, z of the floor plane
    pelvis_height_home: float  # m, pelvis z at `home`
    sole_heel_offset: float  # m, sole centre to the heel contact line along foot x
    # (2, 4) sensordata address of each sole sphere's contact sensor (a Warp model's,
    # `model._add_corner_sensors`); empty (0, 4) when the model has none
    corner_sensor_adr: np.ndarray

    @staticmethod
    def from_model(m: mujoco.MjModel) -> RobotIndex:
        def oid(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(m, kind, name)
            if i < 0:
                raise ValueError(f"the model has no {kind.name[6:].lower()} named {name!r}")
            return int(i)

        body = lambda n: oid(mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        site = lambda n: oid(mujoco.mjtObj.mjOBJ_SITE, n)  # noqa: E731
        geom = lambda n: oid(mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
        sensor = lambda n: int(m.sensor_adr[oid(mujoco.mjtObj.mjOBJ_SENSOR, n)])  # noqa: E731
        sides = model_lib.SIDES
        corner_geom = np.array(
            [[geom(f"{s}_{c}") for c in model_lib.CONTACT_CORNERS] for s in sides]
        )
        joints = model_lib.joint_names()
        jid = [oid(mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
        key = oid(mujoco.mjtObj.mjOBJ_KEY, "home")
        floor = geom("floor")
        foot_geoms = frozenset(int(g) for g in corner_geom.ravel())
        # The robot's coarse collision geoms (group 3), whether or not they make contacts
        # (`HumanoidParams.body_contacts`): a fall is detected from their poses.
        body_geoms = np.array(
            [
                g
                for g in range(m.ngeom)
                if m.geom_group[g] == model_lib.GROUP_COLLISION
                and g not in foot_geoms
                and m.geom_bodyid[g] != 0
            ],
            dtype=np.int32,
        )
        reach, radius = _lowest_point_params(m, body_geoms)
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, key)
        mujoco.mj_kinematics(m, d)
        pelvis = body("pelvis")
        # Heel contact line: the heel spheres' x in the sole frame (negative, behind).
        sole0 = site(f"{sides[0]}_sole")
        heel = corner_geom[0, [model_lib.CONTACT_CORNERS.index("heel_l")]][0]
        rel = d.site_xmat[sole0].reshape(3, 3).T @ (d.geom_xpos[heel] - d.site_xpos[sole0])
        sensor_ids = [
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, model_lib.corner_sensor_name(s, c))
             for c in model_lib.CONTACT_CORNERS]
            for s in sides
        ]  # fmt: skip
        has_sensors = min(min(r) for r in sensor_ids) >= 0
        return RobotIndex(
            nq=m.nq,
            nv=m.nv,
            nu=m.nu,
            mass=float(m.body_mass.sum()),
            foot_mass=float(m.body_mass[body(f"{sides[0]}_foot")]),
            foot_body=tuple(body(f"{s}_foot") for s in sides),
            sole_site=tuple(site(f"{s}_sole") for s in sides),
            ft_site=tuple(site(f"{s}_ft") for s in sides),
            ft_force_adr=tuple(sensor(f"{s}_ft_force") for s in sides),
            ft_torque_adr=tuple(sensor(f"{s}_ft_torque") for s in sides),
            corner_geom=corner_geom,
            corner_radius=m.geom_size[corner_geom, 0].copy(),
            trunk_body=(pelvis, body("torso")),
            root_body=pelvis,
            actuator_dof=np.array([m.jnt_dofadr[m.actuator_trnid[a, 0]] for a in range(m.nu)]),
            torque_limit=np.abs(m.actuator_ctrlrange).max(axis=1).copy(),
            joint_dof=np.array([m.jnt_dofadr[j] for j in jid]),
            joint_qpos=np.array([m.jnt_qposadr[j] for j in jid]),
            joint_range=m.jnt_range[jid].copy(),
            q_home=m.key_qpos[key].copy(),
            foot_geoms=foot_geoms,
            floor_geom=floor,
            body_geoms=body_geoms,
            body_geom_reach=reach,
            body_geom_radius=radius,
            floor_height=float(m.geom_pos[floor, 2]),
            pelvis_height_home=float(d.xpos[pelvis, 2]),
            sole_heel_offset=float(-rel[0]),
            corner_sensor_adr=(
                np.array([[int(m.sensor_adr[i]) for i in r] for r in sensor_ids])
                if has_sensors
                else np.zeros((0, len(model_lib.CONTACT_CORNERS)), np.int64)
            ),
        )

    def __hash__(self) -> int:  # used as a static argument; identity is enough
        return id(self)

    def __eq__(self, other: object) -> bool:
        return self is other


def _lowest_point_params(m: mujoco.MjModel, geoms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per geom: half extents along its local axes (k, 3) and the radius (k,) that give its
    lowest point (see `body_ground_gap`). Boxes, capsules and spheres only."""
    G = mujoco.mjtGeom
    reach = np.zeros((len(geoms), 3))
    radius = np.zeros(len(geoms))
    for i, g in enumerate(geoms):
        t, size = m.geom_type[g], m.geom_size[g]
        if t == G.mjGEOM_BOX:
            reach[i] = size
        elif t == G.mjGEOM_CAPSULE:
            reach[i, 2], radius[i] = size[1], size[0]
        elif t == G.mjGEOM_SPHERE:
            radius[i] = size[0]
        else:
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g))
            raise ValueError(
                f"body collision geom {name!r} has type {G(t).name}: use a box, capsule or "
                "sphere (their lowest point is what detects a fall)"
            )
    return reach, radius


def body_ground_gap(idx: RobotIndex, geom_xpos, geom_xmat):
    """Height (m) of the lowest point of the robot's non-foot collision geoms above the
    floor plane; below 0 is a touch (numpy or JAX arrays: both paths call it).

    This is MuJoCo's own plane-box, plane-capsule and plane-sphere distance (the most
    penetrating corner, cap or sphere bottom), so it fires exactly when those contacts
    would have dist < 0, with no constraint rows for them in the physics step.
    """
    b = idx.body_geoms
    rz = geom_xmat[b].reshape(-1, 3, 3)[:, 2, :]  # world z of each local axis
    low = geom_xpos[b][:, 2] - (abs(rz) * idx.body_geom_reach).sum(-1) - idx.body_geom_radius
    return low.min() - idx.floor_height


def _floor_contact(idx: RobotIndex, geom_xpos, geom_xmat):
    if idx.body_geoms.size == 0:
        return np.bool_(False)
    return body_ground_gap(idx, geom_xpos, geom_xmat) < 0


class RobotState(NamedTuple):
    """The robot as the controller sees it at one control tick (world frame, SI units).

    Velocities of frames are [linear; angular]; Jacobians map qvel to them.
    """

    time: jax.Array  # () s
    qpos: jax.Array  # (nq,)
    qvel: jax.Array  # (nv,)
    M: jax.Array  # (nv, nv) joint-space inertia incl. armature
    h: jax.Array  # (nv,) qfrc_bias - qfrc_passive: what torques must cancel in eq. (1)
    com: jax.Array  # (3,) m
    com_vel: jax.Array  # (3,) m/s
    angmom: jax.Array  # (3,) kg m^2/s, centroidal angular momentum
    sole_pos: jax.Array  # (2, 3) sole-centre positions
    sole_rot: jax.Array  # (2, 3, 3) sole frames (columns: foot x, y, z in world)
    sole_vel: jax.Array  # (2, 6) sole-frame velocity [lin; ang]
    sole_jac: jax.Array  # (2, 6, nv)
    sole_jdot_qdot: jax.Array  # (2, 6) Jdot qdot, the bias acceleration of the sole frame
    corner_pos: jax.Array  # (2, 4, 3) sole contact points (bottom of each sphere)
    corner_jac: jax.Array  # (2, 4, 3, nv) translational Jacobians of the contact points
    trunk_rot: jax.Array  # (2, 3, 3) pelvis, torso orientation
    trunk_angvel: jax.Array  # (2, 3) rad/s
    trunk_jac: jax.Array  # (2, 3, nv) rotational Jacobians
    trunk_jdot_qdot: jax.Array  # (2, 3)
    ft_force: jax.Array  # (2, 3) N, force on the foot below the sensor, sensor frame
    ft_torque: jax.Array  # (2, 3) N m, sensor frame
    ft_pos: jax.Array  # (2, 3) sensor site positions
    ft_rot: jax.Array  # (2, 3, 3) sensor site frames
    floor_contact: jax.Array  # () bool, a non-foot geom touches the ground
    corner_contact: jax.Array  # (2, 4) bool, the contact sphere penetrates the ground
    # (2, 4, 3) m, where it touches (mean of its contacts' points; corner_pos if none):
    # the support polygon's vertices. Not the sphere bottom along the sole normal, which
    # is r sin(pitch) off the real contact point when the sole is pitched (heel roll).
    corner_contact_pos: jax.Array
    # (2, 3) unit ground normal under each foot: the mean normal of its sole spheres'
    # contacts, pointing up ((0, 0, 1) with none), the tile normal a tactile sole senses.
    ground_normal: jax.Array
    foot_com: jax.Array  # (2, 3) m, centre of mass of each foot body (below the sensor)
    # (2, 3) m/s^2, world frame: acceleration minus gravity of each foot's centre of mass
    # (what an accelerometer there reads), and (2, 3) N m, the rate of the foot's angular
    # momentum about it; from the last physics step, like the force/torque readings.
    foot_acc: jax.Array
    foot_angmom_rate: jax.Array


def _point_jac(m: mjx.Model, d: mjx.Data, point: jax.Array, body: int):
    jacp, jacr = mjx_support.jac(m, d, point, body)
    return jacp.T, jacr.T  # (3, nv) each


def _point_jac_dot(m: mjx.Model, d: mjx.Data, point: jax.Array, body: int):
    jdp, jdr = mjx_support.jac_dot(m, d, point, body)
    return jdp.T, jdr.T


# m: a sole corner touches when it penetrates the ground. MuJoCo C lists only contacts
# inside the (zero) margin while MJX lists every candidate pair, so any positive
# threshold would make the two paths disagree.
CORNER_CONTACT_DIST = 0.0


def _ground_normal(hit, normals, xp):
    """(2, 3) mean contact normal per foot, flipped to point up (a contact's normal runs
    from geom1 to geom2, so its sign depends on the pair's order); (0, 0, 1) where the
    foot touches nothing. hit (8, ncon) bool, normals (ncon, 3)."""
    up = normals * xp.where(normals[:, 2:3] < 0, -1.0, 1.0)
    per_foot = hit.reshape(2, hit.shape[0] // 2, hit.shape[-1]).any(axis=1)  # (2, ncon)
    s = (per_foot[..., None] * up[None]).sum(axis=1)
    norm = xp.sqrt((s * s).sum(axis=1, keepdims=True))
    z = xp.zeros_like(s) + xp.asarray([0.0, 0.0, 1.0], dtype=s.dtype)
    return xp.where(norm > 1e-9, s / xp.where(norm > 1e-9, norm, 1.0), z)


def corner_contact_mjx(idx: RobotIndex, c, corner_pos: jax.Array):
    """((2, 4) bool, (2, 4, 3) contact points, (2, 3) ground normals) of the sole spheres
    in the contact list `c` (an MJX data's ``_impl.contact``).

    Given the contacts a physics step used, it gives the ones its force/torque readings
    saw (see `rollout.make_tick`). `corner_pos` stands in for the point of a sphere that
    touches nothing.
    """
    g = jnp.asarray(idx.corner_geom).reshape(-1)
    near = c.dist < CORNER_CONTACT_DIST
    hit = ((c.geom1[None, :] == g[:, None]) | (c.geom2[None, :] == g[:, None])) & near[None]
    n = hit.sum(axis=1)
    mean = (hit[..., None] * c.pos[None]).sum(axis=1) / jnp.maximum(n, 1)[:, None]
    fallback = corner_pos.reshape(-1, 3)
    pos = jnp.where((n > 0)[:, None], mean, fallback)
    shape = idx.corner_geom.shape
    normal = _ground_normal(hit, c.frame[:, 0, :], jnp)
    return (n > 0).reshape(shape), pos.reshape(shape + (3,)), normal


# (found, dist, pos x3, normal x3) per contact slot of a sole sphere's contact sensor
_SENSOR_SLOT = 8


def corner_contact_sensors(idx: RobotIndex, sensordata, corner_pos: jax.Array):
    """`corner_contact_mjx` from the sole spheres' contact sensors (a Warp model's):
    the same contacts (those with dist < 0), points and normals, read from the sensor
    data of the physics step that found them (`sim.physics.readings`)."""
    k = model_lib.CORNER_SENSOR_SLOTS
    slots = jnp.stack([sensordata[a : a + k * _SENSOR_SLOT] for a in idx.corner_sensor_adr.ravel()])
    slots = slots.reshape(-1, k, _SENSOR_SLOT)  # (8 spheres, k slots, fields)
    # found is the number of matching contacts (all of them, not only the reported)
    filled = jnp.arange(k)[None, :] < slots[:, 0, 0][:, None]
    hit = filled & (slots[..., 1] < CORNER_CONTACT_DIST)  # (8, k)
    n = hit.sum(axis=1)
    mean = (hit[..., None] * slots[..., 2:5]).sum(axis=1) / jnp.maximum(n, 1)[:, None]
    pos = jnp.where((n > 0)[:, None], mean, corner_pos.reshape(-1, 3))
    shape = idx.corner_geom.shape
    # every slot as one contact of the list `_ground_normal` takes: (8, 8k) hits
    per_slot = (jnp.eye(hit.shape[0], dtype=bool)[:, :, None] & hit[None]).reshape(8, -1)
    normal = _ground_normal(per_slot, slots[..., 5:8].reshape(-1, 3), jnp)
    return (n > 0).reshape(shape), pos.reshape(shape + (3,)), normal


def _full_m_warp(m: mjx.Model, d: mjx.Data) -> jax.Array:
    """Dense mass matrix of Warp data: MuJoCo Warp keeps it in MuJoCo's sparse row layout
    (``M_rownnz``, ``M_colind``, lower triangle) whatever ``support.is_sparse`` says."""
    if d._impl.M.ndim == 2:  # a dense matrix (earlier MuJoCo Warp versions)
        return d._impl.M
    i = np.repeat(np.arange(m.nv), np.asarray(m.M_rownnz))
    mat = jnp.zeros((m.nv, m.nv), d._impl.M.dtype).at[i, np.asarray(m.M_colind)].set(d._impl.M)
    return mat + jnp.tril(mat, -1).T


def measure_mjx(m: mjx.Model, d: mjx.Data, idx: RobotIndex, contact=None) -> RobotState:
    """RobotState from MJX data after `fwd_position` and `fwd_velocity` (inside jit).

    The force/torque readings are those of the last completed physics step (MuJoCo
    computes them in the acceleration stage), a 0.5 ms sensor delay. ``contact``: the
    contact list the sole-corner contacts are read from (default: d's own, the collision
    of its current state); the rollout passes the last physics step's, which the
    force/torque readings saw. On a Warp model ``contact`` is that step's sensor data
    instead (`sim.physics.readings`): force/torque and sole contacts are read from it.
    """
    qvel = d.qvel
    M = _full_m_warp(m, d) if getattr(m, "impl", None) == mjx.Impl.WARP else mjx.full_m(m, d)
    h = d.qfrc_bias - d.qfrc_passive
    root = idx.root_body
    com = d.subtree_com[root]
    # Centroidal momentum: cinert and cvel are expressed about the root's subtree CoM,
    # so the sum of body momenta is the centroidal momentum [angular; linear].
    # (MJX 4.1 keeps cinert in the implementation's part of the data; earlier, public)
    cinert = getattr(d._impl, "cinert", None)
    cinert = d.cinert if cinert is None else cinert
    mom = jax.vmap(mjx_math.inert_mul)(cinert, d.cvel).sum(axis=0)
    com_vel = mom[3:] / idx.mass
    angmom = mom[:3]

    sole_pos = d.site_xpos[jnp.array(idx.sole_site)]
    sole_rot = d.site_xmat[jnp.array(idx.sole_site)].reshape(N_FEET, 3, 3)
    jac, jdq, corners, cjac = [], [], [], []
    for k in range(N_FEET):
        b = idx.foot_body[k]
        jp_, jr_ = _point_jac(m, d, sole_pos[k], b)
        jdp, jdr = _point_jac_dot(m, d, sole_pos[k], b)
        jac.append(jnp.concatenate([jp_, jr_]))
        jdq.append(jnp.concatenate([jdp, jdr]) @ qvel)
        cp = (
            d.geom_xpos[jnp.asarray(idx.corner_geom[k])]
            - jnp.asarray(idx.corner_radius[k])[:, None] * sole_rot[k][:, 2][None, :]
        )
        corners.append(cp)
        cjac.append(jax.vmap(lambda p, b=b: _point_jac(m, d, p, b)[0])(cp))
    sole_jac = jnp.stack(jac)
    tj, tjd = [], []
    for b in idx.trunk_body:
        _, jr_ = _point_jac(m, d, d.xpos[b], b)
        _, jdr = _point_jac_dot(m, d, d.xpos[b], b)
        tj.append(jr_)
        tjd.append(jdr @ qvel)
    trunk_jac = jnp.stack(tj)
    fa, ta = idx.ft_force_adr, idx.ft_torque_adr
    foot_acc, foot_ldot = _foot_dynamics_mjx(m, d, idx)
    if getattr(m, "impl", None) == mjx.Impl.WARP:
        # Warp zeroes the sensor data at the start of a step: the last step's readings
        # (force/torque and the sole contacts) come kept, as ``contact``.
        sd = d.sensordata if contact is None else contact
        corner_contact, corner_contact_pos, ground_normal = corner_contact_sensors(
            idx, sd, jnp.stack(corners)
        )
    else:
        sd = d.sensordata
        corner_contact, corner_contact_pos, ground_normal = corner_contact_mjx(
            idx, d._impl.contact if contact is None else contact, jnp.stack(corners)
        )
    return RobotState(
        time=d.time,
        qpos=d.qpos,
        qvel=qvel,
        M=M,
        h=h,
        com=com,
        com_vel=com_vel,
        angmom=angmom,
        sole_pos=sole_pos,
        sole_rot=sole_rot,
        sole_vel=sole_jac @ qvel,
        sole_jac=sole_jac,
        sole_jdot_qdot=jnp.stack(jdq),
        corner_pos=jnp.stack(corners),
        corner_jac=jnp.stack(cjac),
        trunk_rot=d.xmat[jnp.array(idx.trunk_body)].reshape(N_TRUNK, 3, 3),
        trunk_angvel=trunk_jac @ qvel,
        trunk_jac=trunk_jac,
        trunk_jdot_qdot=jnp.stack(tjd),
        ft_force=jnp.stack([sd[a : a + 3] for a in fa]),
        ft_torque=jnp.stack([sd[a : a + 3] for a in ta]),
        ft_pos=d.site_xpos[jnp.array(idx.ft_site)],
        ft_rot=d.site_xmat[jnp.array(idx.ft_site)].reshape(N_FEET, 3, 3),
        floor_contact=_floor_contact(idx, d.geom_xpos, d.geom_xmat),
        corner_contact=corner_contact,
        corner_contact_pos=corner_contact_pos,
        ground_normal=ground_normal,
        foot_com=d.xipos[jnp.array(idx.foot_body)],
        foot_acc=foot_acc,
        foot_angmom_rate=foot_ldot,
    )


def _foot_dynamics_mjx(m: mjx.Model, d: mjx.Data, idx: RobotIndex):
    """Each foot's centre-of-mass acceleration minus gravity and angular momentum rate.

    From `cacc` (spatial acceleration at the tree's subtree CoM, gravity included as a
    base acceleration, as MuJoCo's accelerometer reads it), which the acceleration stage
    of the last physics step left behind with the force/torque readings. The foot lies
    below the ankle sensor, so the ground carries its weight *and* its inertial force;
    at an impact the latter is tens of newtons (see `controller.zmp_from_wrenches`).
    """
    b = jnp.asarray(idx.foot_body)
    cacc = d._impl.cacc[b]
    cvel = d.cvel[b]
    diff = d.xipos[b] - d.subtree_com[jnp.asarray(m.body_rootid)[b]]
    w = cvel[:, :3]
    v = cvel[:, 3:] - jnp.cross(diff, w)
    acc = cacc[:, 3:] - jnp.cross(diff, cacc[:, :3]) + jnp.cross(w, v)
    R = d.ximat[b].reshape(N_FEET, 3, 3)
    inertia = jnp.asarray(m.body_inertia)[b]  # principal moments, in ximat's axes
    Iw = jnp.einsum("kij,kj,klj->kil", R, inertia, R)  # world-frame inertia
    ldot = jnp.einsum("kij,kj->ki", Iw, cacc[:, :3]) + jnp.cross(w, jnp.einsum("kij,kj->ki", Iw, w))
    return acc, ldot


def measure_mujoco(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex) -> RobotState:
    """The same RobotState from MuJoCo C in float64 (numpy arrays).

    Call after `mj_forward` (or `mj_fwdPosition` + `mj_fwdVelocity`); sensor values are
    whatever `d.sensordata` holds, as on the MJX path.
    """
    nv = m.nv
    M = np.zeros((nv, nv))
    mujoco.mj_fullM(m, d, M)
    mujoco.mj_subtreeVel(m, d)
    root = idx.root_body

    def jac_pair(point, body):
        jp_, jr_ = np.zeros((3, nv)), np.zeros((3, nv))
        mujoco.mj_jac(m, d, jp_, jr_, point, body)
        return jp_, jr_

    def jac_dot_pair(point, body):
        jp_, jr_ = np.zeros((3, nv)), np.zeros((3, nv))
        mujoco.mj_jacDot(m, d, jp_, jr_, point, body)
        return jp_, jr_

    sole_pos = d.site_xpos[list(idx.sole_site)].copy()
    sole_rot = d.site_xmat[list(idx.sole_site)].reshape(N_FEET, 3, 3).copy()
    jac, jdq, corners, cjac = [], [], [], []
    for k in range(N_FEET):
        b = idx.foot_body[k]
        jac.append(np.vstack(jac_pair(sole_pos[k], b)))
        jdq.append(np.vstack(jac_dot_pair(sole_pos[k], b)) @ d.qvel)
        cp = d.geom_xpos[idx.corner_geom[k]] - idx.corner_radius[k][:, None] * sole_rot[k][:, 2]
        corners.append(cp)
        cjac.append(np.stack([jac_pair(p, b)[0] for p in cp]))
    sole_jac = np.stack(jac)
    tj, tjd = [], []
    for b in idx.trunk_body:
        tj.append(jac_pair(d.xpos[b], b)[1])
        tjd.append(jac_dot_pair(d.xpos[b], b)[1] @ d.qvel)
    trunk_jac = np.stack(tj)
    sd = d.sensordata
    floor_contact = bool(_floor_contact(idx, d.geom_xpos, d.geom_xmat))
    corner_contact, corner_contact_pos, ground_normal = corner_contact_mujoco(
        idx, d, np.stack(corners)
    )
    foot_dyn = np.stack([_foot_dynamics_mujoco(m, d, b) for b in idx.foot_body])
    return RobotState(
        time=np.float64(d.time),
        qpos=d.qpos.copy(),
        qvel=d.qvel.copy(),
        M=M,
        h=d.qfrc_bias - d.qfrc_passive,
        com=d.subtree_com[root].copy(),
        com_vel=d.subtree_linvel[root].copy(),
        angmom=d.subtree_angmom[root].copy(),
        sole_pos=sole_pos,
        sole_rot=sole_rot,
        sole_vel=sole_jac @ d.qvel,
        sole_jac=sole_jac,
        sole_jdot_qdot=np.stack(jdq),
        corner_pos=np.stack(corners),
        corner_jac=np.stack(cjac),
        trunk_rot=d.xmat[list(idx.trunk_body)].reshape(N_TRUNK, 3, 3).copy(),
        trunk_angvel=trunk_jac @ d.qvel,
        trunk_jac=trunk_jac,
        trunk_jdot_qdot=np.stack(tjd),
        ft_force=np.stack([sd[a : a + 3] for a in idx.ft_force_adr]),
        ft_torque=np.stack([sd[a : a + 3] for a in idx.ft_torque_adr]),
        ft_pos=d.site_xpos[list(idx.ft_site)].copy(),
        ft_rot=d.site_xmat[list(idx.ft_site)].reshape(N_FEET, 3, 3).copy(),
        floor_contact=np.bool_(floor_contact),
        corner_contact=corner_contact,
        corner_contact_pos=corner_contact_pos,
        ground_normal=ground_normal,
        foot_com=d.xipos[list(idx.foot_body)].copy(),
        foot_acc=foot_dyn[:, 0],
        foot_angmom_rate=foot_dyn[:, 1],
    )


def corner_contact_mujoco(idx: RobotIndex, d: mujoco.MjData, corner_pos: np.ndarray):
    """`corner_contact_mjx` on MuJoCo C data."""
    con, n = d.contact, d.ncon
    g1, g2, dist, pts = con.geom1[:n], con.geom2[:n], con.dist[:n], con.pos[:n]
    cg = idx.corner_geom.reshape(-1)
    hit = ((g1[None, :] == cg[:, None]) | (g2[None, :] == cg[:, None])) & (
        dist < CORNER_CONTACT_DIST
    )[None]
    k = hit.sum(axis=1)
    mean = (hit[..., None] * pts[None]).sum(axis=1) / np.maximum(k, 1)[:, None]
    pos = np.where((k > 0)[:, None], mean, corner_pos.reshape(-1, 3))
    shape = idx.corner_geom.shape
    normal = _ground_normal(hit, con.frame[:n, :3].reshape(n, 3), np)
    return (k > 0).reshape(shape), pos.reshape(shape + (3,)), normal


def _foot_dynamics_mujoco(m: mujoco.MjModel, d: mujoco.MjData, body: int) -> np.ndarray:
    """`_foot_dynamics_mjx` for one body on MuJoCo C data: (2, 3) rows acceleration minus
    gravity of its centre of mass and its angular momentum rate, world frame (from
    `d.cacc`, the last acceleration stage, as MuJoCo's accelerometer reads it)."""
    acc, vel = np.zeros(6), np.zeros(6)
    mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_BODY, body, acc, 0)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, vel, 0)
    R = d.ximat[body].reshape(3, 3)
    Iw = R @ np.diag(m.body_inertia[body]) @ R.T
    w = vel[:3]
    return np.stack([acc[3:], Iw @ acc[:3] + np.cross(w, Iw @ w)])

"""The MuJoCo scene with a preset's tiles, and the batched MJX model that poses them.

Tiles are static world geoms with contype = conaffinity = 0 and explicit contact pairs
only with the four sole spheres of the foot whose lane they are on, because MJX's JAX
backend evaluates every candidate pair every step. Two MJX model numerics keep the step
cost near flat ground's (`add_tiles`): ``max_geom_pairs`` (`max_tile_pairs`) and
``max_contact_points`` (`contact_slots`).
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_landing.errors import InvalidConfig
from mjx_landing.plant.model import build_spec
from mjx_landing.plant.params import CONTACT_CORNERS, SIDES, HumanoidParams
from mjx_landing.plant.terrain.preset import TerrainPreset
from mjx_landing.plant.terrain.sampling import TerrainSample, TileLayout, tile_layout, tile_poses

__all__ = [
    "DEFAULT_PARAMS",
    "add_tiles",
    "allow_tile_motion",
    "batch_model",
    "build_terrain_model",
    "contact_slots",
    "max_tile_pairs",
    "tile_geom_ids",
]

DEFAULT_PARAMS = HumanoidParams()
"""The humanoid's parameters where a caller gives none."""


def _tile_rbound(layout: TileLayout) -> float:
    return float(np.linalg.norm(layout.half_size, axis=1).max(initial=0.0))


def max_tile_pairs(layout: TileLayout, preset: TerrainPreset, sphere_radius: float) -> int:
    """Sphere-tile pairs MJX must test per step so that no touching pair is left out.

    MJX's ``max_geom_pairs`` keeps the pairs with the smallest bounding-sphere gap
    ``|c_sphere - c_tile| - (r + R)``. A touching pair has a gap <= 0, and a sphere can
    have a gap <= 0 with two tiles only if their centres are within 2 (r + R) (plus the
    centre shift a tilt causes). So 4 spheres x (most same-lane tiles in such a window)
    per foot, summed over the feet, is enough.
    """
    if layout.center.shape[0] == 0:
        return 0
    big_r = _tile_rbound(layout)
    tilt = math.radians(preset.tilt_range_deg[1]) if preset.kind == "tiles" else 0.0
    shift = math.sqrt(2.0) * float(layout.half_size[:, 2].max()) * math.sin(tilt)
    window = 2.0 * (sphere_radius + big_r + shift)
    total = 0
    for foot in (0, 1):
        c = layout.center[layout.foot == foot]
        if c.shape[0] == 0:
            continue
        d = np.linalg.norm(c[:, None] - c[None], axis=-1)
        total += len(CONTACT_CORNERS) * int((d <= window + 1e-9).sum(axis=1).max())
    return min(total, len(CONTACT_CORNERS) * layout.center.shape[0])


def add_tiles(
    spec: mujoco.MjSpec,
    layout: TileLayout,
    preset: TerrainPreset,
    params: HumanoidParams = DEFAULT_PARAMS,
    prune: bool = True,
    cap_contacts: bool = True,
) -> list[str]:
    """Add the tiles as static boxes ``tile_{i}`` at the flat pose (top at z = 0).

    Each tile collides only with the four sole spheres of its lane's foot, through
    explicit pairs (condim 3, the floor's friction); contype = conaffinity = 0 keep it out
    of the default pair filter. After compiling, call `allow_tile_motion` before posing
    tiles through ``MjModel.geom_quat`` (`build_terrain_model` does). Returns the tile
    geom names. Two MJX-only model numerics (MuJoCo C ignores both) bound the cost:

    * ``prune``: ``max_geom_pairs`` = `max_tile_pairs`, so MJX runs the sphere-box test on
      the nearest 8 of the 4 x n_tiles pairs only; provably no touching pair is dropped.
    * ``cap_contacts``: ``max_contact_points`` = the larger of the contact count of the
      scene without tiles and two per sole sphere (a floor and a tile each), so MJX keeps
      only that many deepest contacts. Exact while no more contacts penetrate at once:
      16 for the humanoid (8 floor slots, and the tile pairs `prune` leaves), or 23 with
      `HumanoidParams.body_contacts`, where the 8 spheres on floor and tile leave 7 for
      body geoms of a fall.
    """
    n_flat = 0
    if cap_contacts and layout.center.shape[0]:
        n_spheres = len(SIDES) * len(CONTACT_CORNERS)
        # a floor and a tile contact for every sole sphere
        n_flat = max(contact_slots(spec.compile()), 2 * n_spheres)
    names: list[str] = []
    friction = [
        max(params.floor_friction, params.foot_friction),
        max(params.floor_friction, params.foot_friction),
        params.torsional_friction,
        params.rolling_friction,
        params.rolling_friction,
    ]
    for i in range(layout.center.shape[0]):
        name = f"tile_{i}"
        h = layout.half_size[i]
        spec.worldbody.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[float(x) for x in h],
            pos=[float(layout.center[i, 0]), float(layout.center[i, 1]), -float(h[2])],
            contype=0,
            conaffinity=0,
            condim=3,
            rgba=[0.55, 0.45, 0.35, 1.0],
            group=0,
        )
        side = SIDES[int(layout.foot[i])]
        for corner in CONTACT_CORNERS:
            spec.add_pair(
                name=f"{name}_{side}_{corner}",
                geomname1=f"{side}_{corner}",
                geomname2=name,
                condim=3,
                friction=friction,
            )
        names.append(name)
    if prune and names:
        k = max_tile_pairs(layout, preset, params.contact_sphere_radius)
        spec.add_numeric(name="max_geom_pairs", data=[float(k)], size=1)
    if cap_contacts and names:
        spec.add_numeric(name="max_contact_points", data=[float(n_flat)], size=1)
    return names


def contact_slots(m: mujoco.MjModel) -> int:
    """Largest per-condim contact count MJX allocates for ``m`` (its fixed contact array).

    MJX applies ``max_contact_points`` to each condim group; capping at the largest
    group of the tile-free scene leaves every group of that scene intact.
    """
    from mujoco.mjx._src.collision_driver import make_condim  # no public equivalent

    dims = make_condim(m)
    return int(max(np.unique(dims, return_counts=True)[1], default=0))


def tile_geom_ids(m: mujoco.MjModel, n_tiles: int) -> np.ndarray:
    """(n,) geom ids of ``tile_0 .. tile_{n-1}``, looked up by name."""
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"tile_{i}") for i in range(n_tiles)]
    if min(ids, default=0) < 0:
        raise InvalidConfig(f"model lacks tile geoms tile_0..tile_{n_tiles - 1}; use add_tiles.")
    return np.array(ids, dtype=int)


def build_terrain_model(
    preset: TerrainPreset,
    footstep_pos: np.ndarray,
    footstep_foot: np.ndarray,
    params: HumanoidParams = DEFAULT_PARAMS,
    prune: bool = True,
    cap_contacts: bool = True,
) -> tuple[mujoco.MjModel, TileLayout, np.ndarray]:
    """The humanoid with the preset's tiles (flat pose), its layout and tile geom ids."""
    layout = tile_layout(preset, footstep_pos, footstep_foot)
    spec = build_spec(params)
    add_tiles(spec, layout, preset, params, prune=prune, cap_contacts=cap_contacts)
    m = spec.compile()
    ids = tile_geom_ids(m, layout.center.shape[0])
    allow_tile_motion(m, ids)
    return m, layout, ids


def allow_tile_motion(m: mujoco.MjModel, tile_ids: np.ndarray) -> None:
    """Make MuJoCo C honour later changes of the tiles' ``geom_pos`` / ``geom_quat``.

    The compiler marks a geom whose orientation equals its body's (a tile at its flat
    pose, identity quaternion on the world body) as ``geom_sameframe`` = body rotation,
    and ``mj_kinematics`` then ignores ``geom_quat``: a tilt written into ``m.geom_quat``
    would silently do nothing. MJX's JAX backend always uses ``geom_quat``; resetting the
    flag to "none" makes both agree.
    """
    m.geom_sameframe[np.asarray(tile_ids, dtype=int)] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE


def batch_model(mx: Any, tile_ids: np.ndarray, samples: TerrainSample) -> tuple[Any, Any]:
    """A batched ``mjx.Model`` with one terrain per rollout, and its vmap ``in_axes``.

    ``mx`` is ``mjx.put_model`` of `build_terrain_model`'s model (tiles at the flat pose,
    whose x, y and thickness are read back from it), ``tile_ids`` its tile geom ids,
    ``samples`` a `sample_batch` (leading axis B). Only ``geom_pos`` and ``geom_quat`` get
    the batch axis, (B, ngeom, 3) and (B, ngeom, 4); ``in_axes`` is a pytree like ``mx``
    with 0 there and None elsewhere, for ``jax.vmap(f, in_axes=(in_axes, 0))``. Every
    terrain runs in the same compiled program: tile poses are data, not topology.
    """
    ids = np.asarray(tile_ids, dtype=int)
    flat_pos = np.asarray(mx.geom_pos)[ids]
    half = np.asarray(mx.geom_size)[ids, 2]
    if np.asarray(samples.height).ndim != 2 or np.asarray(samples.height).shape[1] != ids.size:
        raise InvalidConfig(
            f"samples must be a batch (B, {ids.size}) of tile poses, got heights of shape "
            f"{np.shape(samples.height)}; use sample_batch with this model's layout."
        )
    if flat_pos.size and not np.allclose(flat_pos[:, 2], -half, atol=1e-6):
        raise InvalidConfig(
            "batch_model needs the model with its tiles at the flat pose (top at z = 0); "
            "pass mjx.put_model of build_terrain_model's model, not an already posed one."
        )
    pos, quat = tile_poses(flat_pos[:, :2], half, samples)
    b = pos.shape[0]
    jids = jnp.asarray(ids, dtype=jnp.int32)
    geom_pos = jnp.broadcast_to(mx.geom_pos, (b,) + mx.geom_pos.shape)
    geom_quat = jnp.broadcast_to(mx.geom_quat, (b,) + mx.geom_quat.shape)
    geom_pos = geom_pos.at[:, jids].set(jnp.asarray(pos, dtype=mx.geom_pos.dtype))
    geom_quat = geom_quat.at[:, jids].set(jnp.asarray(quat, dtype=mx.geom_quat.dtype))
    batched = mx.tree_replace({"geom_pos": geom_pos, "geom_quat": geom_quat})
    in_axes = jax.tree_util.tree_map(lambda _: None, mx)
    in_axes = in_axes.tree_replace({"geom_pos": 0, "geom_quat": 0})
    return batched, in_axes

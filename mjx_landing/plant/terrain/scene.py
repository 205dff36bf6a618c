"""The MuJoCo scene with a preset's tiles, and the batched MJX model that poses them.

Tiles are static world geoms with contype = conaffinity = 0 and explicit contact pairs
only with the sole spheres that can reach them (the four of the foot whose lane a
footstep tile is on; all eight for a grid tile), because MJX's JAX backend evaluates
every candidate pair every step. Two MJX model numerics keep the step cost bounded
(`add_tiles`): ``max_geom_pairs`` (`max_tile_pairs`) and ``max_contact_points``
(`contact_cap`).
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
    "contact_cap",
    "contact_slots",
    "max_tile_pairs",
    "tile_geom_ids",
]

DEFAULT_PARAMS = HumanoidParams()
"""The humanoid's parameters where a caller gives none."""


def _tile_rbound(layout: TileLayout) -> float:
    return float(np.linalg.norm(layout.half_size, axis=1).max(initial=0.0))


def _n_spheres() -> int:
    return len(SIDES) * len(CONTACT_CORNERS)


def max_tile_pairs(layout: TileLayout, preset: TerrainPreset, sphere_radius: float) -> int:
    """Sphere-tile pairs MJX must test per step so that no touching pair is left out.

    MJX's ``max_geom_pairs`` keeps the k pairs with the smallest bounding-sphere gap
    ``|c_sphere - c_tile| - (r + R)`` (``R`` the box's bounding radius, ``c_tile`` its
    centre). A touching pair has a gap <= 0, so k is enough when no more than k pairs can
    have a gap <= 0 at once. A tilt moves a box centre sideways from its top-face centre
    by at most ``shift = sqrt(2) half_thickness sin(max tilt)`` (at the preset's
    severity), so a sphere's gap-<=-0 tiles have their top-face centres within ``rho = r
    + R + shift`` of it in x, y.

    * Footstep layout: such tiles of one lane have centres within ``2 rho`` of each
      other, so 4 spheres x (most same-lane tiles in such a window) per foot, summed over
      the feet, is enough: 8 for the packaged presets (one tile per sphere).
    * Grid: the top-face centres are lattice points (cells ``a`` x ``b``, one offset for
      all); a disc of radius ``rho`` lies in a ``2 rho`` square, which holds at most
      ``(floor(2 rho / a) + 1) (floor(2 rho / b) + 1)`` of them: 4 for 10 cm cells and
      6 cm tiles (``rho`` = 9.05 cm at 5 deg), the four tiles around a corner. Each of
      the 8 sole spheres may touch any tile, so the bound is 8 x that: 32.
    """
    n = layout.center.shape[0]
    if n == 0:
        return 0
    big_r = _tile_rbound(layout)
    tilt = math.radians(preset.max_tilt_deg)
    half_t = float(layout.half_size[:, 2].max())
    rho = sphere_radius + big_r + math.sqrt(2.0) * half_t * math.sin(tilt)
    if preset.layout == "grid":
        cell = 2.0 * layout.half_size[0, :2]
        per_sphere = math.prod(math.floor(2.0 * rho / c + 1e-9) + 1 for c in cell)
        return min(_n_spheres() * per_sphere, _n_spheres() * n)
    total = 0
    for foot in (0, 1):
        c = layout.center[layout.foot == foot]
        if c.shape[0] == 0:
            continue
        d = np.linalg.norm(c[:, None] - c[None], axis=-1)
        total += len(CONTACT_CORNERS) * int((d <= 2.0 * rho + 1e-9).sum(axis=1).max())
    return min(total, len(CONTACT_CORNERS) * n)


def contact_cap(
    layout: TileLayout, preset: TerrainPreset, params: HumanoidParams, flat_slots: int
) -> int:
    """``max_contact_points``: how many of the deepest contacts per condim MJX keeps.

    The cap bounds the constraint count (rows of the solver, its cost per step); MJX
    keeps the deepest contacts, so it is exact while no more contacts penetrate at once.
    ``flat_slots`` is `contact_slots` of the scene without tiles (8 floor-sphere slots,
    23 with `HumanoidParams.body_contacts`), which the cap never cuts.

    * Footstep layout: two per sole sphere (a floor and a tile contact each), 16, e.g.
      every sphere on the floor and its tile, or 23 with body contacts, where the 8
      spheres on floor and tile leave 7 for body geoms of a fall.
    * Grid: three per sole sphere, 24 (of the 8 + 32 slots `max_tile_pairs` leaves): a
      sphere on a raised tile touches that tile alone, one over an edge of two tiles of
      nearly equal height or against a taller neighbour's side face two, and near a tile
      that dips under the floor the floor too. Only level tiles (severity near 0) put
      more under a sphere: the floor and up to four tiles at a corner. Both feet
      pressed 1 mm into level tiles at random places touch 17.6 times on average, more
      than 16 times in 42 % of the places and more than 24 in 2 %; at severity 0.05
      more than 16 in 2 %, more than 24 never. All 40 slots would make the physics
      step about 1.5x as costly as 24 (CPU, batch 32).
    """
    n_spheres = _n_spheres()
    if preset.layout == "grid":
        pairs = max_tile_pairs(layout, preset, params.contact_sphere_radius)
        return max(flat_slots, min(3 * n_spheres, n_spheres + pairs))
    return max(flat_slots, 2 * n_spheres)


def add_tiles(
    spec: mujoco.MjSpec,
    layout: TileLayout,
    preset: TerrainPreset,
    params: HumanoidParams = DEFAULT_PARAMS,
    prune: bool = True,
    cap_contacts: bool = True,
) -> list[str]:
    """Add the tiles as static boxes ``tile_{i}`` at the flat pose (top at z = 0).

    A footstep tile collides only with the four sole spheres of its lane's foot, a grid
    tile (``layout.foot`` -1) with all eight, through explicit pairs (condim 3, the
    floor's friction); contype = conaffinity = 0 keep it out of the default pair filter.
    After compiling, call `allow_tile_motion` before posing tiles through
    ``MjModel.geom_quat`` (`build_terrain_model` does). Returns the tile geom names. Two
    MJX-only model numerics (MuJoCo C ignores both) bound the cost:

    * ``prune``: ``max_geom_pairs`` = `max_tile_pairs`, so MJX runs the sphere-box test on
      the nearest few of the sphere-tile pairs only (8 of 24 for the packaged footstep
      presets, 32 of 912 for their grids); provably no touching pair is dropped.
    * ``cap_contacts``: ``max_contact_points`` = `contact_cap`, so MJX keeps only that
      many deepest contacts (16 for the footstep presets, 24 for the grids).
    """
    cap = 0
    if cap_contacts and layout.center.shape[0]:
        cap = contact_cap(layout, preset, params, contact_slots(spec.compile()))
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
        foot = int(layout.foot[i])
        for side in SIDES if foot < 0 else (SIDES[foot],):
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
        spec.add_numeric(name="max_contact_points", data=[float(cap)], size=1)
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

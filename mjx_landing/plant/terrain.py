"""Uneven terrain of the paper's section V-B: tiles under the footsteps, one pose per rollout.

A terrain is a row of box tiles, one under each footstep of the uneven section, each
raised and tilted at random (Experiment 1: heights 0-1.2 cm, tilts 0-2 deg about x and
y; Experiment 2: 0-3 cm, 0-5 deg), or a single 1 cm flat obstacle (Fig. 5), or nothing.
Presets are TOML files in ``terrains/`` (`load_preset`).

The pipeline, and which part is static::

    preset (TOML) --tile_layout--> TileLayout  (numpy; number of tiles static per preset)
    (seed, trial) --sample_terrain--> TerrainSample (numpy; heights, tilts per tile)
    layout --add_tiles / build_terrain_model--> MjModel with tiles at the flat pose
    samples --batch_model--> batched mjx.Model (geom_pos, geom_quat per rollout) + in_axes

A trial's ground is a function of (master seed, trial index, preset name) only, so every
variant of a trial walks the same ground whatever the batch size or device count.

Tiles are static world geoms with contype = conaffinity = 0 and explicit contact pairs
only with the four sole spheres of the foot whose lane they are on, because MJX's JAX
backend evaluates every candidate pair every step. On top of that two MJX model numerics
keep the step cost near flat ground's: ``max_geom_pairs`` lets MJX test only the 8
sphere-tile pairs whose bounding spheres are nearest (`max_tile_pairs` proves that no
pair that can touch is dropped), and ``max_contact_points`` keeps the constraint count
of the flat scene (see `add_tiles`). The flat floor stays: the ground under a foot is the
higher of the floor and a tile.

Tile pose: the tile's top-face centre is at ``(cx, cy, height)``; its orientation is
``R = R_x(tilt_x) R_y(tilt_y)`` (rotate about world x, then about the rotated y), so a
positive ``tilt_y`` lowers the front (+x) edge like a positive foot pitch (toe down), and
a positive ``tilt_x`` raises the left (+y) edge like a positive ankle roll.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_landing.config import paths
from mjx_landing.config.files import read_toml
from mjx_landing.errors import InvalidConfig
from mjx_landing.plant.model import CONTACT_CORNERS, SIDES, HumanoidParams, build_spec

__all__ = [
    "KINDS",
    "PRESETS",
    "PRESET_DIR",
    "TerrainPreset",
    "TerrainSample",
    "TileLayout",
    "add_tiles",
    "allow_tile_motion",
    "batch_model",
    "build_terrain_model",
    "export_scene",
    "heightmap_png",
    "load_preset",
    "max_tile_pairs",
    "sample_batch",
    "sample_terrain",
    "stable_hash",
    "tile_geom_ids",
    "tile_layout",
    "tile_poses",
]

_DEFAULT_PARAMS = HumanoidParams()

PRESET_DIR = paths.terrains_dir()
KINDS = ("tiles", "obstacle", "flat")

_COMMON_KEYS = ("name", "kind", "description", "tile_length", "tile_width", "tile_thickness")
_KIND_KEYS = {
    "tiles": ("height_range", "tilt_range_deg", "first_footstep", "n_footsteps"),
    "obstacle": ("footstep", "height"),
    "flat": (),
}


@dataclass(frozen=True)
class TerrainPreset:
    """One terrain family (lengths m, angles deg); a TOML file in ``terrains/`` holds one.

    Landings are numbered from 1 (the first swing's touchdown); the two initial feet never
    get a tile. Sizes are full sizes of the box (not MuJoCo half sizes).
    """

    name: str
    """Preset name; part of the random stream of every trial (`sample_terrain`)."""
    kind: str = "tiles"
    """'tiles' (random tile per landing), 'obstacle' (one flat raised tile), 'flat'."""
    height_range: tuple[float, float] = (0.0, 0.0)
    """m, (min, max) of the tile top height above the floor ('tiles'), uniform."""
    tilt_range_deg: tuple[float, float] = (0.0, 0.0)
    """deg, (min, max) of |tilt| about x and about y, drawn independently with a random
    sign ('tiles'), uniform in magnitude."""
    first_footstep: int = 3
    """First landing (1-based) that lands on a tile ('tiles')."""
    n_footsteps: int = 6
    """Number of consecutive landings on tiles ('tiles'); default landings 3..8 of 10."""
    footstep: int = 5
    """Landing (1-based) on the obstacle ('obstacle'); default mid-path of 10 landings."""
    height: float = 0.01
    """m, obstacle top height above the floor ('obstacle'), no tilt (Fig. 5: 1 cm)."""
    tile_length: float = 0.30
    """m, tile size along x, centred on the footstep (the sole is 0.22 m long)."""
    tile_width: float = 0.18
    """m, tile size along y, centred on the footstep's lane (the sole is 0.12 m wide)."""
    tile_thickness: float = 0.10
    """m, full box thickness; the bottom must stay under the floor when raised and tilted."""
    description: str = ""
    """Free text."""

    def __post_init__(self) -> None:
        def fail(field: str, msg: str) -> None:
            raise InvalidConfig(f"field '{field}' = {getattr(self, field)!r} {msg}.")

        if not (isinstance(self.name, str) and self.name.strip()):
            fail("name", "must be a non-empty string")
        if self.kind not in KINDS:
            fail("kind", f"is unknown; use one of {', '.join(map(repr, KINDS))}")
        if not isinstance(self.description, str):
            fail("description", "must be a string")
        for f, unit in (("height_range", "m"), ("tilt_range_deg", "deg")):
            v = getattr(self, f)
            ok = (
                isinstance(v, tuple | list)
                and len(v) == 2
                and all(_is_number(x) and math.isfinite(x) for x in v)
                and 0.0 <= v[0] <= v[1]
            )
            if not ok:
                fail(f, f"must be [min, max] in {unit} with 0 <= min <= max")
            object.__setattr__(self, f, (float(v[0]), float(v[1])))
        if self.tilt_range_deg[1] >= 45.0:
            fail("tilt_range_deg", "must stay below 45 deg")
        for f in ("first_footstep", "n_footsteps", "footstep"):
            v = getattr(self, f)
            if not (isinstance(v, int | np.integer) and not isinstance(v, bool) and v >= 1):
                fail(f, "must be an integer >= 1 (landings are numbered from 1)")
        for f in ("height", "tile_length", "tile_width", "tile_thickness"):
            v = getattr(self, f)
            if not (_is_number(v) and math.isfinite(v)):
                fail(f, "must be a finite number")
            object.__setattr__(self, f, float(v))
        if not self.height >= 0.0:
            fail("height", "must be >= 0 (m above the floor)")
        for f in ("tile_length", "tile_width", "tile_thickness"):
            if not getattr(self, f) > 0.0:
                fail(f, "must be positive (m)")
        if self.kind != "flat" and self.tile_thickness < self.max_rise():
            fail(
                "tile_thickness",
                f"is too thin: a raised, tilted tile's bottom would lift off the floor; "
                f"make it at least {self.max_rise():.4f} m",
            )

    @property
    def n_tiles(self) -> int:
        """Number of tiles (static for the preset)."""
        return {"tiles": self.n_footsteps, "obstacle": 1, "flat": 0}[self.kind]

    @property
    def landings(self) -> tuple[int, ...]:
        """1-based landing numbers that get a tile, in order."""
        if self.kind == "tiles":
            return tuple(range(self.first_footstep, self.first_footstep + self.n_footsteps))
        if self.kind == "obstacle":
            return (self.footstep,)
        return ()

    def max_rise(self) -> float:
        """m, highest point any tile's top face can reach (height + tilted corner)."""
        if self.kind == "obstacle":
            return self.height
        if self.kind == "flat":
            return 0.0
        s = math.sin(math.radians(self.tilt_range_deg[1]))
        return self.height_range[1] + 0.5 * (self.tile_length + self.tile_width) * s


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


def _preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml")) if PRESET_DIR.is_dir() else []


PRESETS: list[str] = _preset_names()
"""Names of the packaged presets (``terrains/*.toml``)."""


def load_preset(name_or_path: str | Path) -> TerrainPreset:
    """A preset by packaged name (``'exp1'`` -> ``terrains/exp1.toml``) or by file path.

    Raises `InvalidConfig` naming the file and the field to fix when the file is missing,
    unreadable, not TOML, has an unknown key or an invalid value.
    """
    s = str(name_or_path)
    is_path = isinstance(name_or_path, Path) or s.endswith(".toml") or "/" in s or "\\" in s
    path = Path(s) if is_path else PRESET_DIR / f"{s}.toml"
    if not path.is_file():
        known = ", ".join(_preset_names()) or "none"
        raise InvalidConfig(
            f"Terrain preset {s!r} not found: there is no file {path} "
            f"(packaged presets: {known}); give a preset name or the path of a .toml file."
        )
    data = read_toml(path, "Terrain preset file")
    kind = data.get("kind", "tiles")
    if kind not in KINDS:
        raise InvalidConfig(
            f"Terrain preset file {path}: field 'kind' = {kind!r} is unknown; "
            f"use one of {', '.join(map(repr, KINDS))}."
        )
    allowed = _COMMON_KEYS + _KIND_KEYS[kind]
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise InvalidConfig(
            f"Terrain preset file {path}: unknown key(s) {', '.join(unknown)} for kind "
            f"{kind!r}; allowed keys are {', '.join(allowed)}."
        )
    data.setdefault("name", path.stem)
    try:
        return TerrainPreset(**data)
    except InvalidConfig as e:
        raise InvalidConfig(f"Terrain preset file {path}: {e}") from None


# ----------------------------------------------------------------------------- layout


class TileLayout(NamedTuple):
    """Where the tiles of a preset lie for one gait plan (numpy, n = preset.n_tiles)."""

    center: np.ndarray
    """(n, 2) m, tile centre x, y (the footstep's sole centre)."""
    half_size: np.ndarray
    """(n, 3) m, box half sizes (x length, y width, z thickness), as MuJoCo's geom size."""
    footstep: np.ndarray
    """(n,) int, index of the tile's footstep in ``footstep_pos`` (2 = first landing)."""
    foot: np.ndarray
    """(n,) int, foot whose lane the tile is on: 0 left, 1 right."""


def tile_layout(
    preset: TerrainPreset, footstep_pos: np.ndarray, footstep_foot: np.ndarray
) -> TileLayout:
    """Tiles under the preset's landings of a plan.

    ``footstep_pos`` (K, 3) m and ``footstep_foot`` (K,) as in `gait.GaitPlan`: the two
    initial feet, then the landings (landing j is row j + 1).
    """
    pos = np.asarray(footstep_pos, dtype=float)
    foot = np.asarray(footstep_foot, dtype=int)
    if pos.ndim != 2 or pos.shape[1] != 3 or foot.shape != (pos.shape[0],):
        raise InvalidConfig(
            f"footstep_pos must be (K, 3) and footstep_foot (K,), got {pos.shape} and "
            f"{foot.shape}; pass GaitPlan.footstep_pos and GaitPlan.footstep_foot."
        )
    n_landings = pos.shape[0] - 2
    if preset.landings and max(preset.landings) > n_landings:
        raise InvalidConfig(
            f"Terrain preset {preset.name!r} puts tiles on landings "
            f"{preset.landings[0]}..{preset.landings[-1]} but the plan has only {n_landings} "
            f"landings; plan more steps or lower first_footstep / n_footsteps / footstep."
        )
    idx = np.array([j + 1 for j in preset.landings], dtype=int)
    n = idx.size
    half = np.array([preset.tile_length, preset.tile_width, preset.tile_thickness]) / 2
    return TileLayout(
        center=pos[idx, :2].reshape(n, 2),
        half_size=np.tile(half, (n, 1)),
        footstep=idx,
        foot=foot[idx].reshape(n),
    )


# ---------------------------------------------------------------------------- sampling


class TerrainSample(NamedTuple):
    """One trial's tile poses (numpy; a leading batch axis B from `sample_batch`)."""

    height: np.ndarray
    """(..., n) m, top-face centre height above the floor."""
    tilt_x: np.ndarray
    """(..., n) rad, tilt about world x."""
    tilt_y: np.ndarray
    """(..., n) rad, tilt about the tile's y (after tilt_x)."""
    max_height: np.ndarray
    """(...) m, severity: highest tile top centre (0 without tiles)."""
    max_tilt: np.ndarray
    """(...) rad, severity: largest |tilt_x| or |tilt_y| (0 without tiles)."""


def stable_hash(name: str) -> int:
    """CRC-32 of the UTF-8 name: the same on every run and machine (unlike `hash`)."""
    return zlib.crc32(name.encode("utf-8"))


def sample_terrain(
    preset: TerrainPreset, layout: TileLayout, seed: int, trial: int
) -> TerrainSample:
    """The terrain of trial ``trial`` under master seed ``seed`` (both integers >= 0).

    A function of (seed, trial, preset.name) and the preset's ranges only: not of the
    batch the trial is drawn in, nor of the order of draws.
    """
    for label, v in (("seed", seed), ("trial", trial)):
        if not (isinstance(v, int | np.integer) and not isinstance(v, bool) and v >= 0):
            raise InvalidConfig(f"{label} must be an integer >= 0, got {v!r}.")
    n = layout.center.shape[0]
    if n != preset.n_tiles:
        raise InvalidConfig(
            f"layout has {n} tiles but preset {preset.name!r} has {preset.n_tiles}; "
            f"build the layout from the same preset with tile_layout."
        )
    if preset.kind == "tiles":
        rng = np.random.default_rng([int(seed), int(trial), stable_hash(preset.name)])
        height = rng.uniform(*preset.height_range, size=n)
        mag = np.radians(rng.uniform(*preset.tilt_range_deg, size=(2, n)))
        sign = rng.choice(np.array([-1.0, 1.0]), size=(2, n))
        tilt_x, tilt_y = mag * sign
    else:  # the obstacle is deterministic; flat has no tiles
        height = np.full(n, preset.height)
        tilt_x = tilt_y = np.zeros(n)
    return TerrainSample(
        height=height,
        tilt_x=tilt_x,
        tilt_y=tilt_y,
        max_height=np.array(height.max(initial=0.0)),
        max_tilt=np.array(np.maximum(np.abs(tilt_x), np.abs(tilt_y)).max(initial=0.0)),
    )


def sample_batch(
    preset: TerrainPreset, layout: TileLayout, seed: int, trials: np.ndarray
) -> TerrainSample:
    """`sample_terrain` for each trial index of ``trials`` (B,), stacked on axis 0."""
    trials = np.asarray(trials).reshape(-1)
    draws = [sample_terrain(preset, layout, seed, int(t)) for t in trials]
    if not draws:
        n = layout.center.shape[0]
        return TerrainSample(*(np.zeros((0, n)),) * 3, np.zeros(0), np.zeros(0))
    return TerrainSample(*(np.stack(x) for x in zip(*draws, strict=True)))


def tile_poses(
    center: np.ndarray, half_thickness: np.ndarray, sample: TerrainSample
) -> tuple[np.ndarray, np.ndarray]:
    """Box geom centres ``(..., n, 3)`` m and quaternions ``(..., n, 4)`` (w, x, y, z).

    ``center`` (n, 2) m is the tiles' x, y (`TileLayout.center`), ``half_thickness``
    (n,) m their half height. The top-face centre lands at ``(cx, cy, height)``: the box
    centre sits half a thickness below it along the tilted tile normal.
    """
    tx, ty = np.asarray(sample.tilt_x, float), np.asarray(sample.tilt_y, float)
    cx, sx, cy, sy = np.cos(tx / 2), np.sin(tx / 2), np.cos(ty / 2), np.sin(ty / 2)
    quat = np.stack([cx * cy, sx * cy, cx * sy, sx * sy], axis=-1)  # q_x(tx) q_y(ty)
    # third column of R_x(tx) R_y(ty): the top face's normal in the world
    normal = np.stack([np.sin(ty), -np.sin(tx) * np.cos(ty), np.cos(tx) * np.cos(ty)], axis=-1)
    xy = np.broadcast_to(np.asarray(center, float), normal.shape[:-1] + (2,))
    top = np.concatenate([xy, np.asarray(sample.height, float)[..., None]], axis=-1)
    pos = top - np.asarray(half_thickness, float)[:, None] * normal
    return pos, quat


# ------------------------------------------------------------------------------- scene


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
    params: HumanoidParams = _DEFAULT_PARAMS,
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
        n_flat = max(_contact_slots(spec.compile()), 2 * n_spheres)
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


def _contact_slots(m: mujoco.MjModel) -> int:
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
    params: HumanoidParams = _DEFAULT_PARAMS,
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


# ----------------------------------------------------------------------------- exports


def _color_top(preset: TerrainPreset) -> float:
    """m, top of the colour scale: the highest tile-centre height the preset can draw."""
    return preset.height if preset.kind == "obstacle" else preset.height_range[1]


def _height_rgba(h: np.ndarray, h_max: float) -> np.ndarray:
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    return np.asarray(cmap(np.clip(np.asarray(h) / max(h_max, 1e-9), 0.0, 1.0)))


def export_scene(
    preset: TerrainPreset,
    seed: int,
    trial: int,
    path: str | Path,
    footstep_pos: np.ndarray,
    footstep_foot: np.ndarray,
    params: HumanoidParams = _DEFAULT_PARAMS,
) -> Path:
    """Write one trial's terrain as a standalone MJCF scene (robot + posed tiles).

    Tiles are coloured by top height (viridis, 0 to the preset's maximum height). Loads with
    ``mujoco.MjModel.from_xml_path``; poses are rounded to the XML's 6 digits.
    """
    layout = tile_layout(preset, footstep_pos, footstep_foot)
    sample = sample_terrain(preset, layout, seed, trial)
    spec = build_spec(params)
    names = add_tiles(spec, layout, preset, params)
    pos, quat = tile_poses(layout.center, layout.half_size[:, 2], sample)
    rgba = _height_rgba(sample.height, _color_top(preset))
    for i, name in enumerate(names):
        g = spec.geom(name)
        g.pos = pos[i].tolist()
        g.quat = quat[i].tolist()
        g.rgba = rgba[i].tolist()
    spec.modelname = f"{spec.modelname}_{preset.name}_seed{seed}_trial{trial}"
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(spec.to_xml())
    return path


def heightmap_png(
    preset: TerrainPreset,
    sample: TerrainSample,
    layout: TileLayout,
    path: str | Path,
    footstep_pos: np.ndarray | None = None,
    footstep_foot: np.ndarray | None = None,
) -> Path:
    """Top view (x-y) of one terrain: tiles coloured by top height, tilt arrows and text.

    Each arrow points downhill along the tile's top face, its length growing with the
    slope; the label gives height (cm) and tilts (deg). ``footstep_pos`` (K, 3) and
    ``footstep_foot`` (K,) optionally mark every footstep (left o, right s).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    h = np.asarray(sample.height)
    if h.ndim != 1:
        raise InvalidConfig("heightmap_png draws one trial; pass sample_terrain's result.")
    h_max = max(_color_top(preset), 1e-9)
    fig, ax = plt.subplots(figsize=(11, 3.4), layout="constrained")
    norm = matplotlib.colors.Normalize(0.0, 100 * h_max)
    cmap = matplotlib.colormaps["viridis"]
    for i in range(h.size):
        (cx, cy), (hx, hy, _) = layout.center[i], layout.half_size[i]
        ax.add_patch(
            Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, fc=cmap(norm(100 * h[i])), ec="k", lw=0.8)
        )
        tx, ty = float(sample.tilt_x[i]), float(sample.tilt_y[i])
        # downhill direction of the top face: -(dz/dx, dz/dy) = (n_x, n_y) / n_z
        nx, ny = math.sin(ty), -math.sin(tx) * math.cos(ty)
        slope = math.hypot(nx, ny)
        if slope > 1e-6:
            scale = 0.8 * min(hx, hy) * min(slope / math.sin(math.radians(5.0)), 1.0)
            ax.annotate(
                "",
                xy=(cx + scale * nx / slope, cy + scale * ny / slope),
                xytext=(cx, cy),
                arrowprops=dict(arrowstyle="->", color="w", lw=1.5),
            )
        above = cy >= 0.0  # label outside the path: left lane above, right lane below
        ax.text(
            cx,
            cy + hy + 0.01 if above else cy - hy - 0.01,
            f"{100 * h[i]:.2f} cm\n{math.degrees(tx):+.1f}/{math.degrees(ty):+.1f} deg",
            ha="center",
            va="bottom" if above else "top",
            fontsize=7,
        )
    if footstep_pos is not None:
        fp = np.asarray(footstep_pos)
        ff = np.zeros(len(fp), int) if footstep_foot is None else np.asarray(footstep_foot)
        for foot, marker, label in ((0, "o", "left footstep"), (1, "s", "right footstep")):
            sel = ff == foot
            ax.plot(fp[sel, 0], fp[sel, 1], marker, mfc="none", mec="r", ms=7, label=label)
        ax.legend(loc="lower right", fontsize=7)
    fig.colorbar(
        matplotlib.cm.ScalarMappable(norm, cmap), ax=ax, shrink=0.9, label="top height [cm]"
    )
    ax.set_aspect("equal")
    xs = np.concatenate([layout.center[:, 0], [] if footstep_pos is None else fp[:, 0]])
    if xs.size:
        ax.set_xlim(xs.min() - 0.3, xs.max() + 0.3)
    ax.set_ylim(-0.42, 0.42)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        f"terrain {preset.name!r}: max height {100 * float(sample.max_height):.2f} cm, "
        f"max tilt {math.degrees(float(sample.max_tilt)):.2f} deg "
        f"(label: height, tilt about x / y; arrow: downhill)"
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

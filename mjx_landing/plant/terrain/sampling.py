"""Where a preset's tiles lie for a gait plan, and each trial's random tile poses (numpy).

A trial's ground is a function of (master seed, trial index, preset name) only
(`sample_terrain`), so every variant of a trial walks the same ground whatever the batch
size or device count. `tile_poses` turns a sample into box geom positions and
quaternions (see the package docstring for the tilt convention).

Two layouts of kind 'tiles' (`TerrainPreset.layout`):

* 'footstep': one tile centred under each landing of the uneven section, on its lane; a
  planned sole lies on one tile.
* 'grid': a field of abutting cells (tile_length along x, tile_width along y) over the
  uneven section's landings and both lanes, laid out independently of where the soles
  land. Each trial shifts the grid origin by a uniform random offset of up to one cell in
  x and y (`TerrainSample.offset`), so soles land at every position relative to the tile
  edges and corners, as on the patchwork terrain of the paper's Fig. 1. The field always
  covers ``[x_first - margin_x, x_last + margin_x] x [y_min - margin_y, y_max + margin_y]``
  (planned sole centres of the landings ``first_footstep .. first_footstep + n_footsteps
  - 1``, `TerrainPreset.grid_margin`); one spare column and row absorb the offset, so the
  tile count is static per (preset, plan): ``(ceil(span_x / length) + 1) x (ceil(span_y /
  width) + 1)``.
"""

from __future__ import annotations

import math
import zlib
from typing import NamedTuple

import numpy as np

from mjx_landing.config.validate import is_int
from mjx_landing.errors import InvalidConfig
from mjx_landing.plant.terrain.preset import TerrainPreset

__all__ = [
    "MAX_GRID_TILES",
    "TerrainSample",
    "TileLayout",
    "grid_cells",
    "sample_batch",
    "sample_terrain",
    "stable_hash",
    "tile_layout",
    "tile_poses",
]

MAX_GRID_TILES = 1024
"""Most tiles a grid may have: each brings 8 contact pairs to the model."""

_NO_GRID = np.zeros(2, dtype=int)
_NO_GRID.flags.writeable = False
_NO_OFFSET = np.zeros(2)
_NO_OFFSET.flags.writeable = False


class TileLayout(NamedTuple):
    """Where the tiles of a preset lie for one gait plan (numpy, n tiles).

    A grid's tiles are listed column by column along the path: tile ``k`` is in column
    ``k // ny`` (x) and row ``k % ny`` (y), rows from -y to +y.
    """

    center: np.ndarray
    """(n, 2) m, tile top-face centre x, y before the trial's offset (footstep layout: the
    footstep's sole centre)."""
    half_size: np.ndarray
    """(n, 3) m, box half sizes (x length, y width, z thickness), as MuJoCo's geom size."""
    footstep: np.ndarray
    """(n,) int, index of the tile's footstep in ``footstep_pos`` (2 = first landing); -1
    for a grid tile (under no particular landing)."""
    foot: np.ndarray
    """(n,) int, foot whose lane the tile is on: 0 left, 1 right; -1 for a grid tile,
    which either foot may touch."""
    grid_shape: np.ndarray = _NO_GRID
    """(2,) int, (columns along x, rows along y) of a grid; (0, 0) for other layouts."""


def grid_cells(span: float, cell: float) -> int:
    """Cells along one axis of a grid that covers ``span`` m whatever its offset in
    ``[0, cell)``: ``ceil(span / cell) + 1`` (one spare cell for the offset)."""
    return math.ceil(span / cell - 1e-9) + 1


def tile_layout(
    preset: TerrainPreset, footstep_pos: np.ndarray, footstep_foot: np.ndarray
) -> TileLayout:
    """Tiles of the preset for a plan: under its landings, or the grid over them.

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
    half = np.array([preset.tile_length, preset.tile_width, preset.tile_thickness]) / 2
    if preset.layout == "grid":
        return _grid_layout(preset, pos[idx, :2], half)
    n = idx.size
    return TileLayout(
        center=pos[idx, :2].reshape(n, 2),
        half_size=np.tile(half, (n, 1)),
        footstep=idx,
        foot=foot[idx].reshape(n),
    )


def _grid_layout(preset: TerrainPreset, soles: np.ndarray, half: np.ndarray) -> TileLayout:
    """The grid over the planned sole centres ``soles`` (m, 2), at offset 0."""
    cell = 2.0 * half[:2]
    lo = soles.min(axis=0) - np.asarray(preset.grid_margin)
    hi = soles.max(axis=0) + np.asarray(preset.grid_margin)
    nx, ny = (grid_cells(float(hi[a] - lo[a]), float(cell[a])) for a in (0, 1))
    if nx * ny > MAX_GRID_TILES:
        raise InvalidConfig(
            f"Terrain preset {preset.name!r} needs a grid of {nx} x {ny} = {nx * ny} tiles, "
            f"more than {MAX_GRID_TILES}; use larger tile_length / tile_width or fewer "
            f"n_footsteps."
        )
    # at offset u in [0, cell) the edges are at start - cell + u and start + (n - 1) cell
    # + u: with start <= lo and start + (n - 1) cell >= hi the field covers [lo, hi];
    # start = lo - slack / 2 shares the slack (n - 1) cell - (hi - lo) between both ends
    shape = np.array([nx, ny])
    start = lo - 0.5 * ((shape - 1) * cell - (hi - lo))
    x = start[0] + (np.arange(nx) - 0.5) * cell[0]
    y = start[1] + (np.arange(ny) - 0.5) * cell[1]
    center = np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1).reshape(nx * ny, 2)
    n = nx * ny
    return TileLayout(
        center=center,
        half_size=np.tile(half, (n, 1)),
        footstep=np.full(n, -1, dtype=int),
        foot=np.full(n, -1, dtype=int),
        grid_shape=shape.astype(int),
    )


class TerrainSample(NamedTuple):
    """One trial's tile poses (numpy; a leading batch axis B from `sample_batch`)."""

    height: np.ndarray
    """(..., n) m, top-face centre height above the floor (severity applied)."""
    tilt_x: np.ndarray
    """(..., n) rad, tilt about world x (severity applied)."""
    tilt_y: np.ndarray
    """(..., n) rad, tilt about the tile's y (after tilt_x; severity applied)."""
    max_height: np.ndarray
    """(...) m, the trial's measure of roughness: highest tile top centre (0 without
    tiles)."""
    max_tilt: np.ndarray
    """(...) rad, the trial's measure of roughness: largest |tilt_x| or |tilt_y| (0
    without tiles)."""
    offset: np.ndarray = _NO_OFFSET
    """(..., 2) m, shift of every tile's x, y from `TileLayout.center`: the grid's random
    origin, each in [0, cell); the obstacle's random shift along x
    (`TerrainPreset.offset_range`), 0 along y; 0 for the footstep tiles."""


def stable_hash(name: str) -> int:
    """CRC-32 of the UTF-8 name: the same on every run and machine (unlike `hash`)."""
    return zlib.crc32(name.encode("utf-8"))


def _check_layout(preset: TerrainPreset, layout: TileLayout) -> None:
    n = layout.center.shape[0]
    grid = preset.layout == "grid"
    ok = bool(np.asarray(layout.grid_shape).prod() == n) if grid else n == preset.n_tiles
    if grid:
        ok = (
            ok
            and n > 0
            and np.allclose(2 * layout.half_size[0, :2], (preset.tile_length, preset.tile_width))
        )
    if not ok:
        raise InvalidConfig(
            f"layout has {n} tiles that are not those of preset {preset.name!r}; "
            f"build the layout from the same preset with tile_layout."
        )


def sample_terrain(
    preset: TerrainPreset, layout: TileLayout, seed: int, trial: int
) -> TerrainSample:
    """The terrain of trial ``trial`` under master seed ``seed`` (both integers >= 0).

    A function of (seed, trial, preset.name) and the preset's ranges only: not of the
    batch the trial is drawn in, nor of the order of draws. The stream draws the heights,
    the tilt magnitudes, the tilt signs and (grid only) the grid offset, in that order; an
    obstacle's stream draws its height (from ``height_range``, used where
    `TerrainPreset.random_height`) and its x offset (from ``offset_range``), in that
    order. ``preset.severity`` multiplies heights and tilts after the draws (not the
    obstacle's offset), so the same trial at another severity is the same ground scaled.
    """
    for label, v in (("seed", seed), ("trial", trial)):
        if not (is_int(v) and v >= 0):
            raise InvalidConfig(f"{label} must be an integer >= 0, got {v!r}.")
    _check_layout(preset, layout)
    n = layout.center.shape[0]
    s = preset.severity
    offset = _NO_OFFSET
    if preset.kind == "tiles":
        rng = np.random.default_rng([int(seed), int(trial), stable_hash(preset.name)])
        height = s * rng.uniform(*preset.height_range, size=n)
        mag = s * np.radians(rng.uniform(*preset.tilt_range_deg, size=(2, n)))
        sign = rng.choice(np.array([-1.0, 1.0]), size=(2, n))
        tilt_x, tilt_y = mag * sign
        if preset.layout == "grid":
            offset = rng.uniform(0.0, 1.0, size=2) * (2.0 * layout.half_size[0, :2])
    elif preset.kind == "obstacle":
        # Both draws are made whichever range is given, so a trial's offset does not
        # depend on whether its height is random; a fixed obstacle's offset is 0 exactly.
        rng = np.random.default_rng([int(seed), int(trial), stable_hash(preset.name)])
        drawn = rng.uniform(*preset.height_range, size=n)
        height = s * (drawn if preset.random_height else np.full(n, preset.height))
        offset = np.array([rng.uniform(*preset.offset_range), 0.0])
        tilt_x = tilt_y = np.zeros(n)
    else:  # flat ground has no tiles
        height = tilt_x = tilt_y = np.zeros(n)
    return TerrainSample(
        height=height,
        tilt_x=tilt_x,
        tilt_y=tilt_y,
        max_height=np.array(height.max(initial=0.0)),
        max_tilt=np.array(np.maximum(np.abs(tilt_x), np.abs(tilt_y)).max(initial=0.0)),
        offset=np.array(offset),
    )


def sample_batch(
    preset: TerrainPreset, layout: TileLayout, seed: int, trials: np.ndarray
) -> TerrainSample:
    """`sample_terrain` for each trial index of ``trials`` (B,), stacked on axis 0."""
    trials = np.asarray(trials).reshape(-1)
    draws = [sample_terrain(preset, layout, seed, int(t)) for t in trials]
    if not draws:
        n = layout.center.shape[0]
        empty = (np.zeros((0, n)),) * 3
        return TerrainSample(*empty, np.zeros(0), np.zeros(0), np.zeros((0, 2)))
    return TerrainSample(*(np.stack(x) for x in zip(*draws, strict=True)))


def tile_poses(
    center: np.ndarray, half_thickness: np.ndarray, sample: TerrainSample
) -> tuple[np.ndarray, np.ndarray]:
    """Box geom centres ``(..., n, 3)`` m and quaternions ``(..., n, 4)`` (w, x, y, z).

    ``center`` (n, 2) m is the tiles' x, y (`TileLayout.center`), ``half_thickness``
    (n,) m their half height. The top-face centre lands at ``(cx + ox, cy + oy,
    height)`` (``sample.offset``): the box centre sits half a thickness below it along
    the tilted tile normal.
    """
    tx, ty = np.asarray(sample.tilt_x, float), np.asarray(sample.tilt_y, float)
    cx, sx, cy, sy = np.cos(tx / 2), np.sin(tx / 2), np.cos(ty / 2), np.sin(ty / 2)
    quat = np.stack([cx * cy, sx * cy, cx * sy, sx * sy], axis=-1)  # q_x(tx) q_y(ty)
    # third column of R_x(tx) R_y(ty): the top face's normal in the world
    normal = np.stack([np.sin(ty), -np.sin(tx) * np.cos(ty), np.cos(tx) * np.cos(ty)], axis=-1)
    xy = np.asarray(center, float) + np.asarray(sample.offset, float)[..., None, :]
    xy = np.broadcast_to(xy, normal.shape[:-1] + (2,))
    top = np.concatenate([xy, np.asarray(sample.height, float)[..., None]], axis=-1)
    pos = top - np.asarray(half_thickness, float)[:, None] * normal
    return pos, quat

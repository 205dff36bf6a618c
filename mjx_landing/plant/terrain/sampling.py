"""Where a preset's tiles lie for a gait plan, and each trial's random tile poses (numpy).

A trial's ground is a function of (master seed, trial index, preset name) only
(`sample_terrain`), so every variant of a trial walks the same ground whatever the batch
size or device count. `tile_poses` turns a sample into box geom positions and
quaternions (see the package docstring for the tilt convention).
"""

from __future__ import annotations

import zlib
from typing import NamedTuple

import numpy as np

from mjx_landing.config.validate import is_int
from mjx_landing.errors import InvalidConfig
from mjx_landing.plant.terrain.preset import TerrainPreset

__all__ = [
    "TerrainSample",
    "TileLayout",
    "sample_batch",
    "sample_terrain",
    "stable_hash",
    "tile_layout",
    "tile_poses",
]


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
        if not (is_int(v) and v >= 0):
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

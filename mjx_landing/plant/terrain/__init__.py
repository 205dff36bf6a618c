"""Uneven terrain of the paper's section V-B: box tiles, one pose per rollout.

A terrain is a set of box tiles, each raised and tilted at random (Experiment 1: heights
0-1.2 cm, tilts 0-2 deg about x and y; Experiment 2: 0-3 cm, 0-5 deg), or a single 1 cm
flat obstacle (Fig. 5), or nothing. Random tiles come in two layouts: one tile under each
footstep of the uneven section ('footstep'), or a field of small abutting tiles over the
uneven section and both lanes, shifted at random per trial, so soles land across tile
edges and corners ('grid', like Fig. 1's patchwork). A preset's ``severity`` scales its
heights and tilts on the same random draws (0 flat, 1 as given). Presets are TOML files
in ``terrains/`` (`load_preset`, `list_presets`).

The pipeline, and which part is static::

    preset (TOML) --tile_layout--> TileLayout  (numpy; tile count static per preset + plan)
    (seed, trial) --sample_terrain--> TerrainSample (numpy; heights, tilts per tile,
                                                     the grid's offset)
    layout --add_tiles / build_terrain_model--> MjModel with tiles at the flat pose
    samples --batch_model--> batched mjx.Model (geom_pos, geom_quat per rollout) + in_axes

A trial's ground is a function of (master seed, trial index, preset name) only, so every
variant of a trial walks the same ground whatever the batch size or device count.

Tiles are static world geoms with contype = conaffinity = 0 and explicit contact pairs
only with the sole spheres that can reach them (the four of the foot whose lane a
footstep tile is on, all eight for a grid tile), because MJX's JAX backend evaluates
every candidate pair every step. On top of that two MJX model numerics keep the step
cost bounded: ``max_geom_pairs`` lets MJX test only the sphere-tile pairs whose bounding
spheres are nearest (8 for the footstep presets, 32 for the grids; `max_tile_pairs`
proves that no pair that can touch is dropped), and ``max_contact_points`` bounds the
constraint count (`contact_cap`). The flat floor stays: the ground under a foot is the
higher of the floor and a tile.

Tile pose: the tile's top-face centre is at ``(cx, cy, height)`` (plus the trial's grid
offset); its orientation is ``R = R_x(tilt_x) R_y(tilt_y)`` (rotate about world x, then
about the rotated y), so a positive ``tilt_y`` lowers the front (+x) edge like a
positive foot pitch (toe down), and a positive ``tilt_x`` raises the left (+y) edge like
a positive ankle roll. A tile's side faces are real: a swinging toe can hit a taller
neighbour.

Modules: `preset` (the preset files; neither MuJoCo nor JAX), `sampling` (layout and
random poses, numpy), `scene` (the MuJoCo scene and the batched MJX model) and `render`
(MJCF export, height map PNG). The names of `preset` and `sampling` are imported with the
package; those of `scene` and `render` on first use, so that ``import
mjx_landing.plant.terrain`` stays free of MuJoCo and JAX.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

from mjx_landing.plant.terrain.preset import (
    KINDS,
    LAYOUTS,
    MAX_SEVERITY,
    PRESET_DIR,
    PRESETS,
    TerrainPreset,
    list_presets,
    load_preset,
    load_with_overrides,
)
from mjx_landing.plant.terrain.sampling import (
    MAX_GRID_TILES,
    TerrainSample,
    TileLayout,
    grid_cells,
    sample_batch,
    sample_terrain,
    stable_hash,
    tile_layout,
    tile_poses,
)

if TYPE_CHECKING:
    from mjx_landing.plant.terrain.render import export_scene, heightmap_png
    from mjx_landing.plant.terrain.scene import (
        add_tiles,
        allow_tile_motion,
        batch_model,
        build_terrain_model,
        contact_cap,
        max_tile_pairs,
        tile_geom_ids,
    )

#: Names imported on first use -> their module (these import MuJoCo and JAX).
_LAZY = {
    "add_tiles": "scene",
    "allow_tile_motion": "scene",
    "batch_model": "scene",
    "build_terrain_model": "scene",
    "contact_cap": "scene",
    "max_tile_pairs": "scene",
    "tile_geom_ids": "scene",
    "export_scene": "render",
    "heightmap_png": "render",
}

__all__ = [
    "KINDS",
    "LAYOUTS",
    "MAX_GRID_TILES",
    "MAX_SEVERITY",
    "PRESETS",
    "PRESET_DIR",
    "TerrainPreset",
    "TerrainSample",
    "TileLayout",
    "add_tiles",
    "allow_tile_motion",
    "batch_model",
    "build_terrain_model",
    "contact_cap",
    "export_scene",
    "grid_cells",
    "heightmap_png",
    "list_presets",
    "load_preset",
    "load_with_overrides",
    "max_tile_pairs",
    "sample_batch",
    "sample_terrain",
    "stable_hash",
    "tile_geom_ids",
    "tile_layout",
    "tile_poses",
]


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))

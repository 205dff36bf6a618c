"""Exports of one trial's terrain: a standalone MJCF scene and a top-view height map PNG.

Tiles are coloured by top height (viridis, 0 to the highest tile-centre height the
preset can draw at its severity) in both, at the trial's pose (a grid shifted by the
trial's offset).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mjx_landing.errors import InvalidConfig
from mjx_landing.plant.model import build_spec
from mjx_landing.plant.params import HumanoidParams
from mjx_landing.plant.terrain.preset import TerrainPreset
from mjx_landing.plant.terrain.sampling import (
    TerrainSample,
    TileLayout,
    sample_terrain,
    tile_layout,
    tile_poses,
)
from mjx_landing.plant.terrain.scene import DEFAULT_PARAMS, add_tiles

__all__ = ["export_scene", "heightmap_png"]


def _color_top(preset: TerrainPreset) -> float:
    """m, top of the colour scale: the highest tile-centre height the preset can draw."""
    return preset.max_top_height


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
    params: HumanoidParams = DEFAULT_PARAMS,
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
    params: HumanoidParams = DEFAULT_PARAMS,
) -> Path:
    """Top view (x-y) of one terrain: tiles coloured by top height, tilt arrows and text.

    Each arrow points downhill along the tile's top face, its length growing with the
    slope. Footstep tiles get a label with height (cm) and tilts (deg); a grid (too many
    tiles to label) is drawn at the trial's offset, its cells outlined. ``footstep_pos``
    (K, 3) and ``footstep_foot`` (K,) optionally mark every footstep (left o, right s)
    and outline its planned sole (``params``' foot size, dashed).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    h = np.asarray(sample.height)
    if h.ndim != 1:
        raise InvalidConfig("heightmap_png draws one trial; pass sample_terrain's result.")
    grid = preset.layout == "grid"
    center = np.asarray(layout.center) + np.asarray(sample.offset)
    h_max = max(_color_top(preset), 1e-9)
    fp = None if footstep_pos is None else np.asarray(footstep_pos)
    xs = np.concatenate([center[:, 0], [] if fp is None else fp[:, 0]])
    fig, ax = plt.subplots(figsize=(11, 3.4), layout="constrained")
    norm = matplotlib.colors.Normalize(0.0, 100 * h_max)
    cmap = matplotlib.colormaps["viridis"]
    for i in range(h.size):
        (cx, cy), (hx, hy, _) = center[i], layout.half_size[i]
        ax.add_patch(
            Rectangle(
                (cx - hx, cy - hy),
                2 * hx,
                2 * hy,
                fc=cmap(norm(100 * h[i])),
                ec="k",
                lw=0.4 if grid else 0.8,
            )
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
                arrowprops=dict(arrowstyle="->", color="w", lw=0.8 if grid else 1.5),
            )
        if grid:
            continue
        above = cy >= 0.0  # label outside the path: left lane above, right lane below
        ax.text(
            cx,
            cy + hy + 0.01 if above else cy - hy - 0.01,
            f"{100 * h[i]:.2f} cm\n{math.degrees(tx):+.1f}/{math.degrees(ty):+.1f} deg",
            ha="center",
            va="bottom" if above else "top",
            fontsize=7,
        )
    if fp is not None:
        ff = np.zeros(len(fp), int) if footstep_foot is None else np.asarray(footstep_foot)
        length = params.foot_front + params.foot_back
        for x, y in fp[:, :2]:
            ax.add_patch(
                Rectangle(
                    (x - length / 2, y - params.foot_width / 2),
                    length,
                    params.foot_width,
                    fc="none",
                    ec="r",
                    lw=0.8,
                    ls="--",
                )
            )
        for foot, marker, label in ((0, "o", "left footstep"), (1, "s", "right footstep")):
            sel = ff == foot
            ax.plot(fp[sel, 0], fp[sel, 1], marker, mfc="none", mec="r", ms=7, label=label)
        ax.legend(loc="lower right", fontsize=7)
    fig.colorbar(
        matplotlib.cm.ScalarMappable(norm, cmap), ax=ax, shrink=0.9, label="top height [cm]"
    )
    ax.set_aspect("equal")
    if xs.size:
        ax.set_xlim(xs.min() - 0.3, xs.max() + 0.3)
    ax.set_ylim(-0.42, 0.42)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    what = "arrow: downhill" if grid else "label: height, tilt about x / y; arrow: downhill"
    ox, oy = (100 * float(v) for v in np.asarray(sample.offset))
    where = f", grid {layout.grid_shape[0]} x {layout.grid_shape[1]} offset {ox:.1f}/{oy:.1f} cm"
    ax.set_title(
        f"terrain {preset.name!r} (severity {preset.severity:g}{where if grid else ''}): "
        f"max height {100 * float(sample.max_height):.2f} cm, "
        f"max tilt {math.degrees(float(sample.max_tilt)):.2f} deg ({what})"
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

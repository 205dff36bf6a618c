"""Offscreen video of a rollout: the robot on its terrain, the ground reaction forces as
arrows, a camera that follows the pelvis, and the moment of failure marked.

`mujoco.Renderer` draws each frame offscreen (set ``MUJOCO_GL=egl``, or ``osmesa``
without a GPU driver, before MuJoCo is imported; `ensure_gl_backend` picks one), and
imageio-ffmpeg encodes the frames as H.264. The forces drawn are the logged sensor
wrenches of the rollout, not contacts recomputed from the poses, so the arrows show what
the controller measured.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

__all__ = [
    "FORCE_SCALE_M_PER_N",
    "ensure_gl_backend",
    "frame_strip",
    "render_frames",
    "write_video",
]

#: Arrow length per newton of ground reaction force (a standing robot's weight, ~660 N,
#: is a 0.5 m arrow).
FORCE_SCALE_M_PER_N = 0.5 / 660.0
_ARROW_RGBA = np.array([0.95, 0.35, 0.1, 0.9], np.float32)
_FAIL_RGB = (220, 30, 30)


def ensure_gl_backend() -> str:
    """The OpenGL backend MuJoCo will render with: ``MUJOCO_GL`` if set, else ``egl``
    (set here, so it must run before ``mujoco`` creates a context)."""
    return os.environ.setdefault("MUJOCO_GL", "egl")


def _arrow(scene, start: np.ndarray, force: np.ndarray) -> None:
    """Add an arrow from ``start`` along ``force`` (scaled) to the scene."""
    import mujoco

    n = float(np.linalg.norm(force))
    if n < 1.0 or scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.zeros(9), _ARROW_RGBA
    )
    end = start + force * FORCE_SCALE_M_PER_N
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, 0.016, start, end)
    scene.ngeom += 1


def _see_through_robot(m) -> None:
    """Robot geoms half transparent, so the force arrows at the soles show through the
    legs (the arrows run up along the shanks)."""
    for g in range(m.ngeom):
        if m.geom_bodyid[g] != 0 and m.body_weldid[m.geom_bodyid[g]] != 0:
            m.geom_rgba[g, 3] = min(m.geom_rgba[g, 3], 0.5)
    m.vis.global_.fovy = 40.0


def _label(frame: np.ndarray, text: str, failed: bool) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    draw.rectangle((0, 0, img.width, 22), fill=(0, 0, 0))
    draw.text((6, 5), text, fill=_FAIL_RGB if failed else (240, 240, 240))
    if failed:
        draw.rectangle((1, 1, img.width - 2, img.height - 2), outline=_FAIL_RGB, width=4)
    return np.asarray(img)


def render_frames(
    m,
    qpos: np.ndarray,
    time_s: np.ndarray,
    *,
    forces: np.ndarray | None = None,
    force_points: np.ndarray | None = None,
    failure_time_s: float | None = None,
    caption: str = "",
    size: tuple[int, int] = (480, 640),
    track_body: str = "pelvis",
):
    """Yield one RGB frame (H, W, 3) uint8 per row of ``qpos`` (T, nq).

    ``m``: the `mujoco.MjModel` of the rollout's scene (robot and posed tiles).
    ``forces`` (T, 2, 3) N: ground reaction force on each foot (world frame), drawn as
    arrows from ``force_points`` (T, 2, 3) m (the soles). ``failure_time_s``: from then
    on the frame is outlined in red and the caption says FAILED.
    """
    import mujoco

    d = mujoco.MjData(m)
    h, w = size
    m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), w)
    m.vis.global_.offheight = max(int(m.vis.global_.offheight), h)
    # A free camera aimed at the tracked body's x, y every frame, at a fixed height and
    # distance: the whole robot stays in view and the ground does not sway.
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, track_body)
    cam.distance, cam.azimuth, cam.elevation = 3.0, 135.0, -15.0
    _see_through_robot(m)
    m.vis.headlight.ambient[:] = 0.45
    m.vis.headlight.diffuse[:] = 0.6
    with mujoco.Renderer(m, h, w) as r:
        # Shadows and reflections cost most of a software renderer's time per frame.
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        for i in range(qpos.shape[0]):
            d.qpos[:] = qpos[i]
            mujoco.mj_kinematics(m, d)
            cam.lookat[:] = (d.xpos[body, 0], d.xpos[body, 1], 0.6)
            r.update_scene(d, camera=cam)
            if forces is not None and force_points is not None:
                for f in range(forces.shape[1]):
                    _arrow(r.scene, np.asarray(force_points[i, f], float), forces[i, f])
            failed = failure_time_s is not None and time_s[i] >= failure_time_s
            text = f"{caption}  t = {time_s[i]:5.2f} s" + ("  FAILED" if failed else "")
            yield _label(r.render(), text.strip(), failed)


def write_video(path: str | Path, frames, fps: float) -> tuple[Path, int]:
    """Encode ``frames`` (an iterable of equal-size RGB uint8 arrays) as an H.264 mp4;
    returns the path and the number of frames written."""
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = 0
    # ffmpeg runs as a child process (fork + exec, nothing of JAX runs in the child):
    # Python's warning about forking a multithreaded process does not apply.
    warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
    with imageio.get_writer(
        path, fps=fps, codec="libx264", quality=7, macro_block_size=16,
        pixelformat="yuv420p", ffmpeg_log_level="error",
    ) as out:  # fmt: skip
        for frame in frames:
            out.append_data(frame)
            n += 1
    return path, n


def frame_strip(
    m, trajectory: dict, path: str | Path, *, n: int = 6, caption: str = "",
    size: tuple[int, int] = (360, 300),
) -> Path:  # fmt: skip
    """``n`` frames evenly spaced over the rollout, side by side in one PNG."""
    from PIL import Image

    t = np.asarray(trajectory["time"])
    idx = np.linspace(0, t.size - 1, n).round().astype(int)
    frames = list(render_frames(
        m, np.asarray(trajectory["qpos"])[idx], t[idx],
        forces=None if "force" not in trajectory else np.asarray(trajectory["force"])[idx],
        force_points=None if "sole_pos" not in trajectory else np.asarray(
            trajectory["sole_pos"])[idx], caption=caption, size=size,
    ))  # fmt: skip
    strip = np.concatenate(frames, axis=1)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(strip).save(path)
    return path

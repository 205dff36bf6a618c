"""``mjx-landing info``: package versions, JAX's devices and the robot model."""

from __future__ import annotations

import argparse

__all__ = ["add_parser", "cmd_info"]


def add_parser(subparsers) -> None:
    """Add the ``info`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "info", help="print versions, JAX devices and the model's mass and DoF"
    )
    p.set_defaults(func=cmd_info)


def cmd_info(args: argparse.Namespace) -> int:
    from importlib import metadata

    import jax
    import mujoco

    from mjx_landing.plant import model as model_lib

    def version(dist: str) -> str:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return "not installed"

    print("mjx-landing", version("mjx-landing"))
    for dist in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "qpsolvers", "numpy"):
        print(f"{dist:12s} {version(dist)}")
    print("jax backend ", jax.default_backend())
    for dev in jax.devices():
        print(f"  device     {dev.id}: {dev.device_kind} ({dev.platform})")
    m = model_lib.load_model()
    mass = float(sum(m.body_mass))
    n_hinge = int((m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE).sum())
    print(f"model        {model_lib.DEFAULT_XML_PATH.name}: mass {mass:.2f} kg, ")
    print(f"             nq={m.nq} nv={m.nv} (free joint + {n_hinge} hinges), nu={m.nu}")
    print(f"             timestep {m.opt.timestep * 1e3:.2f} ms ({1 / m.opt.timestep:.0f} Hz)")
    return 0

"""Command line interface: ``mjx-landing <command>``.

Heavy imports (jax, mujoco) happen inside the commands, so argument errors are
reported at once, before anything is imported or compiled.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _cmd_info(args: argparse.Namespace) -> int:
    from importlib import metadata

    import jax
    import mujoco

    from mjx_landing import model as model_lib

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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjx-landing",
        description=(
            "Batched MJX evaluation of humanoid landing on uneven ground: whole-body QP "
            "control, heel-strike walking and hybrid admittance control (Jo, Park, Oh)."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p_info = sub.add_parser("info", help="print versions, JAX devices and the model's mass and DoF")
    p_info.set_defaults(func=_cmd_info)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

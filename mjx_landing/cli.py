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


def _fail(message: str) -> int:
    print(f"mjx-landing: error: {message}", file=sys.stderr)
    return 2


def _gains_arg(value: str):
    """A gain-set name, or a TOML file with m, b, k (or m1..k3) entries."""
    from pathlib import Path

    if value.endswith(".toml"):
        import tomllib

        from mjx_landing.exceptions import InvalidConfig

        path = Path(value)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise InvalidConfig(f"gain file {path} does not exist.") from None
        except tomllib.TOMLDecodeError as e:
            raise InvalidConfig(f"gain file {path} is not valid TOML: {e}.") from None
        return data.get("gains", data)
    return value


def _cmd_walk(args: argparse.Namespace) -> int:
    import json
    import time
    from pathlib import Path

    # Every argument is checked before JAX or MuJoCo are imported.
    if args.style not in ("FF", "HS"):
        return _fail(f"unknown --style {args.style!r}: use FF (flat foot) or HS (heel strike).")
    if args.steps < 0:
        return _fail(f"--steps must be >= 0, got {args.steps}.")
    if args.heel_angle is not None and not 0.0 <= args.heel_angle <= 18.0:
        return _fail(f"--heel-angle must be within 0..18 degrees, got {args.heel_angle}.")
    if args.backend not in ("mjx", "mujoco"):
        return _fail(f"unknown --backend {args.backend!r}: use mjx or mujoco.")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return _fail(f"--out {out} exists and is not a directory.")

    import numpy as np

    from mjx_landing import plots, rollout
    from mjx_landing import walk as walk_lib
    from mjx_landing.exceptions import MjxLandingError

    t_start = time.perf_counter()
    try:
        setup = walk_lib.WalkSetup.create(
            args.style, args.steps, args.heel_angle, hac=args.hac, gains=_gains_arg(args.gains)
        )
    except (MjxLandingError, ValueError) as e:
        return _fail(str(e))
    out.mkdir(parents=True, exist_ok=True)
    sim_s = float(setup.plan.time[-1] + setup.gait.dt)
    print(
        f"walk: {args.style}, {args.steps} steps ({setup.plan.n_swings} swings), "
        f"{sim_s:.1f} s simulated on {args.backend}" + (" with exact QPs" if args.exact_qp else ""),
        flush=True,
    )
    if args.backend == "mjx":
        print("compiling the rollout (about a minute or two on a laptop CPU) ...", flush=True)
        met, log, timing = walk_lib.run_mjx(setup)
    else:
        from tqdm import tqdm

        bar = tqdm(total=setup.plan.time.size, unit="tick", desc="mujoco", leave=False)

        def progress(done, total):
            bar.update(done - bar.n)

        met, log, timing = walk_lib.run_mujoco(setup, exact_qp=args.exact_qp, progress=progress)
        bar.close()
    summary = rollout.summarize(met, setup.plan, setup.rcfg)
    summary.update(
        style=args.style,
        steps=args.steps,
        heel_angle_deg=setup.gait.heel_strike_angle_deg if args.style == "HS" else 0.0,
        backend=args.backend,
        exact_qp=bool(args.exact_qp),
        pelvis_travel_m=float(log.qpos[-1, 0] - log.qpos[0, 0]),
        sim_seconds=sim_s,
        compile_seconds=timing["compile_s"],
        run_seconds=timing["run_s"],
        wall_seconds=time.perf_counter() - t_start,
    )
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    traj = {k: np.asarray(v) for k, v in log._asdict().items()}
    np.savez_compressed(
        out / "trajectory.npz",
        **traj,
        footstep_pos=setup.plan.footstep_pos,
        footstep_foot=setup.plan.footstep_foot,
        footstep_time=setup.plan.footstep_time,
    )
    verdict = "walked" if summary["success"] else f"FAILED ({summary['failure_mode']})"
    title = f"{args.style} {args.steps} steps on {args.backend}: {verdict}"
    plots.walk_figure(traj, out / "walk.png", title)
    print(
        f"{verdict}: {summary['steps_completed']}/{summary['steps_planned']} swings, "
        f"pelvis travel {summary['pelvis_travel_m']:.3f} m, "
        f"foot placement error max {summary['foot_placement_error_max_m'] * 100:.2f} cm, "
        f"CoM RMS {summary['com_tracking_rms_m'] * 100:.2f} cm, "
        f"ZMP RMS {summary['zmp_tracking_rms_m'] * 100:.2f} cm, "
        f"wall {summary['wall_seconds']:.0f} s (compile {timing['compile_s']:.0f} s)"
    )
    print(f"wrote {out}/summary.json, trajectory.npz, walk.png")
    return 0 if summary["success"] else 1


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

    p_walk = sub.add_parser("walk", help="walk on flat ground under the whole-body QP controller")
    p_walk.add_argument("--style", default="FF", help="FF (flat foot) or HS (heel strike)")
    p_walk.add_argument("--steps", type=int, default=10, help="number of 0.30 m steps")
    p_walk.add_argument(
        "--heel-angle", type=float, default=None, help="HS toe-up angle at touchdown, deg (5)"
    )
    p_walk.add_argument("--backend", default="mjx", help="mjx (default) or mujoco (C, float64)")
    p_walk.add_argument(
        "--exact-qp", action="store_true", help="mujoco backend: solve QPs exactly (qpsolvers)"
    )
    p_walk.add_argument("--hac", action="store_true", help="with hybrid admittance control")
    p_walk.add_argument(
        "--gains", default="proposed", help="HAC gain set (small|proposed|large) or FILE.toml"
    )
    p_walk.add_argument("--out", default="out/walk", help="output directory")
    p_walk.set_defaults(func=_cmd_walk)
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

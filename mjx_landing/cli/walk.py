"""``mjx-landing walk``: one walk on flat ground under the whole-body QP controller, on
MJX or on MuJoCo C, with its summary, trajectory and figure."""

from __future__ import annotations

import argparse

from mjx_landing.cli import common

__all__ = ["add_parser", "cmd_walk"]

STYLES = ("FF", "HS")
BACKENDS = ("mjx", "mujoco")


def add_parser(subparsers) -> None:
    """Add the ``walk`` subcommand to ``subparsers``."""
    p = subparsers.add_parser("walk", help="walk on flat ground under the whole-body QP controller")
    p.add_argument(
        "--style", default="FF", help="FF (flat foot) or HS (heel strike) (default: %(default)s)"
    )
    p.add_argument(
        "--steps", type=int, default=10, help="number of 0.30 m steps (default: %(default)s)"
    )
    p.add_argument(
        "--heel-angle", type=float, default=None,
        help="HS toe-up angle at touchdown, deg, within 0..18 (default: 5)",
    )  # fmt: skip
    p.add_argument(
        "--backend", default="mjx",
        help="mjx or mujoco (C, float64) (default: %(default)s)",
    )  # fmt: skip
    p.add_argument(
        "--exact-qp", action="store_true", help="mujoco backend: solve QPs exactly (qpsolvers)"
    )
    p.add_argument("--hac", action="store_true", help="with hybrid admittance control")
    p.add_argument(
        "--gains", default="proposed", help=f"{common.GAINS_HELP} (default: %(default)s)"
    )
    p.add_argument("--out", default="out/walk", help="output directory (default: %(default)s)")
    p.set_defaults(func=cmd_walk)


def cmd_walk(args: argparse.Namespace) -> int:
    import json
    import time
    from pathlib import Path

    from mjx_landing.config.gains import gain_set_arg
    from mjx_landing.errors import MjxLandingError

    # Every argument is checked before JAX or MuJoCo are imported.
    if args.style not in STYLES:
        return common.fail(
            f"unknown --style {args.style!r}: use FF (flat foot) or HS (heel strike)."
        )
    if args.steps < 0:
        return common.fail(f"--steps must be >= 0, got {args.steps}.")
    if args.heel_angle is not None and not 0.0 <= args.heel_angle <= 18.0:
        return common.fail(f"--heel-angle must be within 0..18 degrees, got {args.heel_angle}.")
    if args.backend not in BACKENDS:
        return common.fail(f"unknown --backend {args.backend!r}: use mjx or mujoco.")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return common.fail(f"--out {out} exists and is not a directory.")
    try:
        gains = gain_set_arg(args.gains).arrays()
    except MjxLandingError as e:
        return common.fail(str(e))

    import numpy as np

    from mjx_landing.analysis import plots
    from mjx_landing.sim import rollout
    from mjx_landing.sim import walk as walk_lib

    t_start = time.perf_counter()
    try:
        setup = walk_lib.WalkSetup.create(
            args.style, args.steps, args.heel_angle, hac=args.hac, gains=gains
        )
    except (MjxLandingError, ValueError) as e:
        return common.fail(str(e))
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

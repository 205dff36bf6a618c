"""``mjx-landing replay``: look at one rollout (or the first failures of a cell) of a
finished sweep, simulated again from its folder (`mjx_landing.replay`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjx_landing.cli import common

__all__ = ["add_parser", "cmd_replay"]


def add_parser(subparsers) -> None:
    """Add the ``replay`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "replay",
        help="re-simulate a rollout of a finished sweep: trajectory, plot, video",
        description=(
            "Re-simulate one rollout of a finished sweep from what its folder stores, check "
            "that it reproduces the stored verdict and metrics, and write its trajectory "
            "(npz), a plot of foot, CoM and ZMP against their references, and a video."
        ),
    )
    p.add_argument("dir", help="the sweep's output folder (holds sweep.json and results)")
    p.add_argument("--experiment", required=True, help="experiment of the sweep, e.g. exp2")
    p.add_argument("--variant", required=True, help="variant: FF, HS, FF+HAC or HS+HAC")
    p.add_argument("--trial", type=int, default=None, help="terrain trial (default: the first)")
    p.add_argument("--gains", default=None, help="gain set, where the cell has several")
    p.add_argument("--heel-angle", type=float, default=None, help="heel angle [deg], likewise")
    p.add_argument(
        "--failures", type=int, default=None, metavar="K",
        help="replay and film the first K failed rollouts of the cell (by trial) instead of one",
    )  # fmt: skip
    p.add_argument(
        "--video",
        default=None,
        metavar="FILE.mp4",
        help="write the video here (default: none; with --failures one per rollout)",
    )
    p.add_argument(
        "--frames", default=None, metavar="FILE.png", help="also a strip of frames as one PNG"
    )
    p.add_argument(
        "--fps",
        type=float,
        default=25.0,
        help="video frames per simulated second (default: %(default)s)",
    )
    p.add_argument(
        "--out", default=None,
        help="folder of the trajectory and plot (default: DIR/replay/EXP_VARIANT_tTRIAL)",
    )  # fmt: skip
    p.set_defaults(func=cmd_replay)


def _check(args) -> str | None:
    if not Path(args.dir).is_dir():
        return f"{args.dir} is not a folder; give the output folder of a finished sweep."
    if args.failures is not None and args.failures < 1:
        return f"--failures must be a positive integer, got {args.failures}."
    if args.failures is not None and args.trial is not None:
        return "--failures and --trial exclude each other; give one."
    if not 1.0 <= args.fps <= 100.0:
        return f"--fps must be within 1..100 frames per simulated second, got {args.fps:g}."
    for flag in ("video", "frames"):
        v = getattr(args, flag)
        suffix = ".mp4" if flag == "video" else ".png"
        if v is not None and not v.endswith(suffix):
            return f"--{flag} must name a {suffix} file, got {v!r}."
    return None


def cmd_replay(args: argparse.Namespace) -> int:
    err = _check(args)
    if err:
        return common.fail(err)
    from mjx_landing.replay import rollout as rp
    from mjx_landing.replay import video as video_lib

    spec, results = rp.load_sweep_folder(args.dir)
    rows = rp.find_rows(
        results, args.experiment, args.variant, trial=args.trial, gains=args.gains,
        heel_angle_deg=args.heel_angle, failures_only=args.failures is not None,
    )  # fmt: skip
    if args.failures is not None:
        if rows.empty:
            print(f"no failed rollout of {args.experiment} {args.variant} to replay")
            return 0
        rows = rows.head(args.failures)
    else:
        rows = rows.head(1)
    video_lib.ensure_gl_backend()
    status = 0
    runner = None  # one compiled program serves every replay of the sweep
    for _, row in rows.iterrows():
        name = f"{row['experiment']}_{row['variant']}_t{int(row['trial'])}".replace("+", "")
        out = Path(args.out) if args.out and len(rows) == 1 else Path(args.dir) / "replay" / name
        video = args.video if args.video and len(rows) == 1 else None
        if video is None and (args.failures is not None or args.video):
            video = str(out.with_suffix(".mp4"))
        if runner is None:
            _, _, batch = rp.replay_batch(spec, args.dir, int(row["job"]))
            runner = rp.make_runner(spec, batch, args.fps)
        r = rp.replay(args.dir, row, out, spec=spec, fps=args.fps, video=video, runner=runner)
        verdict = "succeeded" if bool(r.replayed["success"]) else (
            f"failed ({r.replayed['failure_mode']} at {float(r.replayed['failure_time_s']):.2f} s)"
        )  # fmt: skip
        print(f"{name}: {verdict}; " + ("reproduces the stored row" if r.agrees else
              "DIFFERS from the stored row: " + "; ".join(r.differences)))  # fmt: skip
        for k, p in r.files.items():
            print(f"  {k}: {p}")
        if args.frames and len(rows) == 1:
            p = video_lib.frame_strip(r.scene, r.trajectory, args.frames, caption=name)
            print(f"  frames: {p}")
        if not r.agrees:
            status = 1
    return status

"""``mjx-landing tune``: the command line of the gradient tuning of the HAC gains.

The tuning, its checks and its files are `mjx_landing.tuning.grad`'s; this module parses
the arguments and hands them to `grad.make_config`, which checks every one of them
before JAX or the simulator is imported.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from mjx_landing.config import gains
from mjx_landing.tuning import grad

__all__ = ["add_parser", "cmd_tune", "config_from_args"]

# The defaults are TuneConfig's, so the help and the tuner cannot disagree.
_D = grad.TuneConfig(out="")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``tune`` subcommand to ``subparsers`` (of ``mjx_landing.cli.build_parser``);
    sets ``func=cmd_tune``."""
    p = subparsers.add_parser(
        "tune", help="tune the HAC gains by gradient descent through the MJX rollout"
    )
    _problem_flags(p)
    _step_flags(p)
    _output_flags(p)
    p.set_defaults(func=cmd_tune)
    return p


def _problem_flags(p: argparse.ArgumentParser) -> None:
    """The walks, terrains, windows and start gains of the tuning problem."""
    # Values with a fixed set (--method, --style, --smooth-estimator) are checked by
    # grad.make_config (not argparse choices=), so a bad one is an InvalidConfig sentence
    # like every other argument error.
    p.add_argument(
        "--method",
        default=_D.method,
        help=f"tuning method: {', '.join(grad.METHODS)} (Adam on jax.grad of the landing "
        f"loss; default {_D.method})",
    )
    p.add_argument(
        "--terrain",
        default=_D.terrain,
        help=f"terrain preset name or .toml path (default {_D.terrain})",
    )
    p.add_argument(
        "--terrains",
        type=int,
        default=_D.terrains,
        help=f"training terrains per batch, >= 1 (default {_D.terrains})",
    )
    p.add_argument(
        "--iterations",
        type=int,
        default=_D.iterations,
        help=f"Adam steps, >= 1 (default {_D.iterations})",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=_D.seed,
        help=f"master seed of the training terrains, >= 0 (default {_D.seed})",
    )
    p.add_argument(
        "--lr",
        type=float,
        default=_D.lr,
        help=f"Adam step length in log-gain units, > 0 (default {_D.lr})",
    )
    p.add_argument(
        "--landings",
        type=int,
        nargs="+",
        default=None,
        help="1-based landings to differentiate, within 1..steps + 1 (default: the preset's "
        "first landing on terrain, 3 for exp2)",
    )
    p.add_argument(
        "--window",
        type=float,
        default=_D.window,
        help="seconds of rollout differentiated per landing, from just before HAC engages, "
        f"within (0, 1] (default {_D.window})",
    )
    p.add_argument(
        "--tune-mass", action="store_true", help="also tune m1..m3 (default: b1..b3, k1..k3)"
    )
    p.add_argument(
        "--init",
        default=_D.init,
        help=f"start gains: a gain set ({', '.join(gains.GAIN_SETS)}) or a gain FILE.toml "
        f"(default {_D.init})",
    )
    p.add_argument(
        "--style",
        default=_D.style,
        help=f"walking style: HS (heel strike) or FF (flat foot) (default {_D.style})",
    )
    p.add_argument(
        "--heel-angle",
        type=float,
        default=_D.heel_angle_deg,
        help=f"HS heel-strike angle in degrees, 0..18 (default {_D.heel_angle_deg:g})",
    )
    p.add_argument(
        "--steps",
        type=int,
        default=_D.steps,
        help=f"walking steps per rollout, >= 1 (default {_D.steps})",
    )


def _step_flags(p: argparse.ArgumentParser) -> None:
    """The optimizer's step: its clip, the loss smoothing and the bound on the gains."""
    p.add_argument(
        "--clip",
        type=float,
        default=_D.clip,
        help=f"global-norm clip of the gradient, > 0 (default {_D.clip:g})",
    )
    p.add_argument(
        "--smooth", type=float, default=_D.smooth,
        help="std of the Gaussian log-gain perturbations that smooth the loss, >= 0 "
        f"(default {_D.smooth:g}: none)",
    )  # fmt: skip
    p.add_argument(
        "--smooth-samples", type=int, default=_D.smooth_samples,
        help=f"antithetic perturbation pairs per window with --smooth, >= 1 "
        f"(default {_D.smooth_samples})",
    )  # fmt: skip
    p.add_argument(
        "--smooth-estimator", default=_D.smooth_estimator,
        help="estimate of the smoothed loss's gradient: zeroth (loss differences, sees "
        f"contact jumps) or first (mean jax.grad) (default {_D.smooth_estimator})",
    )  # fmt: skip
    p.add_argument(
        "--max-log-ratio",
        type=float,
        default=_D.max_log_ratio,
        help=f"bound on |ln(gain / start gain)|, > 0 (default ln 10 = {_D.max_log_ratio:.4g})",
    )


def _output_flags(p: argparse.ArgumentParser) -> None:
    """The held-out comparison, the diagnostics and the output folder."""
    p.add_argument(
        "--holdout",
        type=int,
        default=None,
        help="held-out terrains of the comparison, >= 0 (default: --terrains; 0: none)",
    )
    p.add_argument(
        "--holdout-seed",
        type=int,
        default=None,
        help="seed of the held-out terrains, >= 0 and not --seed (default: --seed + 1)",
    )
    p.add_argument(
        "--compare",
        default=None,
        help="a gain FILE.toml to compare on the held-out terrains, e.g. from doe (default: none)",
    )
    p.add_argument(
        "--line-scan",
        type=float,
        nargs="+",
        default=None,
        metavar="STEP",
        help="diagnostic: the training loss along -gradient at these positive log-gain step "
        "lengths, at the start gains, in tune.json and tune.md (default: none)",
    )
    p.add_argument(
        "--solver-check",
        action="store_true",
        help="also evaluate the window loss at the start gains under the exact MJX solver "
        "(default: off)",
    )
    p.add_argument(
        "--out",
        required=True,
        help="output directory (required): tune.json, tuned_gains.toml, tune.png, tune.md, "
        "holdout/",
    )


def config_from_args(args: argparse.Namespace) -> grad.TuneConfig:
    """The checked `grad.TuneConfig` of parsed ``tune`` arguments (no JAX); raises
    InvalidConfig with one sentence."""
    return grad.make_config(
        out=args.out,
        method=args.method,
        terrain=args.terrain,
        terrains=args.terrains,
        iterations=args.iterations,
        seed=args.seed,
        lr=args.lr,
        landings=args.landings,
        window=args.window,
        tune_mass=args.tune_mass,
        init=args.init,
        style=args.style,
        heel_angle=args.heel_angle,
        steps=args.steps,
        clip=args.clip,
        max_log_ratio=args.max_log_ratio,
        holdout=args.holdout,
        holdout_seed=args.holdout_seed,
        compare=args.compare,
        smooth=args.smooth,
        smooth_samples=args.smooth_samples,
        smooth_estimator=args.smooth_estimator,
    )


def cmd_tune(args: argparse.Namespace) -> int:
    """`mjx-landing tune`: check every argument (InvalidConfig before anything compiles),
    tune, compare on the held-out terrains, write the report, print a summary."""
    cfg = config_from_args(args)
    scan = grad.line_scan_steps(args.line_scan)
    command = shlex.join(["mjx-landing", *sys.argv[1:]]) if sys.argv else ""
    record = grad.tune(
        cfg, solver_check=bool(args.solver_check), line_scan_steps=scan, command=command
    )
    best = record["history"][record["best_iteration"]]
    print(
        f"tuned gains: iteration {record['best_iteration']}, window loss {best['loss']:.5g} "
        f"(start {record['history'][0]['loss']:.5g})"
    )
    g = record["tuned_gains"]
    print("  " + ", ".join(f"{n}{i + 1}={g[n][i]:.4g}" for n in "bkm" for i in range(3)))
    if "holdout" in record:
        for r in record["holdout"]["cells"]:
            print(f"  held-out {r['gains']:>10s}: {r['cell']}")
    print(
        f"wrote {cfg.out}/tune.json, tuned_gains.toml, tune.png, tune.md "
        f"({record['timings']['total_s']:.0f} s)"
    )
    return 0

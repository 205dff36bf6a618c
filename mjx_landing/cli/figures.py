"""``mjx-landing figures``: the paper's Fig. 3, 5, 6 and 7 from our own rollouts
(`mjx_landing.paper.figures`)."""

from __future__ import annotations

import argparse

from mjx_landing.cli import common

__all__ = ["FIGURES", "add_parser", "cmd_figures"]

FIGURES = ("fig3", "fig5", "fig6", "fig7")


def add_parser(subparsers) -> None:
    """Add the ``figures`` subcommand to ``subparsers``."""
    p = subparsers.add_parser("figures", help="the paper's Fig. 3, 5, 6, 7 from our own rollouts")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--only", nargs="+", default=None,
        help=f"a subset of {' '.join(FIGURES)} (default: all four)",
    )  # fmt: skip
    p.add_argument(
        "--seed", type=int, default=0, help="Fig. 7: master seed of its terrain (default: 0)"
    )
    p.add_argument(
        "--trial", type=int, default=0,
        help="Fig. 7: which terrain trial of Experiment 1 it walks (default: 0)",
    )  # fmt: skip
    p.add_argument(
        "--setup", default=None,
        help="named setup the rollouts run under (sweeps/setups/: default, paper) or "
        "FILE.toml (default: default)",
    )  # fmt: skip
    p.set_defaults(func=cmd_figures)


def cmd_figures(args: argparse.Namespace) -> int:
    from pathlib import Path

    which = args.only or list(FIGURES)
    bad = [w for w in which if w not in FIGURES]
    if bad:
        return common.fail(f"unknown figure {bad[0]!r}: use any of {', '.join(FIGURES)}.")
    for flag, v in (("--seed", args.seed), ("--trial", args.trial)):
        if not 0 <= v < 2**31:
            return common.fail(f"{flag} must be an integer within 0..2**31-1, got {v}.")
    from mjx_landing.campaign import setups
    from mjx_landing.errors import MjxLandingError

    try:
        setup = setups.load_setup(args.setup)
    except MjxLandingError as e:
        return common.fail(str(e))
    from mjx_landing.paper import figures

    out = Path(args.out)
    for p in figures.write_all(out, which, seed=args.seed, trial=args.trial, setup=setup):
        print(f"wrote {p} (and its CSV)")
    return 0

"""``mjx-landing tracking``: the paper's Fig. 6 (HAC's gain sets on HS+HAC) and Fig. 7 (FF
against HS+HAC) as statistics over many terrains (`analysis.tracking`), from one
resumable sweep in which every terrain is walked by all four rollouts."""

from __future__ import annotations

import argparse

from mjx_landing.cli import common
from mjx_landing.cli import sweep as sweep_cli

__all__ = ["EXPERIMENTS", "add_parser", "cmd_tracking", "tracking_spec"]

#: The terrain presets the command walks (Fig. 7 is on Experiment 1).
EXPERIMENTS = ("exp1", "exp2")


def add_parser(subparsers) -> None:
    """Add the ``tracking`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "tracking",
        help="Fig. 6 and Fig. 7 over many terrains: tracking errors of the gain sets and "
        "of FF against HS+HAC",
        description=(
            "Walk each terrain with HS+HAC at the large, proposed and small gain sets of "
            "Table I (Fig. 6) and with FF (Fig. 7 compares it with HS+HAC at the proposed "
            "gains), then compare the foot, CoM and ZMP tracking errors terrain by terrain: "
            "medians and paired differences with bootstrap intervals over terrains, "
            "Wilcoxon signed-rank tests (Holm-adjusted) and a verdict on each claim of the "
            "paper. Writes tracking.md/csv/png and the per-rollout results; resumable."
        ),
    )
    p.add_argument("--terrains", type=int, default=None,
                   help="terrains (default: 200 on an accelerator, 4 on a CPU)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="master seed (default: 0)")
    p.add_argument(
        "--experiment", choices=EXPERIMENTS, default="exp1",
        help="terrain preset (default: exp1, the terrain of Fig. 7)",
    )  # fmt: skip
    p.add_argument("--chunk-size", type=int, default=None, help="rollouts per chunk")
    sweep_cli.run_flags(p)
    p.set_defaults(func=cmd_tracking)


def tracking_spec(args: argparse.Namespace, terrains: int):
    """The sweep of both figures: FF once and HS+HAC at each gain set of Fig. 6 on every
    terrain (the sweep's gain sets apply to its HAC variant only)."""
    from mjx_landing.analysis import tracking
    from mjx_landing.campaign import spec

    base = {"experiments": [{"name": args.experiment, "terrain": args.experiment}]}
    common.setup_overrides(args, None, base, {})  # --layout picks the preset
    variants = list(dict.fromkeys([tracking.FIG7_BASELINE[0], tracking.HAC_VARIANT]))
    d = {
        "name": "tracking",
        "description": (
            f"Fig. 6 and Fig. 7 over terrains: {', '.join(variants)} at gain sets "
            f"{', '.join(tracking.FIG6_GAINS)} on {base['experiments'][0]['terrain']}."
        ),
        "seed": args.seed,
        "terrains": terrains,
        "variants": variants,
        "gains": list(tracking.FIG6_GAINS),
        "experiments": base["experiments"],
        "chunk_size": args.chunk_size or 64,
    }
    if getattr(args, "setup", None) is not None:
        d["setup"] = args.setup
    common.physics_into(args, d)
    return spec.SweepSpec.from_dict(d, "mjx-landing tracking")


def cmd_tracking(args: argparse.Namespace) -> int:
    from mjx_landing.analysis import tracking

    return sweep_cli.statistic_command(
        args,
        lambda n: tracking_spec(args, n),
        "Fig. 6 and Fig. 7 over terrains: tracking errors of the gain sets and of FF vs HS+HAC",
        "tracking",
        tracking.write_tracking,
        lambda s: f"{', '.join(s.variants)} (gains {', '.join(g.name for g in s.gains)})",
    )

"""``mjx-landing impacts``: the paper's Fig. 5 (section V-A) as a statistic, heel strike
against flat foot at the landing on one obstacle of random height and position, paired
over N terrains (`analysis.impacts`), from one resumable sweep."""

from __future__ import annotations

import argparse

from mjx_landing.cli import common
from mjx_landing.cli import sweep as sweep_cli

__all__ = ["add_parser", "cmd_impacts", "impacts_spec"]

#: The variants compared: flat foot, and heel strike at the sweep's heel angle.
VARIANTS = ("FF", "HS")
HEEL_ANGLE_DEG = 5.0


def add_parser(subparsers) -> None:
    """Add the ``impacts`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "impacts",
        help="Fig. 5 as a statistic: HS vs FF impacts over random obstacles",
        description=(
            "Walk FF and HS (heel angle 5 deg) over N terrains, each with one flat obstacle "
            "of random height and position under one landing (terrains/obstacles.toml: "
            "0.5-2 cm), and compare the impact peak force, velocity jump and impulse of "
            "that landing per obstacle-height bin: medians with bootstrap intervals over "
            "terrains, paired differences and a Wilcoxon signed-rank test. Writes "
            "impacts.md/csv/png and the per-rollout results; resumable."
        ),
    )
    p.add_argument("--terrains", type=int, default=None,
                   help="terrains (default: 200 on an accelerator, 4 on a CPU)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="master seed (default: 0)")
    p.add_argument(
        "--terrain", default="obstacles",
        help="terrain preset of kind 'obstacle' (default: obstacles)",
    )  # fmt: skip
    p.add_argument("--chunk-size", type=int, default=None, help="rollouts per chunk")
    sweep_cli.run_flags(p)
    p.set_defaults(func=cmd_impacts)


def impacts_spec(args: argparse.Namespace, terrains: int):
    """The sweep: FF and HS on ``terrains`` draws of one obstacle preset; `InvalidConfig`
    for a preset that is not of kind 'obstacle'."""
    from mjx_landing.campaign import spec
    from mjx_landing.errors import InvalidConfig
    from mjx_landing.plant.terrain import preset as preset_lib

    base = {"experiments": [{"name": "obstacles", "terrain": args.terrain}]}
    common.setup_overrides(args, None, base, {})  # --layout picks the preset
    terrain = base["experiments"][0]["terrain"]
    kind = preset_lib.load_preset(terrain).kind
    if kind != "obstacle":
        raise InvalidConfig(
            f"--terrain {terrain} is of kind {kind!r}; give a preset of kind 'obstacle' "
            "(obstacles, obstacle or such a FILE.toml)."
        )
    d = {
        "name": "impacts",
        "description": f"FF vs HS impacts at the obstacle landing on {terrain} (Fig. 5).",
        "seed": args.seed,
        "terrains": terrains,
        "variants": list(VARIANTS),
        "heel_angles_deg": [HEEL_ANGLE_DEG],
        "experiments": base["experiments"],
        "chunk_size": args.chunk_size or 64,
    }
    if getattr(args, "setup", None) is not None:
        d["setup"] = args.setup
    common.physics_into(args, d)
    return spec.SweepSpec.from_dict(d, "mjx-landing impacts")


def cmd_impacts(args: argparse.Namespace) -> int:
    from mjx_landing.analysis import impacts

    return sweep_cli.statistic_command(
        args,
        lambda n: impacts_spec(args, n),
        "Fig. 5 as a statistic: heel strike vs flat foot at an obstacle landing",
        "impacts",
        impacts.write_impacts,
        lambda s: f"{', '.join(s.variants)} (heel angle {HEEL_ANGLE_DEG:g} deg)",
    )

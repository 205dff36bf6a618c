"""``mjx-landing calibrate``: the swing-foot bandwidth of the ``paper`` setup, by the rule
of `analysis.calibration` on a calibration seed (evaluation runs use other seeds)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjx_landing.cli import common
from mjx_landing.cli import sweep as sweep_cli

__all__ = ["CALIBRATION_SEED", "DEFAULT_GRID", "add_parser", "calibration_spec", "cmd_calibrate"]

#: The seed kept for calibration: no evaluation in reports/ uses it.
CALIBRATION_SEED = 1
#: The fixed grid of swing-foot bandwidth factors, written down before any run
#: (docs/setups.md; `analysis.calibration.DEFAULT_GRID`).
DEFAULT_GRID = (1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0)


def add_parser(subparsers) -> None:
    """Add the ``calibrate`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "calibrate",
        help="choose the paper setup's swing-foot bandwidth by its calibration rule",
        description=(
            "Walk FF (flat foot, no HAC) on Experiment 2 terrains of the calibration seed at "
            "each swing-foot bandwidth factor of a fixed grid (one compiled program), and "
            "choose the smallest factor at which FF succeeds on at most --threshold of the "
            "terrains (analysis.calibration). Writes calibration.md/csv/png/json and the "
            "per-rollout results; resumable."
        ),
    )
    p.add_argument(
        "--terrains", type=int, default=None,
        help="terrains per factor (default: 200 on an accelerator, 8 on a CPU)",
    )  # fmt: skip
    p.add_argument(
        "--seed", type=int, default=CALIBRATION_SEED,
        help=f"calibration seed (default: {CALIBRATION_SEED}; evaluation uses other seeds)",
    )  # fmt: skip
    p.add_argument(
        "--grid", type=float, nargs="+", default=list(DEFAULT_GRID),
        help=f"bandwidth factors (default: {' '.join(f'{b:g}' for b in DEFAULT_GRID)})",
    )  # fmt: skip
    p.add_argument(
        "--threshold", type=float, default=0.10,
        help="largest FF success rate that qualifies (default: 0.10)",
    )  # fmt: skip
    p.add_argument("--terrain", default="exp2", help="terrain preset (default: exp2)")
    p.add_argument("--chunk-size", type=int, default=None, help="rollouts per chunk")
    sweep_cli.run_flags(p)
    p.set_defaults(func=cmd_calibrate)


def calibration_spec(args: argparse.Namespace, terrains: int):
    """The calibration's sweep: FF on the terrain at every factor of the grid."""
    from mjx_landing.campaign import spec

    d = {
        "name": "calibrate_swing_bandwidth",
        "description": "FF success against the swing-foot bandwidth factor (calibration).",
        "seed": args.seed,
        "terrains": terrains,
        "variants": ["FF"],
        "experiments": [{"name": args.terrain.removesuffix("_grid"), "terrain": args.terrain}],
        "swing_bandwidths": sorted(args.grid),
        "chunk_size": args.chunk_size or 64,
    }
    common.setup_overrides(args, None, d, {})  # --setup, --layout into d
    return spec.SweepSpec.from_dict(d, "mjx-landing calibrate")


def _writer(threshold: float):
    def write(df, out: Path, spec, title: str, head: dict, finalize) -> str:
        from mjx_landing.analysis import calibration

        meta = {**head, "terrains": spec.terrains, "terrain": spec.experiments[0].terrain}
        # What `report DIR` needs to write the same files again.
        finalize({"kind": "calibration", "title": title, "meta": meta, "threshold": threshold})
        rates = calibration.rates_from_results(df)
        choice = calibration.choose_factor(rates, threshold=threshold)
        paths = calibration.write_calibration(out, choice, meta)
        chosen = choice.factor
        line = (
            f"chosen swing-foot bandwidth factor: {chosen:g} (sweeps/setups/paper.toml: "
            f"[controller] swing_bandwidth = {chosen:g})"
            if chosen is not None
            else "no factor of the grid qualifies: widen the grid"
        )
        return f"wrote {', '.join(str(p) for p in paths)}\n{line}"

    return write


def cmd_calibrate(args: argparse.Namespace) -> int:
    from mjx_landing.campaign import workers
    from mjx_landing.errors import MjxLandingError

    if args.terrains is not None and args.terrains <= 0:
        return common.fail(f"--terrains must be a positive integer, got {args.terrains}.")
    if not 0.0 <= args.threshold < 1.0:
        return common.fail(f"--threshold must be within 0..1, got {args.threshold}.")
    if args.seed < 0:
        return common.fail(f"--seed must be an integer >= 0, got {args.seed}.")
    cluster = workers.Cluster(1, 0, None)
    try:
        build = lambda n: calibration_spec(args, n)  # noqa: E731
        s, _ = sweep_cli.spec_for_device(build, args.terrains, args, cluster, 8, 200)
    except MjxLandingError as e:
        return common.fail(str(e))
    factors = ", ".join(f"{b:g}" for b in s.swing_bandwidths)
    print(
        f"plan: FF on {s.experiments[0].terrain}, seed {s.seed}, {s.terrains} terrains x "
        f"factors {factors} ({s.n_rollouts} rollouts)"
    )
    title = "Calibration of the swing-foot bandwidth (paper setup)"
    return sweep_cli.run_sweep_command(s, Path(args.out), args, title, cluster,
                                       _writer(args.threshold))  # fmt: skip

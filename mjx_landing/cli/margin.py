"""``mjx-landing margin``: the robustness margin s50 of each variant, the terrain severity
at which it succeeds half the time (`analysis.margin`), from one resumable sweep over a
ladder of severities on the same terrains."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjx_landing.cli import common
from mjx_landing.cli import sweep as sweep_cli

__all__ = ["add_parser", "cmd_margin", "levels", "margin_spec"]


def add_parser(subparsers) -> None:
    """Add the ``margin`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "margin",
        help="robustness margin: success against terrain severity, s50 per variant",
        description=(
            "Walk each terrain at K severity levels s = 0 (flat) .. --max-severity (1 = the "
            "preset's ranges; the same random draws scaled by s) with every variant, fit "
            "success against s per variant, and report s50 (the severity at 50 %% success) "
            "with bootstrap intervals over terrains and paired differences between "
            "variants. Writes margin.md/csv/png and the per-rollout results; resumable."
        ),
    )
    p.add_argument(
        "--variants", nargs="+", default=["FF", "HS", "FF+HAC", "HS+HAC"],
        help="variants (default: FF HS FF+HAC HS+HAC)",
    )  # fmt: skip
    p.add_argument("--terrains", type=int, default=None,
                   help="terrains (default: 200 on an accelerator, 4 on a CPU)")  # fmt: skip
    p.add_argument("--levels", type=int, default=8, help="severity levels K (default: 8)")
    p.add_argument(
        "--max-severity", type=float, default=3.5,
        help="highest severity, levels evenly spaced from 0 (default: 3.5)",
    )  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="master seed (default: 0)")
    p.add_argument("--terrain", default="exp2", help="terrain preset (default: exp2)")
    p.add_argument("--gains", default=None, help=f"{common.GAINS_HELP} (default: proposed)")
    p.add_argument("--chunk-size", type=int, default=None, help="rollouts per chunk")
    p.add_argument(
        "--perturbations", default=None, metavar="SWEEP[:NAME,...]",
        help="also walk the ladder under the perturbations of a sweep file (e.g. "
        "sensitivity, or sensitivity:mu0.4,mass+10 for some of them): "
        "s50_sensitivity.md ranks the variants by s50 under each",
    )  # fmt: skip
    sweep_cli.run_flags(p)
    p.set_defaults(func=cmd_margin)


def perturbations_arg(text: str) -> list[dict]:
    """``SWEEP[:NAME,...]`` -> the perturbations (as spec tables) of that sweep file, all
    of them or the named ones; `InvalidConfig` for a name the file does not have."""
    from mjx_landing.campaign import spec
    from mjx_landing.config.perturbations import NOMINAL
    from mjx_landing.errors import InvalidConfig

    ref, _, names = text.partition(":")
    have = [p for p in spec.load_sweep(ref).perturbations if p.name != NOMINAL]
    if not have:
        raise InvalidConfig(f"--perturbations {ref}: that sweep has no perturbations.")
    want = [n.strip() for n in names.split(",") if n.strip()]
    unknown = sorted(set(want) - {p.name for p in have})
    if unknown:
        raise InvalidConfig(
            f"--perturbations: {ref} has no perturbation {', '.join(map(repr, unknown))}; "
            f"it has {', '.join(p.name for p in have)}."
        )
    return [p.to_spec() for p in have if not want or p.name in want]


def levels(k: int, s_max: float) -> list[float]:
    """K severities evenly spaced over [0, s_max], rounded to 4 decimals (their labels)."""
    from mjx_landing.analysis import margin

    return margin.severity_levels(k, s_max)


def margin_spec(args: argparse.Namespace, terrains: int):
    """The margin's sweep: one experiment per severity level, all on the same terrains
    (same preset name: the same random draws), tiles thick enough for the highest level."""
    from mjx_landing.analysis import margin
    from mjx_landing.campaign import spec
    from mjx_landing.config.gains import gain_set_arg
    from mjx_landing.plant.terrain import preset as preset_lib

    base = {"experiments": [{"name": "e", "terrain": args.terrain}]}
    common.setup_overrides(args, None, base, {})  # --layout picks the preset
    terrain = base["experiments"][0]["terrain"]
    exps = margin.severity_ladder(
        terrain, args.levels, args.max_severity, preset_lib.load_with_overrides
    )
    d = {
        "name": "margin",
        "description": f"Success against severity on {terrain} (robustness margin s50).",
        "seed": args.seed,
        "terrains": terrains,
        "variants": list(args.variants),
        "experiments": exps,
        "chunk_size": args.chunk_size or 64,
    }
    if args.gains is not None:
        d["gains"] = [gain_set_arg(args.gains).to_spec()]
    if getattr(args, "setup", None) is not None:
        d["setup"] = args.setup
    common.physics_into(args, d)
    if getattr(args, "perturbations", None):
        d["perturbations"] = perturbations_arg(args.perturbations)
    return spec.SweepSpec.from_dict(d, "mjx-landing margin")


def _write(df, out: Path, spec, title: str, head: dict, finalize) -> str:
    from mjx_landing.analysis import sensitivity

    sev = {e.name: float(e.overrides_dict["severity"]) for e in spec.experiments}
    meta = {**head, "terrain": spec.experiments[0].terrain}
    # What `report DIR` needs to write the same files again.
    finalize({"kind": "margin", "title": title, "meta": meta, "severities": sev})
    paths = sensitivity.write_margin_run(out, df, sev, meta)
    text = (out / "margin.md").read_text()
    if (out / "s50_sensitivity.md").exists() and len(paths) > 3:
        text += "\n" + (out / "s50_sensitivity.md").read_text()
    return f"wrote {', '.join(str(p) for p in paths)}\n" + text


def cmd_margin(args: argparse.Namespace) -> int:
    from mjx_landing.campaign import workers
    from mjx_landing.errors import MjxLandingError

    if args.terrains is not None and args.terrains <= 0:
        return common.fail(f"--terrains must be a positive integer, got {args.terrains}.")
    if not 2 <= args.levels <= 64:
        return common.fail(f"--levels must be an integer within 2..64, got {args.levels}.")
    if not 0.0 < args.max_severity <= 10.0:
        return common.fail(f"--max-severity must be within (0, 10], got {args.max_severity}.")
    if args.seed < 0:
        return common.fail(f"--seed must be an integer >= 0, got {args.seed}.")
    cluster = workers.Cluster(1, 0, None)
    try:
        build = lambda n: margin_spec(args, n)  # noqa: E731
        s, _ = sweep_cli.spec_for_device(build, args.terrains, args, cluster, 4, 200)
    except MjxLandingError as e:
        return common.fail(str(e))
    print(f"plan: {', '.join(s.variants)} on {s.experiments[0].terrain}, seed {s.seed}, "
          f"{s.terrains} terrains x severities "
          f"{', '.join(e.name[1:] for e in s.experiments)} ({s.n_rollouts} rollouts)")  # fmt: skip
    title = "Robustness margin: success against terrain severity"
    return sweep_cli.run_sweep_command(s, Path(args.out), args, title, cluster, _write)

"""``mjx-landing doe``: the command line of the design of experiments over the HAC gains.

The design, analysis and files are `mjx_landing.tuning.doe`'s; this module parses and
checks the arguments, and imports JAX and the simulator (`mjx_landing.sim.runner`) only
after every one of them has been checked.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from mjx_landing.errors import InvalidConfig
from mjx_landing.tuning import doe

__all__ = ["add_parser", "cmd_doe"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``doe`` subcommand to ``subparsers`` (of `mjx_landing.cli.build_parser`)."""
    p = subparsers.add_parser(
        "doe", help="design of experiments over the HAC admittance gains (resumable)"
    )
    # --design is checked by cmd_doe (not argparse choices=) so that a bad value is an
    # InvalidConfig sentence like every other argument error.
    p.add_argument(
        "--design", default="lhs", help=f"design type: {', '.join(doe.DESIGNS)} (default lhs)"
    )
    p.add_argument(
        "--points",
        type=int,
        default=None,
        help="design points, required by lhs and sobol (no default); factorial, fracfact "
        "and ccd have the size their definition gives (if given, it must match)",
    )
    p.add_argument("--terrains", type=int, default=8, help="terrains per point (default 8)")
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the design and the terrains, >= 0 (default 0; the confirmation uses "
        "seed + the config's [confirm] seed_offset)",
    )
    p.add_argument("--out", required=True, help="output directory (required; resumable)")
    p.add_argument(
        "--config",
        default=None,
        help="DOE config: a .toml path or a name in sweeps/ (default sweeps/doe.toml)",
    )
    p.add_argument(
        "--terrain",
        default=None,
        help="terrain preset name or .toml path (default: the config's terrain, else exp2)",
    )
    p.add_argument(
        "--variant",
        default=None,
        help="FF+HAC or HS+HAC (default: the config's variant, else HS+HAC)",
    )
    p.add_argument(
        "--batch",
        type=int,
        default=64,
        help="rollouts per batch (default 64), cut to whole terrains",
    )
    p.add_argument(
        "--confirm-terrains",
        type=int,
        default=None,
        help="terrains of the confirmation run, >= 0 (default: --terrains; 0 skips it)",
    )
    p.add_argument(
        "--setup", default=None,
        help="named setup the rollouts run under (sweeps/setups/: default, paper) or FILE.toml "
        "(default: default)",
    )  # fmt: skip
    p.add_argument(
        "--response", default=None,
        help="what the DOE models: errors (success GLM and error surfaces) or s50 (the "
        "robustness margin over a severity ladder, as mjx-landing margin) (default: the "
        "config's [analysis] response, else errors)",
    )  # fmt: skip
    p.add_argument(
        "--levels", type=int, default=None,
        help="s50: severity levels K, 2..64 (default: the config's [analysis] levels, else 6)",
    )  # fmt: skip
    p.add_argument(
        "--max-severity", type=float, default=None,
        help="s50: highest severity, levels evenly spaced from 0, (0, 10] (default: the "
        "config's [analysis] max_severity, else 3.5)",
    )  # fmt: skip
    p.add_argument("--dry-run", action="store_true", help="print the plan, run nothing")
    p.add_argument(
        "--estimate",
        type=float,
        default=None,
        help="seconds per rollout, for the dry run's time estimate (default: none)",
    )
    p.set_defaults(func=cmd_doe)
    return p


def _check_args(args: argparse.Namespace) -> str:
    """Every check that needs no config; returns the design type."""
    design = doe.check_design(args.design)
    if args.points is not None:
        doe.check_count(args.points)
    doe.check_count(args.terrains, "--terrains")
    doe.check_count(args.batch, "--batch")
    if args.confirm_terrains is not None and args.confirm_terrains < 0:
        raise InvalidConfig(
            f"--confirm-terrains must be an integer >= 0 (0 skips it), got {args.confirm_terrains}."
        )
    if args.seed < 0:
        raise InvalidConfig(f"--seed must be an integer >= 0, got {args.seed}.")
    if args.estimate is not None and not args.estimate > 0:
        raise InvalidConfig(
            f"--estimate must be a positive number of seconds, got {args.estimate}."
        )
    return design


def cmd_doe(args: argparse.Namespace) -> int:
    """``mjx-landing doe``: every argument is checked before JAX is imported.

    Raises :class:`InvalidConfig` (one sentence) for bad input.
    """
    design = _check_args(args)
    cfg = doe.load_config(
        args.config,
        terrain=args.terrain,
        variant=args.variant,
        response=args.response,
        levels=args.levels,
        max_severity=args.max_severity,
    )
    if args.setup is not None:
        cfg = dataclasses.replace(cfg, setup=args.setup)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InvalidConfig(f"--out {out} exists and is not a directory; use another --out.")
    coded = doe.make_design(cfg, design, args.points, args.seed)  # checks sizes, before JAX
    chunk = doe.chunk_size_for(args.batch, len(coded))
    spec = doe.design_spec(cfg, coded, args.terrains, args.seed, chunk)  # checks the setup
    common = dict(
        design=design,
        points=args.points,
        terrains=args.terrains,
        seed=args.seed,
        out=out,
        confirm_terrains=args.confirm_terrains,
        seconds_per_rollout=args.estimate,
    )
    if args.dry_run:
        doe.run_doe(cfg, run_chunk=lambda jobs: None, batch=args.batch, dry_run=True, **common)
        return 0

    import jax

    from mjx_landing.sim import runner as experiment

    d = jax.devices()[0]
    device = f"{d.platform}:{d.device_kind}"
    print(f"device: {device} ({len(jax.devices())} device(s))", flush=True)
    runners: dict[int, Any] = {}

    def runner(b: int):
        if b not in runners:
            runners[b] = experiment.ChunkRunner(
                b, wcfg=spec.wbc_config(), params=spec.physics_params()
            )
        return runners[b]

    bd = doe.stage_chunk_size(out / "design", chunk)  # a resumed folder keeps its chunk size
    bc = doe.stage_chunk_size(out / "confirm", chunk)
    meta = {"command": " ".join(sys.argv), "device": device, "gpu": d.platform != "cpu"}
    res = doe.run_doe(
        cfg,
        run_chunk=runner(bd),
        confirm_run_chunk=runner(bc),
        batch=args.batch,
        meta=meta,
        **common,
    )
    assert res is not None
    rec = res.recommendation
    print("recommended gains: " + ", ".join(f"{k} = {rec.gains[k]:.4g}" for k in doe.GAIN_KEYS))
    key = "s50" if cfg.is_s50 else "success"
    print(f"predicted {key} {rec.predicted[key]:.3f} (proposed {rec.proposed_predicted[key]:.3f})")
    if isinstance(res.confirm, doe.S50Confirm):
        pr = res.confirm.paired
        print(
            f"confirmation: s50(best) - s50(proposed) = {pr['diff']:+.3f} "
            f"[{pr['lo']:+.3f}, {pr['hi']:+.3f}], p = {pr['p_value']:.3g}"
        )
    elif res.confirm is not None:
        print(f"confirmation: {res.confirm.mcnemar}")
    print("wrote " + ", ".join(str(p) for p in res.files.values()))
    return 0

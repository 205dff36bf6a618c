"""Table II rollouts with other QP settings, against a reference run's verdicts.

    python benchmarks/qp_iterations_check.py --terrains 100 \
        --variant qp_iterations=4,qp_unroll=4,qp_split=True \
        --out out/qp4 --reference reports/table2_gpu_h200_n500/results.parquet

Fewer warm-started interior-point iterations per control tick, or a cheaper
factorization, make the loop faster (`benchmarks/profile_scan.py`); such a lever is only
worth taking if it keeps the verdicts. This runs `sweeps/table2.toml` at `--terrains` per
experiment, in one chunk that mixes both experiments, with the `wbc.WBCConfig` fields of
`--variant` (as in profile_scan.py). It then pairs the rollouts
with the reference results (same seed, so the same terrain ids) and prints the verdicts
that differ and the largest metric differences. It is resumable like any sweep.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pandas as pd  # noqa: E402

METRICS = (
    "com_error_rms_m",
    "zmp_error_rms_m",
    "foot_z_error_m",
    "foot_placement_error_max_m",
    "impact_peak_force_n",
)


def compare(ref: pd.DataFrame, new: pd.DataFrame) -> pd.DataFrame:
    """Rollouts of both, paired by (experiment, variant, trial); prints the summary: the
    verdicts that differ, an exact McNemar test on them, the success counts per cell, and
    per metric the relative differences over the rollouts that succeed in both."""
    from scipy.stats import binomtest

    key = ["experiment", "variant", "trial"]
    m = ref.merge(new, on=key, suffixes=("_ref", "_new"))
    if not (m["terrain_id_ref"] == m["terrain_id_new"]).all():
        raise SystemExit("the runs walked different terrains (another seed or preset?)")
    same = m["success_ref"] == m["success_new"]
    print(f"{len(m)} paired rollouts, verdicts equal on {int(same.sum())}")
    cols = key + ["success_ref", "success_new", "failure_mode_ref", "failure_mode_new"]
    if (~same).any():
        print(m.loc[~same, cols].to_string(index=False))
        lost = int((m["success_ref"] & ~m["success_new"]).sum())
        won = int((~m["success_ref"] & m["success_new"]).sum())
        p = binomtest(lost, lost + won, 0.5).pvalue
        print(f"only the reference succeeds: {lost}, only the new run: {won}; exact McNemar "
              f"p = {p:.3g}")  # fmt: skip
    cells = m.groupby(["experiment", "variant"]).agg(
        reference=("success_ref", "sum"), new=("success_new", "sum"), n=("success_new", "size")
    )
    print(cells.to_string())
    both = m[m["success_ref"] & m["success_new"]]
    for c in METRICS:
        rel = (both[f"{c}_new"] - both[f"{c}_ref"]).abs() / both[f"{c}_ref"].abs()
        print(f"{c} (both succeed, {len(both)}): medians {both[f'{c}_ref'].median():.4g} and "
              f"{both[f'{c}_new'].median():.4g}; relative difference median {rel.median():.2%}, "
              f"p90 {rel.quantile(0.9):.2%}, max {rel.max():.3g}")  # fmt: skip
    return m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--terrains", type=int, default=1, help="terrains per experiment")
    ap.add_argument(
        "--variant",
        default="qp_iterations=4,qp_unroll=4",
        help="WBCConfig fields of this run, e.g. qp_iterations=4,qp_split=True",
    )
    ap.add_argument("--out", required=True, help="sweep folder of this run")
    ap.add_argument("--reference", default=None, help="results.parquet of a reference run")
    ap.add_argument(
        "--compare-only",
        action="store_true",
        help="run nothing: compare --out's results.parquet with --reference",
    )
    args = ap.parse_args(argv)
    if args.compare_only:
        if not args.reference:
            ap.error("--compare-only needs --reference")
        compare(
            pd.read_parquet(args.reference), pd.read_parquet(Path(args.out) / "results.parquet")
        )
        return 0

    from benchmarks.profile_scan import parse_variant
    from mjx_landing import campaign as sweep
    from mjx_landing.control import wbc
    from mjx_landing.sim import runner as experiment

    wcfg = wbc.WBCConfig(**parse_variant(args.variant))
    spec = sweep.load_sweep("sweeps/table2.toml", overrides={"terrains": args.terrains})
    n = len(spec.experiments) * len(spec.configs()) * args.terrains
    spec = dataclasses.replace(spec, chunk_size=n, mix_experiments=True)
    runner = experiment.ChunkRunner(n, wcfg=wcfg, experiments=spec.experiments)
    t0 = time.perf_counter()
    df = sweep.run_sweep(spec, args.out, runner)
    print(f"{len(df)} rollouts with {args.variant} in "
          f"{time.perf_counter() - t0:.1f} s", flush=True)  # fmt: skip
    df.to_parquet(Path(args.out) / "results_qp.parquet")
    print(df.groupby(["experiment", "variant"])["success"].agg(["sum", "count"]))
    if args.reference:
        compare(pd.read_parquet(args.reference), df)
    return 0


if __name__ == "__main__":
    sys.exit(main())

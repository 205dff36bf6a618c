"""Why does the no-HAC baseline survive Experiment 2? Success against swing-foot gain and
terrain severity (a study script, not a test).

    python benchmarks/baseline_sensitivity.py --terrains 64 --out out/sens \
        [--bandwidth 1 2] [--severity 1 1.5 2] [--variants FF HS FF+HAC HS+HAC]
        [--chunk 1024] [--seed 0]

The paper (section IV-A) blames an early contact: the swing-foot task (4) still drives
the foot towards x_d, below the obstacle's surface, and the contact force this makes
"becomes larger as the control gain used gets higher". Two factors probe that:

* ``--bandwidth s``: the swing-foot task's K_p times s^2 and K_v times s (translation and
  rotation; the damping ratio stays), s = 1 being `wbc.WBCConfig`'s defaults;
* ``--severity f``: Experiment 2's height and tilt ranges times f (f = 1: 0-3 cm, 0-5 deg).
  Every severity draws the same random numbers per trial (same preset name), so heights
  and tilts scale together (common random numbers).

Each bandwidth is one resumable sweep under ``OUT/bw{s}`` (one compile per bandwidth with
the persistent compile cache; the severities share the program). Writes ``OUT/summary.csv``
and ``OUT/summary.md``: success ``k/n`` with Wilson 95% intervals per bandwidth,
severity and variant, and the exact McNemar test of each +HAC variant against its twin.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pandas as pd  # noqa: E402

from mjx_landing import campaign as sweep  # noqa: E402
from mjx_landing.analysis import stats
from mjx_landing.cli import common  # noqa: E402
from mjx_landing.plant import terrain as terrain_lib  # noqa: E402


def _spec(args, severities):
    base = terrain_lib.load_preset("exp2")
    exps = []
    for f in severities:
        h = [base.height_range[0] * f, base.height_range[1] * f]
        t = [base.tilt_range_deg[0] * f, base.tilt_range_deg[1] * f]
        exps.append(
            {
                "name": f"sev{f:g}",
                "terrain": "exp2",
                "overrides": {"height_range": h, "tilt_range_deg": t},
            }
        )
    return sweep.load_sweep(
        "table2",
        overrides={
            "name": "baseline_sensitivity",
            "seed": args.seed,
            "terrains": args.terrains,
            "variants": args.variants,
            "experiments": exps,
            "chunk_size": args.chunk,
        },
    )


def _markdown(df: pd.DataFrame) -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        cells = [f"{v:.3g}" if isinstance(v, float) else str(v) for v in row]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--terrains", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--bandwidth", type=float, nargs="+", default=[1.0, 2.0])
    ap.add_argument("--severity", type=float, nargs="+", default=[1.0, 1.5, 2.0])
    ap.add_argument("--variants", nargs="+", default=["FF", "HS", "FF+HAC", "HS+HAC"])
    ap.add_argument("--chunk", type=int, default=64)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    if any(s <= 0 for s in args.bandwidth) or any(f < 0 for f in args.severity):
        ap.error("--bandwidth factors must be > 0 and --severity factors >= 0 (0: flat)")
    spec = _spec(args, args.severity)  # validated before anything compiles
    common.enable_compile_cache()
    from mjx_landing.control import wbc
    from mjx_landing.sim import runner as experiment

    out = Path(args.out)
    d = wbc.WBCConfig()
    frames = []
    for s in args.bandwidth:
        wcfg = wbc.WBCConfig(
            foot_kp=d.foot_kp * s**2,
            foot_kd=d.foot_kd * s,
            foot_kp_rot=d.foot_kp_rot * s**2,
            foot_kd_rot=d.foot_kd_rot * s,
        )
        runner = experiment.ChunkRunner(
            sweep.largest_chunk(spec), wcfg=wcfg, experiments=spec.experiments
        )
        t0 = time.perf_counter()
        df = sweep.run_sweep(spec, out / f"bw{s:g}", runner, meta={"wcfg": wcfg.__dict__})
        print(f"bandwidth x{s:g}: {len(df)} rollouts in {time.perf_counter() - t0:.0f} s")
        frames.append(df.assign(bandwidth=s))
    df = pd.concat(frames, ignore_index=True)
    rows = []
    for (s, exp, var), g in df.groupby(["bandwidth", "experiment", "variant"], sort=False):
        k, n = int(g.success.sum()), len(g)
        lo, hi = stats.proportion_ci(k, n)
        modes = g.failure_mode[~g.success].value_counts().to_dict()
        rows.append(
            {
                "bandwidth": s,
                "severity": exp,
                "variant": var,
                "k": k,
                "n": n,
                "cell": stats.format_cell(k, n, lo, hi),
                "failures": ", ".join(f"{m} {c}" for m, c in modes.items()),
                "median_peak_force_n": float(g.impact_peak_force_n.median()),
            }
        )
    summary = pd.DataFrame(rows)
    tests = []
    for (s, exp), g in df.groupby(["bandwidth", "experiment"], sort=False):
        for a, b in (("FF+HAC", "FF"), ("HS+HAC", "HS")):
            ga, gb = g[g.variant == a], g[g.variant == b]
            if ga.empty or gb.empty:
                continue
            m = ga.merge(gb, on="terrain_id", suffixes=("_a", "_b"))
            r = stats.mcnemar_exact(m.success_a, m.success_b, a_label=a, b_label=b)
            tests.append(
                {
                    "bandwidth": s,
                    "severity": exp,
                    "test": f"{a} vs {b}",
                    "only +HAC": r.b10,
                    "only without": r.b01,
                    "pairs": r.n_pairs,
                    "p": r.p_value,
                }
            )
    out.mkdir(parents=True, exist_ok=True)
    summary.to_csv(out / "summary.csv", index=False)
    tdf = pd.DataFrame(tests)
    tdf.to_csv(out / "mcnemar.csv", index=False)
    wide = summary.pivot_table(
        index=["bandwidth", "severity"], columns="variant", values="cell", aggfunc="first"
    )
    text = "# Baseline sensitivity: swing-foot bandwidth x terrain severity\n\n"
    text += _markdown(wide.reset_index()) + "\n" + _markdown(tdf) + "\n"
    (out / "summary.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Where the scanned rollout's device time goes, part by part (a script, not a test).

    python benchmarks/profile_scan.py [--batch 8192] [--ticks 200] \
        [--variant qp_iterations=5 --variant qp_iterations=4,qp_unroll=4] [--no-trace]

`benchmarks/profile_tick.py` times the parts of a tick as separate programs, which fuse
differently from the real loop. This script times the real loop instead: the bench's
program (`mjx_landing.sim.bench.programs`: HS+HAC on Experiment 2 terrains, one compiled
scan), run once under `jax.profiler`. Every device op it ran is attributed to the part
of the tick whose `jax.named_scope` it carries (`rollout.make_tick`, `wbc.control`:
measure, refs, build_qp, qp_solve, torques, physics, monitor), through the `op_name`
metadata of the compiled HLO. Ops with none of those labels (the scan's own
bookkeeping, the schedule slice) are "other".

On a GPU, set XLA_FLAGS=--xla_gpu_enable_command_buffer= so that each kernel is traced
under its own op rather than inside a CUDA graph. Per variant it prints the
wall time of the loop, the physics-only program's time for the same number of physics
steps, and the share of traced device time per part, with its kernel launches per tick
and its costliest ops. A variant is a comma-separated list of `wbc.WBCConfig` fields;
`--no-trace` only times them (for runs under other XLA flags).
"""

from __future__ import annotations

import argparse
import collections
import glob
import re
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402

from mjx_landing.control import wbc
from mjx_landing.sim import bench  # noqa: E402

PARTS = ("measure", "refs", "build_qp", "qp_solve", "torques", "physics", "monitor")
_PART_RE = re.compile(r"\b(" + "|".join(PARTS) + r")\b")


def op_parts(hlo_text: str) -> tuple[dict[str, str], dict[str, str]]:
    """Instruction name -> part of the tick, and -> op_name, from the compiled HLO."""
    out, names = {}, {}
    for line in hlo_text.splitlines():
        m = re.match(r"\s*(?:ROOT\s+)?%?([\w.\-]+)\s*=", line)
        if not m:
            continue
        name = re.search(r'op_name="([^"]*)"', line)
        names[m.group(1)] = name.group(1) if name else ""
        part = "other"
        if re.search(r"\s(while|conditional|call)\(", line):
            part = None  # a control-flow op: its time is that of the ops it runs
        elif name:
            hit = _PART_RE.search(name.group(1))  # the outermost label wins
            if hit:
                part = hit.group(1)
        out[m.group(1)] = part
    return out, names


def device_time_by_part(trace_dir: str, parts: dict[str, str]):
    """Seconds of traced device ops per part (GPU: the 'XLA Ops' line; CPU: every
    thread's thunks, which may overlap), launches per part, and seconds and launches per
    (part, op)."""
    from jax.profiler import ProfileData

    path = sorted(glob.glob(f"{trace_dir}/**/*.xplane.pb", recursive=True))[-1]
    pd = ProfileData.from_file(path)
    lines = []
    for plane in pd.planes:
        for line in plane.lines:
            lines.append((plane.name, line.name, line))
    ops_lines = [ln for p, n, ln in lines if n == "XLA Ops" and "GPU" in p]
    use = ops_lines or [ln for _, _, ln in lines]
    acc, count = collections.Counter(), collections.Counter()
    per_op, per_op_n = collections.Counter(), collections.Counter()
    for line in use:
        for ev in line.events:
            stats = dict(ev.stats)
            op = stats.get("hlo_op")
            part = parts.get(op, "other") if op is not None else None
            if part is not None:
                acc[part] += ev.duration_ns * 1e-9
                count[part] += 1
                per_op[(part, op)] += ev.duration_ns * 1e-9
                per_op_n[(part, op)] += 1
    return dict(acc), count, per_op, per_op_n


def compile_and_time(fn, args):
    """(compile seconds, seconds of the second run, the compiled program)."""
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    return compile_s, time.perf_counter() - t0, compiled


def traced(compiled, args):
    """`device_time_by_part` of one more run of `compiled` under jax.profiler."""
    parts, _ = op_parts(compiled.as_text())
    with tempfile.TemporaryDirectory() as tmp:
        jax.profiler.start_trace(tmp)
        jax.block_until_ready(compiled(*args))
        jax.profiler.stop_trace()
        return device_time_by_part(tmp, parts)


def parse_variant(text: str) -> dict:
    """'qp_iterations=4,qp_unroll=4' -> WBCConfig overrides (ints, floats or bools)."""
    from mjx_landing.campaign.settings import parse_fields

    return parse_fields(text)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=8192)
    ap.add_argument("--ticks", type=int, default=200)
    ap.add_argument(
        "--variant",
        action="append",
        default=None,
        help="WBCConfig overrides, e.g. qp_iterations=4,qp_unroll=4 (repeat)",
    )
    ap.add_argument("--no-trace", action="store_true", help="time only, no profiler trace")
    ap.add_argument(
        "--physics",
        default="",
        help="MJX solver caps of every variant, e.g. solver_iterations=4,ls_iterations=4",
    )
    args = ap.parse_args(argv)
    B, T = args.batch, args.ticks
    variants = args.variant or ["qp_iterations=5"]
    from mjx_landing.campaign import settings

    caps = parse_variant(args.physics) if args.physics else {}
    params = settings.physics_params(caps, "--physics")  # the defaults for no caps
    dev = jax.devices()[0]
    print(
        f"device {dev.platform}:{dev.device_kind}, batch {B}, {T} control ticks, "
        f"physics {caps or 'defaults'}",
        flush=True,
    )
    t_phys = None
    for text in variants:
        wcfg = wbc.WBCConfig(**parse_variant(text))
        progs = bench.programs(B, ticks=T, physics_steps=2 * T, wcfg=wcfg, params=params)
        if t_phys is None:
            _, t_phys, c = compile_and_time(progs.physics, progs.physics_args)
            print(f"physics only, {2 * T} steps: {t_phys:.3f} s", flush=True)
            if not args.no_trace:
                pacc, pcount, _, _ = traced(c, progs.physics_args)
                busy = sum(pacc.values())
                print(
                    f"  physics only: traced device time {busy:.3f} s, "
                    f"{sum(pcount.values()) / T:.0f} launches per tick",
                    flush=True,
                )
        compile_s, wall, compiled = compile_and_time(progs.full, progs.full_args)
        sim_s = B * T * 1e-3 / wall
        print(
            f"\n{text}: compile {compile_s:.0f} s, loop {wall:.3f} s "
            f"({sim_s:.1f} sim-s/s), physics-only equivalent {t_phys:.3f} s, "
            f"controller share {1 - t_phys / wall:.0%}",
            flush=True,
        )
        if args.no_trace:
            continue
        _, names = op_parts(compiled.as_text())
        acc, count, per_op, per_op_n = traced(compiled, progs.full_args)
        total = sum(acc.values()) or float("nan")
        print(
            f"  traced device time {total:.3f} s ({1 - total / wall:.0%} of the loop idle), "
            f"{sum(count.values()) / T:.0f} launches per tick"
        )
        for name in (*PARTS, "other"):
            if name in acc:
                print(
                    f"  {name:10s} {acc[name]:8.3f} s  {acc[name] / total:6.1%}  "
                    f"{count[name] / T:6.0f} launches/tick"
                )
        for part in ("qp_solve", "physics", "other"):
            top = sorted(((s_, k) for k, s_ in per_op.items() if k[0] == part), reverse=True)
            for sec, key in top[:8]:
                n = per_op_n[key]
                print(
                    f"    {part}: {key[1]} {sec:.3f} s, {n / T:.0f}/tick, "
                    f"{sec / n * 1e6:.1f} us each  {names.get(key[1], '')[-90:]}"
                )
        sys.stdout.flush()


if __name__ == "__main__":
    main()

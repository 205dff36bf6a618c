"""Where the scanned rollout's device time goes, part by part (a script, not a test).

    python benchmarks/profile_scan.py [--batch 8192] [--ticks 200] [--qp-iterations 5 4]

`benchmarks/profile_tick.py` times the parts of a tick as separate programs, which fuse
differently from the real loop. This script times the real loop instead: the bench's
program (`mjx_landing.bench.programs`: HS+HAC on Experiment 2 terrains, one compiled
scan), run once under `jax.profiler`. Every device op it ran is attributed to the part
of the tick whose `jax.named_scope` it carries (`rollout.make_tick`, `wbc.control`:
measure, refs, build_qp, qp_solve, torques, physics, monitor), through the `op_name`
metadata of the compiled HLO. Ops with none of those labels (the scan's own
bookkeeping, the schedule slice) are "other".

On a GPU, set XLA_FLAGS=--xla_gpu_enable_command_buffer= so that each kernel is traced
under its own op rather than inside a CUDA graph. Per QP iteration count it prints the
wall time of the loop, the physics-only program's time for the same number of physics
steps, and the share of traced device time per part.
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

from mjx_landing import bench, wbc  # noqa: E402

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
    thread's thunks, which may overlap), and per op of the part 'other'."""
    from jax.profiler import ProfileData

    path = sorted(glob.glob(f"{trace_dir}/**/*.xplane.pb", recursive=True))[-1]
    pd = ProfileData.from_file(path)
    lines = []
    for plane in pd.planes:
        for line in plane.lines:
            lines.append((plane.name, line.name, line))
    ops_lines = [ln for p, n, ln in lines if n == "XLA Ops" and "GPU" in p]
    use = ops_lines or [ln for _, _, ln in lines]
    acc, other = collections.Counter(), collections.Counter()
    for line in use:
        for ev in line.events:
            stats = dict(ev.stats)
            op = stats.get("hlo_op")
            part = parts.get(op, "other") if op is not None else None
            if part is not None:
                acc[part] += ev.duration_ns * 1e-9
            if part == "other":
                other[op] += ev.duration_ns * 1e-9
    return dict(acc), other


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=8192)
    ap.add_argument("--ticks", type=int, default=200)
    ap.add_argument("--qp-iterations", type=int, nargs="+", default=[5])
    args = ap.parse_args(argv)
    B, T = args.batch, args.ticks
    dev = jax.devices()[0]
    print(f"device {dev.platform}:{dev.device_kind}, batch {B}, {T} control ticks", flush=True)
    t_phys = None
    for it in args.qp_iterations:
        progs = bench.programs(
            B, ticks=T, physics_steps=2 * T, wcfg=wbc.WBCConfig(qp_iterations=it)
        )
        if t_phys is None:
            c = progs.physics.lower(*progs.physics_args).compile()
            jax.block_until_ready(c(*progs.physics_args))
            t0 = time.perf_counter()
            jax.block_until_ready(c(*progs.physics_args))
            t_phys = time.perf_counter() - t0
            print(f"physics only, {2 * T} steps: {t_phys:.3f} s", flush=True)
        t0 = time.perf_counter()
        compiled = progs.full.lower(*progs.full_args).compile()
        compile_s = time.perf_counter() - t0
        jax.block_until_ready(compiled(*progs.full_args))
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*progs.full_args))
        wall = time.perf_counter() - t0
        parts, names = op_parts(compiled.as_text())
        with tempfile.TemporaryDirectory() as tmp:
            jax.profiler.start_trace(tmp)
            jax.block_until_ready(compiled(*progs.full_args))
            jax.profiler.stop_trace()
            acc, other = device_time_by_part(tmp, parts)
        total = sum(acc.values()) or float("nan")
        sim_s = B * T * 1e-3 / wall
        print(
            f"\nQP iterations {it}: compile {compile_s:.0f} s, loop {wall:.3f} s "
            f"({sim_s:.1f} sim-s/s), physics-only equivalent {t_phys:.3f} s, "
            f"controller share {1 - t_phys / wall:.0%}; traced device time {total:.3f} s"
        )
        for name in (*PARTS, "other"):
            if name in acc:
                print(f"  {name:10s} {acc[name]:8.3f} s  {acc[name] / total:6.1%}")
        for op, sec in other.most_common(6):
            print(f"    other: {op} {sec:.3f} s  {names.get(op, '')[:100]}")
        sys.stdout.flush()


if __name__ == "__main__":
    main()

"""Where one control tick's time goes (a script, not a test).

    python benchmarks/profile_tick.py [--batch 32] [--reps 20] [--terrain exp2]

Times, as separate jit(vmap) programs at one batch size on jax.devices()[0], the parts
of `rollout.make_tick`: two plain physics steps (the physics-only baseline), the
position/velocity stages, `measure_mjx`, the references (`walk_refs`, HAC included),
building the QP, solving it warm-started, the torques, and the whole tick. Separate
programs fuse less than the scanned tick, so the parts need not add up to the tick
exactly; the point is which part dominates. Median of `--reps` calls after a warm-up.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import mjx  # noqa: E402

from mjx_landing.control import controller as ctl  # noqa: E402
from mjx_landing.control import qp as qp_lib  # noqa: E402
from mjx_landing.control import wbc
from mjx_landing.plant import terrain as terrain_lib  # noqa: E402
from mjx_landing.plant.robot import measure_mjx  # noqa: E402
from mjx_landing.sim import rollout  # noqa: E402
from mjx_landing.sim.walk import WalkSetup  # noqa: E402


def _median_s(fn, *args, reps):
    jax.block_until_ready(fn(*args))
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--terrain", default="exp2", help="terrain preset, or 'flat'")
    ap.add_argument("--qp-iterations", type=int, default=None)
    ap.add_argument("--solver-iterations", type=int, default=None, help="MJX Newton iterations")
    ap.add_argument("--ls-iterations", type=int, default=None, help="MJX line-search iterations")
    ap.add_argument(
        "--parts", default="all", help="comma-separated prefixes of the parts to time, or 'all'"
    )
    args = ap.parse_args(argv)

    kw = {}
    if args.qp_iterations:
        kw["wcfg"] = wbc.WBCConfig(qp_iterations=args.qp_iterations)
    B = args.batch
    base = WalkSetup.create("HS", 10, hac=True, **kw)
    if args.terrain == "flat":
        setup = base
        m_axis = None
    else:
        preset = terrain_lib.load_preset(args.terrain)
        m_c, layout, ids = terrain_lib.build_terrain_model(
            preset, base.plan.footstep_pos, base.plan.footstep_foot
        )
        setup = WalkSetup.create("HS", 10, hac=True, m_c=m_c, **kw)
        samples = terrain_lib.sample_batch(preset, layout, 0, np.arange(B))
    if args.solver_iterations:
        setup.m_c.opt.iterations = args.solver_iterations
    if args.ls_iterations:
        setup.m_c.opt.ls_iterations = args.ls_iterations
    mx = mjx.put_model(setup.m_c)
    if args.terrain == "flat":
        mb = mx
    else:
        mb, m_axis = terrain_lib.batch_model(mx, ids, samples)
    w = setup.walker(mx)
    d0 = setup.initial_batch()
    d = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (B,) + a.shape), d0)
    sched = rollout.pad_schedule(w, setup.schedule)
    row = jax.tree_util.tree_map(lambda a: jnp.asarray(a[1000]), sched)
    vp = setup.variant

    def vm(f, n_batched):
        axes = (m_axis,) + (0,) * n_batched
        return jax.jit(jax.vmap(f, in_axes=axes))

    def physics(m, d):
        for _ in range(setup.rcfg.physics_per_control):
            d = mjx.step(m, d)
        return d

    def stages(m, d):
        return rollout.pre_control(m, d)

    def measure(m, d1):
        return measure_mjx(m, d1, w.idx)

    d1 = vm(stages, 1)(mb, d)
    rs = vm(measure, 1)(mb, d1)
    st = jax.vmap(ctl.initial_ctrl_state)(rs)

    def refs_fn(m, rs, st):
        return ctl.walk_refs(w.sp, row, rs, st, vp)

    refs, st = vm(refs_fn, 2)(mb, rs, st)

    def build(m, rs, refs):
        return wbc.build_qp(w.wcfg, w.idx, rs, refs)

    qp = vm(build, 2)(mb, rs, refs)
    warm = jax.jit(jax.vmap(lambda q: qp_lib.solve(q, iterations=rollout.COLD_ITERATIONS)))(qp)
    st = st._replace(warm=warm)

    def solve(m, qp, warm):
        return qp_lib.solve(qp, iterations=w.wcfg.qp_iterations, warm_start=warm)

    def control(m, rs, refs, st):
        return wbc.control(w.wcfg, w.idx, rs, refs, warm_start=st.warm, fallback_tau=st.tau)

    mon = rollout.Monitor(w.idx, w.rcfg, w.swing_foot_id)
    met = jax.vmap(lambda _: rollout.init_metrics(mon.n_slots, d0.qpos.dtype))(jnp.arange(B))
    vpb = jax.tree_util.tree_map(
        lambda a: jnp.broadcast_to(jnp.asarray(a, jnp.float32), (B,) + jnp.shape(a)), vp
    )

    phys = vm(rollout.split_initial, 1)(mb, d)

    def full_tick(m, phys, st, met, vp):
        return rollout.make_tick(m, w)((phys, st, met, vp), row)[0]

    parts = [
        ("physics: 2 x mjx.step", vm(physics, 1), (mb, d)),
        ("pre_control (pos+vel stages)", vm(stages, 1), (mb, d)),
        ("measure_mjx", vm(measure, 1), (mb, d1)),
        ("walk_refs (+HAC)", vm(refs_fn, 2), (mb, rs, st)),
        ("build_qp", vm(build, 2), (mb, rs, refs)),
        (f"qp.solve warm x{w.wcfg.qp_iterations}", vm(solve, 2), (mb, qp, warm)),
        ("wbc.control (build+solve+tau)", vm(control, 3), (mb, rs, refs, st)),
        ("whole tick", vm(full_tick, 4), (mb, phys, st, met, vpb)),
    ]
    opt = setup.m_c.opt
    print(
        f"device {jax.devices()[0].device_kind}, batch {B}, terrain {args.terrain}, "
        f"QP iterations {w.wcfg.qp_iterations}, MJX iterations {opt.iterations}/"
        f"{opt.ls_iterations} (Newton/line search)"
    )
    base = None
    want = None if args.parts == "all" else tuple(args.parts.split(","))
    for name, fn, a in parts:
        if want is not None and not name.startswith(want):
            continue
        s = _median_s(fn, *a, reps=args.reps)
        base = base or s
        print(f"{name:34s} {1e3 * s:9.2f} ms/call  {s / base:5.2f}x physics", flush=True)


if __name__ == "__main__":
    main()

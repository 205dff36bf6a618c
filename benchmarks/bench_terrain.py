"""Physics-only MJX step throughput: flat ground vs a terrain preset, in one run.

Both scenes run the same program shape: ``jax.vmap`` over a batch of rollouts (one
terrain per rollout for the tiled scene, via `terrain.batch_model`), ``lax.scan`` over
``--steps`` calls of ``mjx.step``, a joint PD hold to the home posture as the only
"controller" (a few flops), from the same initial state: the home stance moved onto the
first tiled landing and dropped from just above the highest possible tile. Compile time
(ahead-of-time ``lower().compile()``) is printed apart; run time is the best of
``--repeats`` runs, each timed after ``block_until_ready``, interleaved across the scenes
(the CPU may be shared). The compiled program takes any batch of terrains of the preset.

    python benchmarks/bench_terrain.py                      # batch 32, exp2, default scene
    python benchmarks/bench_terrain.py --batch 8 --steps 100 --variants default,all-pairs

Variants of the terrain scene: ``default`` (lane pairs, MJX ``max_geom_pairs`` and
``max_contact_points``, as `terrain.build_terrain_model` builds it), ``no-cap`` (pairs
pruned, contacts not capped), ``all-pairs`` (neither), ``margin`` (default, with a 1 mm
pair margin).
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def _parse() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batch", type=int, default=32, help="rollouts per vmap (default 32)")
    ap.add_argument("--steps", type=int, default=200, help="mjx.step calls per timed run")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs; the best is reported")
    ap.add_argument(
        "--settle", type=int, default=400, help="untimed steps first, to land on the tiles"
    )
    ap.add_argument("--preset", default="exp2", help="terrain preset name or .toml path")
    ap.add_argument(
        "--variants",
        default="default",
        help="comma-separated terrain variants: default, no-cap, all-pairs, margin",
    )
    ap.add_argument(
        "--fast-compile",
        action="store_true",
        help="XLA CPU flags for quick compiles (slower code: compare ratios, not rates)",
    )
    ap.add_argument("--seed", type=int, default=0)
    return ap.parse_args()


def main() -> int:
    args = _parse()
    # jaxlib 0.10.2's batched LAPACK potrf (MJX's Cholesky factorizations, vmapped) splits
    # its batch over XLA's intra-op pool and blocks until the parts are done; when XLA runs
    # as many independent potrf kernels at once as the pool has threads (2 on 2 cores:
    # e.g. Euler's implicit-damping factorization next to the constraint solver's), every
    # thread waits and the run hangs in block_until_ready with the CPU idle (seen twice
    # here at batch 32). A pool larger than that number of kernels cannot wedge.
    if "PJRT_NPROC" not in os.environ:
        os.environ["PJRT_NPROC"] = str(max(4, len(os.sched_getaffinity(0))))
    flags = [os.environ.get("XLA_FLAGS", "")]
    if args.fast_compile:
        flags += ["--xla_backend_optimization_level=0", "--xla_llvm_disable_expensive_passes=true"]
    os.environ["XLA_FLAGS"] = " ".join(f for f in flags if f)
    import jax
    import jax.numpy as jnp
    import mujoco
    import numpy as np
    from mujoco import mjx

    from mjx_landing.control import gait
    from mjx_landing.plant import model, terrain

    preset = terrain.load_preset(args.preset)
    params = model.HumanoidParams()
    base = model.build_model(params)
    key = base.key(model.HOME_KEY)

    # sole centres at home, to plan footsteps where the robot really stands
    d0 = mujoco.MjData(base)
    d0.qpos[:] = key.qpos
    mujoco.mj_kinematics(base, d0)
    soles = []
    for side in model.SIDES:
        ids = [base.geom(f"{side}_{c}").id for c in model.CONTACT_CORNERS]
        soles.append(d0.geom_xpos[ids].mean(axis=0) * [1, 1, 0])
    plan = gait.plan(gait.GaitConfig(), soles[0], soles[1])

    def scene(variant: str):
        if variant == "flat":
            return base, None, None
        prune = variant != "all-pairs"
        cap = variant not in ("all-pairs", "no-cap")
        m, layout, ids = terrain.build_terrain_model(
            preset, plan.footstep_pos, plan.footstep_foot, params, prune=prune, cap_contacts=cap
        )
        if variant == "margin":
            m.pair_margin[:] = 0.001
        return m, layout, ids

    # home stance moved onto the first tiled landing (x), dropped from above any tile
    layout0 = terrain.tile_layout(preset, plan.footstep_pos, plan.footstep_foot)
    x0 = float(layout0.center[0, 0] - soles[int(layout0.foot[0])][0])
    qpos0 = key.qpos.copy()
    qpos0[0] += x0
    qpos0[2] += preset.max_rise() + 0.005
    q_home = key.qpos[7:]
    kp, kd = 400.0, 20.0
    lim = base.actuator_ctrlrange[:, 1]
    # actuator i drives hinge i (one motor per hinge, in joint order)
    act_qadr = base.jnt_qposadr[base.actuator_trnid[:, 0]] - 7
    act_dadr = base.jnt_dofadr[base.actuator_trnid[:, 0]] - 6

    def rollout(mx, dx, n):
        def body(dx, _):
            q, qd = dx.qpos[7:], dx.qvel[6:]
            tau = kp * (q_home[act_qadr] - q[act_qadr]) - kd * qd[act_dadr]
            dx = mjx.step(mx, dx.replace(ctrl=jnp.clip(tau, -lim, lim)))
            return dx, None

        dx, _ = jax.lax.scan(body, dx, None, length=n)
        return dx

    variants = ["flat"] + [v.strip() for v in args.variants.split(",") if v.strip()]
    trials = np.arange(args.batch)
    print(
        f"jax {jax.__version__} ({jax.default_backend()}, {jax.device_count()} device), "
        f"mujoco {mujoco.__version__}, preset {preset.name!r}, batch {args.batch}, "
        f"steps {args.steps}, XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}, "
        f"PJRT_NPROC={os.environ['PJRT_NPROC']} on {len(os.sched_getaffinity(0))} cores"
    )
    runs = {}
    for v in variants:  # build, compile and settle every scene first
        m, layout, ids = scene(v)
        mx = mjx.put_model(m)
        d = mujoco.MjData(m)
        d.qpos[:] = qpos0
        dx1 = mjx.put_data(m, d)
        dxb = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (args.batch,) + x.shape), dx1)
        samples = None
        if layout is None:
            mxb, in_axes = mx, None
        else:
            samples = terrain.sample_batch(preset, layout, args.seed, trials)
            mxb, in_axes = terrain.batch_model(mx, ids, samples)
        fn = jax.jit(jax.vmap(lambda mx_, dx_: rollout(mx_, dx_, args.steps), in_axes=(in_axes, 0)))
        t0 = time.perf_counter()
        compiled = fn.lower(mxb, dxb).compile()
        t_compile = time.perf_counter() - t0
        out = dxb
        for _ in range(-(-args.settle // args.steps)):
            out = compiled(mxb, out)
        jax.block_until_ready(out)
        runs[v] = dict(m=m, layout=layout, samples=samples, mxb=mxb, fn=compiled, out=out)
        print(f"{v:>10}: npair {m.npair:3d}, compile {t_compile:6.1f} s")
    # timed runs interleaved across scenes, so a change of machine load hits all alike
    best = dict.fromkeys(variants, float("inf"))
    for _ in range(args.repeats):
        for v, r in runs.items():  # each run continues from the scene's previous state
            t0 = time.perf_counter()
            r["out"] = r["fn"](r["mxb"], r["out"])
            jax.block_until_ready(r["out"])
            best[v] = min(best[v], time.perf_counter() - t0)
    rate = {v: args.batch * args.steps / t for v, t in best.items()}
    for v, r in runs.items():
        out = r["out"]
        ncon = int(out._impl.contact.dist.shape[-1])
        ok = bool(np.isfinite(np.asarray(out.qpos)).all())
        same = ""
        if v != "flat" and v != variants[1]:  # same ground, same steps: same motion?
            dq = np.abs(np.asarray(out.qpos) - np.asarray(runs[variants[1]]["out"].qpos)).max()
            same = f", max |qpos - qpos({variants[1]})| {dq:.1e}"
        print(
            f"{v:>10}: contacts/step {ncon:3d}, best run {best[v]:7.3f} s, "
            f"{rate[v]:9.0f} steps/s, all finite {ok}{same}"
        )
        if r["layout"] is not None:
            _report_support(r["m"], r["layout"], r["samples"], out, np)
    for v in variants[1:]:
        print(f"ratio {v}/flat step cost: {rate['flat'] / rate[v]:.2f}x")
    return 0


def _report_support(m, layout, samples, out, np) -> None:
    """How the foot that was dropped on tile 0 rests on it: sphere bottom vs tile surface."""
    import mujoco

    from mjx_landing.plant import model, terrain

    side = model.SIDES[int(layout.foot[0])]
    gid = [m.geom(f"{side}_{c}").id for c in model.CONTACT_CORNERS]
    r = float(m.geom_size[gid[0], 0])
    pos, quat = terrain.tile_poses(layout.center[:1], layout.half_size[:1, 2], samples)
    xpos = np.asarray(out.geom_xpos)[:, gid]  # (B, 4, 3)
    gaps = []
    for b in range(xpos.shape[0]):
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, quat[b, 0])
        n = mat.reshape(3, 3)[:, 2]
        top = pos[b, 0] + layout.half_size[0, 2] * n
        gap = (xpos[b] - top) @ n - r  # signed distance of each sphere to the top face
        gaps.append(gap)
    gaps = np.concatenate(gaps)
    on = gaps < 0.002
    print(
        f"            {side} foot on tile 0: {on.sum()}/{gaps.size} spheres within 2 mm of the "
        f"tile top (tile heights {100 * samples.height[:, 0].min():.2f}-"
        f"{100 * samples.height[:, 0].max():.2f} cm); their gap to the tilted top face: "
        f"mean {1e3 * gaps[on].mean():+.2f} mm, range [{1e3 * gaps[on].min():+.2f}, "
        f"{1e3 * gaps[on].max():+.2f}] mm"
        if on.any()
        else f"            {side} foot not on tile 0 (min gap {1e3 * gaps.min():.1f} mm)"
    )


if __name__ == "__main__":
    sys.exit(main())

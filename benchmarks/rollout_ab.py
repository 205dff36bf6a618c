"""Same-run A/B of the full batched rollout (and physics only) for two versions of the
code (a script, not a test).

    git archive OLD mjx_landing models terrains sweeps | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old python benchmarks/rollout_ab.py old 8192 300
    PYTHONPATH=$PWD    python benchmarks/rollout_ab.py new 8192 300 [--physics]

Builds the program the way `bench` does (HS+HAC, Experiment 2 tiles, log_every 0,
schedule cut to TICKS) from whichever `mjx_landing` the path holds, so it also runs
older versions, and prints lowering, compile and run times, throughput and a
fingerprint of the result (failures, mean CoM error) to check that both did the same.
"""

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

import mjx_landing
from mjx_landing.plant import terrain as T
from mjx_landing.sim import rollout
from mjx_landing.sim.walk import WalkSetup

label, B, ticks = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
base = WalkSetup.create("HS", 10)
pre = T.load_preset("exp2")
m_c, layout, ids = T.build_terrain_model(pre, base.plan.footstep_pos, base.plan.footstep_foot)
setup = WalkSetup.create("HS", 10, m_c=m_c, rcfg=rollout.RolloutConfig(log_every=0))
mx = mjx.put_model(m_c)
w = setup.walker(mx)
sim = rollout.make_simulate(w)
sched = rollout.pad_schedule(w, setup.schedule)
sched = jax.tree_util.tree_map(lambda a: a[:ticks], sched)
d1 = mjx.put_data(m_c, rollout.initial_data(m_c))
d0 = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (B,) + a.shape), d1)
samples = T.sample_batch(pre, layout, 0, np.arange(B))
mx_b, in_axes = T.batch_model(mx, ids, samples)
vp = jax.tree_util.tree_map(
    lambda a: jnp.broadcast_to(jnp.asarray(a, jnp.float32), (B,) + np.shape(a)),
    setup.variant._replace(hac=np.float64(1.0)),
)
print(
    f"[{label}] {mjx_landing.__file__} device {jax.devices()[0].device_kind} batch {B} "
    f"ticks {ticks} nefc {d1._impl.efc_J.shape[0]} ncon {d1._impl.contact.dist.shape[0]}",
    flush=True,
)


def timed(fn, *args):
    t0 = time.perf_counter()
    lo = fn.lower(*args)
    tl = time.perf_counter() - t0
    t0 = time.perf_counter()
    c = lo.compile()
    tc = time.perf_counter() - t0
    out = jax.block_until_ready(c(*args))
    t0 = time.perf_counter()
    out = jax.block_until_ready(c(*args))
    tr = time.perf_counter() - t0
    return tl, tc, tr, out


full = jax.jit(jax.vmap(sim, in_axes=(in_axes, 0, None, 0)))
tl, tc, tr, (met, _, _) = timed(full, mx_b, d0, sched, vp)
n = B * ticks * 2
fails = int((np.asarray(met.failure) > 0).sum())
print(
    f"[{label}] full: lower {tl:.1f} s compile {tc:.1f} s run {tr:.2f} s -> "
    f"{n / tr:,.0f} steps/s, {n / tr * 0.0005:.1f} sim-s/s; failed {fails}/{B}; "
    f"com_err_sq mean {float(np.mean(met.com_err_sq)):.6e}",
    flush=True,
)
if "--physics" in sys.argv:

    def physics(m, d):
        def body(d, _):
            return mjx.step(m, d), None

        return jax.lax.scan(body, d, None, length=2 * ticks)[0].qpos

    phys = jax.jit(jax.vmap(physics, in_axes=(in_axes, 0)))
    tl, tc, tr, _ = timed(phys, mx_b, d0)
    print(
        f"[{label}] physics: lower {tl:.1f} s compile {tc:.1f} s run {tr:.2f} s -> "
        f"{n / tr:,.0f} steps/s",
        flush=True,
    )

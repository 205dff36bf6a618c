"""`mjx-landing bench`: throughput of the walking scene on whatever device JAX has.

Per batch size (doubling until throughput stops growing or memory runs out):
physics-only MJX steps/s on the Experiment 2 terrain scene (no controller), the full
loop (2 kHz physics, 1 kHz whole-body QP, HAC, uneven terrain) in physics steps/s and
simulated seconds per wall second, the controller's share of the time, compile time
(apart) and device memory per rollout. In the same run, MuJoCo C physics on every CPU
core, so the speed-up is a ratio measured side by side.

With ``--warp`` (needs ``warp-lang``), each row also times MJX's Warp implementation
(``impl="warp"``) against its JAX implementation on one and the same program: the
walking scene on a single terrain (Warp's model is not vmapped over terrains here),
zero torque, from ``home``, and reports the largest qpos difference between the two and
each one's distance from MuJoCo C (float64) on a sample of the rollouts.

With ``impls=("jax", "warp")`` every batch size times the closed loop on each of the two
implementations (`sim.physics`), physics only and end to end, in one run; with
``cpu_peer`` (`sim.cpu_peer`) each row also stands against the same loop on MuJoCo C on
this host's cores.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjx_landing import errors
from mjx_landing.plant import terrain as terrain_lib
from mjx_landing.sim import physics, rollout
from mjx_landing.sim import runner as experiment


class Programs(NamedTuple):
    """The two programs the bench times, jitted (not compiled), with their inputs."""

    full: object  # jit(vmap(simulate)): the whole loop, HS+HAC on Experiment 2 terrains
    full_args: tuple
    physics: object  # jit(vmap(scan of mjx.step)): the same scene, no controller
    physics_args: tuple
    m_c: object  # the MuJoCo model of the scene
    quiet: object = None  # the full loop without the progress callback (sim.progress)


def programs(
    B: int, *, ticks: int, physics_steps: int, wcfg=None, params=None, quiet: bool = False
) -> Programs:
    """Batch-B programs of the walking scene: the full loop over the first `ticks`
    control ticks of the 10-step HS+HAC plan on Experiment 2 terrains (trials 0..B-1),
    and `physics_steps` plain MJX steps of the same scene and terrains at zero torque.
    ``wcfg``: the controller's `wbc.WBCConfig`; ``params``: the robot's
    `model.HumanoidParams` (solver caps); None = defaults. ``quiet``: also the full loop
    without its progress callback, to time what the callback costs."""
    runner = experiment.ChunkRunner(B, verbose=False, wcfg=wcfg, params=params)
    c = runner.program("exp2", {}, 10, compile=False)
    sched = jax.tree_util.tree_map(lambda a: a[:ticks], c.sched)
    jobs_vp = jax.tree_util.tree_map(
        lambda a: jnp.broadcast_to(jnp.asarray(a, jnp.float32), (B,) + np.shape(a)),
        c.setup.variant._replace(hac=np.float64(1.0)),
    )
    samples = terrain_lib.sample_batch(c.preset, c.layout, 0, np.arange(B))
    mx_b, in_axes = terrain_lib.batch_model(c.mx, c.tile_ids, samples)
    warp = physics.is_warp(c.mx)

    def batched(fn, *rest_axes, n_out=3):
        if warp:
            return jax.jit(physics.vmap_warp(fn, rest_axes, n_out=n_out))
        return jax.jit(jax.vmap(fn, in_axes=(in_axes, 0, *rest_axes)))

    full = batched(rollout.make_simulate(c.setup.walker(c.mx)), None, 0)
    quiet_fn = None
    if quiet:
        silent = dataclasses.replace(
            c.setup, rcfg=dataclasses.replace(c.setup.rcfg, progress=False)
        )
        quiet_fn = batched(rollout.make_simulate(silent.walker(c.mx)), None, 0)

    phys = batched(physics_only(physics_steps), n_out=0)
    return Programs(full, (mx_b, c.d0, sched, jobs_vp), phys, (mx_b, c.d0), c.setup.m_c, quiet_fn)


def physics_only(steps: int):
    """(m, d) -> qpos after ``steps`` plain MJX steps at the data's control (zero): on a
    Warp model the loop's split step (``step2`` then ``step1``, from the split state the
    runner's data is in), so the two rates compare the same calls."""

    def run(m, d):
        if physics.is_warp(m):
            step = lambda m, d: rollout.pre_control(m, rollout.post_control(m, d))  # noqa: E731
        else:
            step = mjx.step

        def body(d, _):
            return step(m, d), None

        return jax.lax.scan(body, d, None, length=steps)[0].qpos

    return run


#: The terrains `terrain_cost` compares: no tiles, a tile under each landing, the field.
TERRAIN_COST_PRESETS = ("flat", "exp2", "exp2_grid")


def terrain_cost(B: int, steps: int, presets=TERRAIN_COST_PRESETS, params=None) -> list[dict]:
    """Physics-only MJX steps/s of the walking scene on each terrain preset, batch B, one
    run: what the tiles cost (contact pairs grow with the tile count; `terrain.scene`
    bounds the pairs MJX tests per step). Ratios are against the first preset."""
    runner = experiment.ChunkRunner(B, verbose=False, params=params)
    rows: list[dict] = []
    for name in presets:
        c = runner.program(name, {}, 10, compile=False)
        samples = terrain_lib.sample_batch(c.preset, c.layout, 0, np.arange(B))
        mx_b, in_axes = terrain_lib.batch_model(c.mx, c.tile_ids, samples)
        fn = jax.jit(jax.vmap(physics_only(steps), in_axes=(in_axes, 0)))
        compile_s, t = _timed(fn, mx_b, c.d0, repeats=2)
        impl = c.d0._impl
        rows.append(
            {
                "terrain": name,
                "tiles": int(np.asarray(c.tile_ids).size),
                "batch": B,
                "physics_steps_per_s": B * steps / t,
                "compile_s": compile_s,
                "contact_slots": int(impl.contact.dist.shape[-1]),
                "constraint_rows": int(impl.efc_J.shape[-2]),
            }
        )
        rows[-1]["cost_vs_first"] = rows[0]["physics_steps_per_s"] / rows[-1]["physics_steps_per_s"]
    return rows


def terrain_cost_markdown(rows: list[dict]) -> str:
    out = (
        "| terrain | tiles | batch | physics steps/s | time vs " + rows[0]["terrain"] + " | "
        "contact slots | constraint rows | compile [s] |\n|---|---|---|---|---|---|---|---|\n"
    )
    for r in rows:
        out += (
            f"| {r['terrain']} | {r['tiles']} | {r['batch']} | {r['physics_steps_per_s']:,.0f} | "
            f"{r['cost_vs_first']:.2f}x | {r['contact_slots']} | {r['constraint_rows']} | "
            f"{r['compile_s']:.0f} |\n"
        )
    return out


def _timed(fn, *args, repeats: int = 1):
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))  # warm-up
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t0)
    return compile_s, best


def _peak_bytes() -> int | None:
    """Peak device bytes in use so far (process-wide: an upper bound for later batches)."""
    try:
        stats = jax.devices()[0].memory_stats()
    except Exception:  # noqa: BLE001 - CPU backends may not implement it
        return None
    return None if not stats else int(stats.get("peak_bytes_in_use", 0))


warp_available = physics.warp_available


def same_scene_physics(m_c, B: int, steps: int, impl: str) -> dict:
    """`steps` MJX steps of B rollouts of the scene `m_c` (one terrain, zero torque,
    from `home`; rollout i starts i/B mm higher, so the batch is not B copies of one
    state) with implementation `impl` ("jax" or "warp"), jitted and vmapped the same way
    for both: compile seconds, steps/s of the second run, final qpos (B, nq)."""
    import mujoco

    d_c = mujoco.MjData(m_c)
    mujoco.mj_resetDataKeyframe(m_c, d_c, 0)
    mujoco.mj_forward(m_c, d_c)
    mx = mjx.put_model(m_c, impl=impl)
    sizes = {}
    if impl == "warp":
        # Warp allocates contacts for all worlds of the batch together (naconmax) and
        # constraint rows per world (njmax); its defaults (48 contacts in all) overflow
        # past a few rollouts, and it then drops contacts: the robot falls through the
        # ground (seen on an H200 at B = 8192). Give it what the JAX implementation
        # allocates per world, for every rollout.
        dj = mjx.put_data(m_c, d_c, impl="jax")._impl
        sizes = {"naconmax": B * int(dj.contact.dist.shape[0]), "njmax": int(dj.efc_J.shape[0])}
    d1 = mjx.put_data(m_c, d_c, impl=impl, **sizes)
    q0 = jnp.broadcast_to(d1.qpos, (B,) + d1.qpos.shape)
    q0 = q0.at[:, 2].add(1e-3 * jnp.arange(B, dtype=q0.dtype) / B)

    def run(q):
        def body(d, _):
            return mjx.step(mx, d), None

        return jax.lax.scan(body, d1.replace(qpos=q), None, length=steps)[0].qpos

    fn = jax.jit(jax.vmap(run))
    t0 = time.perf_counter()
    compiled = fn.lower(q0).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(q0))  # warm-up (Warp builds its kernels here)
    t0 = time.perf_counter()
    q = jax.block_until_ready(compiled(q0))
    return {
        "compile_s": compile_s,
        "steps_per_s": B * steps / (time.perf_counter() - t0),
        "qpos": np.asarray(q),
    }


WARP_VS_C_FACTOR = 2.0
"""A Warp row compares like with like when Warp's final qpos is at most this many times
as far from MuJoCo C's (float64, the reference both implement) as the JAX
implementation's is, on the same rollouts. Not a fixed distance: this scene (the robot
falls at zero torque and folds onto the ground) amplifies float32 round-off from 1e-7
after 200 steps to about 1e-4 after 400 and 1e-3 after 600, in either implementation
(2-core CPU, 8 rollouts: JAX-C up to 6.5e-4, Warp-C up to 8.5e-4, Warp-JAX up to 1.5e-3
after 600 steps), while different physics (Warp's contact buffer overflowing once let
the robots fall through the ground: 1.49 m) is far from C where JAX is not."""

C_REFERENCE_ROLLOUTS = 32
"""Rollouts stepped in MuJoCo C for a Warp row: this many evenly spaced over the batch,
and as many again where Warp and JAX differ most."""


def c_final_qpos(m_c, dz: np.ndarray, steps: int) -> np.ndarray:
    """Final qpos (len(dz), nq) of MuJoCo C (float64) from `home` raised by dz metres,
    `steps` steps at zero torque: the starts of `same_scene_physics`."""
    import mujoco

    out = []
    for h in dz:
        d = mujoco.MjData(m_c)
        mujoco.mj_resetDataKeyframe(m_c, d, 0)
        d.qpos[2] += float(h)
        for _ in range(steps):
            mujoco.mj_step(m_c, d)
        out.append(d.qpos.copy())
    return np.array(out).reshape(len(dz), m_c.nq)


def reference_rollouts(diff_per_rollout: np.ndarray, k: int = C_REFERENCE_ROLLOUTS) -> np.ndarray:
    """Sorted rollout indices for the C reference: k evenly spaced and the k where the
    two implementations differ most (the ones a verdict hinges on)."""
    B = len(diff_per_rollout)
    spread = np.linspace(0, B - 1, min(k, B)).round().astype(int)
    worst = np.argsort(diff_per_rollout)[::-1][:k]
    return np.unique(np.concatenate([spread, worst]))


def same_physics(jax_vs_c: float, warp_vs_c: float) -> bool:
    """Whether Warp is about as close to MuJoCo C as JAX is (WARP_VS_C_FACTOR); the 1e-6
    floor keeps two implementations that both match C to round-off from failing."""
    return bool(warp_vs_c <= WARP_VS_C_FACTOR * max(jax_vs_c, 1e-6))


def warp_vs_jax(m_c, B: int, steps: int) -> dict:
    """Row fields: MJX-JAX and MJX-Warp physics on the same single-terrain program, and
    both against MuJoCo C on `reference_rollouts` of them."""
    j = same_scene_physics(m_c, B, steps, "jax")
    w = same_scene_physics(m_c, B, steps, "warp")
    per = np.abs(w["qpos"] - j["qpos"]).max(axis=1)
    idx = reference_rollouts(per)
    qc = c_final_qpos(m_c, 1e-3 * idx / B, steps)
    jax_c = float(np.abs(j["qpos"][idx] - qc).max())
    warp_c = float(np.abs(w["qpos"][idx] - qc).max())
    same = same_physics(jax_c, warp_c)
    if not same:
        # A speed of different physics is no comparison (dropped contacts did this once).
        print(f"warning: at batch {B} MJX-Warp ends {warp_c:.3g} from MuJoCo C after {steps} "
              f"steps, MJX-JAX {jax_c:.3g}: the Warp speed of this row does not compare "
              "like with like", flush=True)  # fmt: skip
    return {
        "same_scene_jax_physics_steps_per_s": j["steps_per_s"],
        "warp_physics_steps_per_s": w["steps_per_s"],
        "warp_compile_s": w["compile_s"],
        "warp_speedup_vs_jax": w["steps_per_s"] / j["steps_per_s"],
        "warp_vs_jax_max_abs_qpos_diff": float(per.max()),
        "jax_vs_c_max_abs_qpos_diff": jax_c,
        "warp_vs_c_max_abs_qpos_diff": warp_c,
        "c_reference_rollouts": int(len(idx)),
        "warp_as_close_to_c_as_jax": same,
    }


def _mujoco_worker(args):
    """One core's MuJoCo C steps; returns when they ran (perf_counter is system-wide on
    Linux, macOS and Windows, so spans from different processes compare)."""
    m, steps = args
    import mujoco

    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return t0, time.perf_counter()


def overlapped_steps_per_s(spans: list[tuple[float, float]], steps: int) -> float:
    """All workers' steps over the time from the first start to the last end.

    Not the sum of each worker's own rate: that sum counts workers that did not overlap
    (spawned ones start up to 0.1 s apart) as if they had. At 20,000 steps a worker that
    sum was 23-30 % above all steps over the pool's wall time on 8 and 16 cores of an
    H100's host, 2 % above at 200,000 (reports/bench/mujoco_c_workers_h100_host.log)."""
    start = min(s for s, _ in spans)
    end = max(e for _, e in spans)
    return len(spans) * steps / (end - start)


C_STEPS = 100000
"""MuJoCo C steps a worker: about 2 s a core on an H100's host, long enough that the
workers' start-up (up to 0.1 s apart) is a small part of their overlap."""


def mujoco_c_steps_per_s(m_c, steps: int = C_STEPS, cores: int | None = None) -> dict:
    """MuJoCo C physics (zero torque, from `home`) on every core: total steps/s
    (`overlapped_steps_per_s`, on a pool whose workers already run and imported MuJoCo)
    and ``per_core``, the median of the workers' own rates."""
    cores = cores or os.cpu_count() or 1
    # The model itself travels (MjModel pickles): the terrain scene's tiles were made
    # movable after compiling, which its XML cannot say.
    ctx = mp.get_context("spawn")
    with ctx.Pool(cores) as pool:
        pool.map(_mujoco_worker, [(m_c, 10)] * cores)
        spans = pool.map(_mujoco_worker, [(m_c, steps)] * cores)
    return {
        "cores": cores,
        "steps_per_s": overlapped_steps_per_s(spans, steps),
        "per_core": float(np.median([steps / (e - s) for s, e in spans])),
    }


def run(
    batches: list[int],
    *,
    ticks: int = 2000,
    physics_steps: int = 2000,
    quick: bool = False,
    mujoco_cores: int | None = None,
    stop_when_flat: bool = True,
    on_row=None,
    wcfg=None,
    warp: bool = False,
    params=None,
    progress_cost: bool = False,
    impls: tuple[str, ...] | None = None,
    cpu_peer: dict | None = None,
) -> list[dict]:
    """Benchmark rows, one per batch size and physics implementation (module docstring).

    The MuJoCo C reference runs first, so every row carries its ratio even if a later
    batch size is cut short; ``on_row(rows)`` is called after each row (to save them).
    ``progress_cost``: also time the loop without its progress callback (row field
    ``progress_cost``: the loop's time with the callback over without, minus 1).
    ``impls``: the MJX implementations of the closed loop to time at each batch size, in
    this order (default: the one ``params`` names). ``cpu_peer``: the `sim.cpu_peer`
    rows measured on this host, whose rates each row is set against.
    """
    from mjx_landing.plant.params import HumanoidParams

    device = jax.devices()[0]
    dev = f"{device.platform}:{device.device_kind}"
    base = params if params is not None else HumanoidParams()
    impls = tuple(impls or (base.impl,))
    rows = []
    best = dict.fromkeys(impls, 0.0)
    ref = None
    for B in batches:
        flat = []
        for impl in impls:
            p = dataclasses.replace(base, impl=impl)
            row = _row(B, impl, dev, p, ticks, physics_steps, quick, mujoco_cores, wcfg,
                       progress_cost, ref)  # fmt: skip
            if "error" in row:
                rows.append(row)
                if on_row is not None:
                    on_row(rows)
                return rows
            ref = row.pop("_ref")
            if warp and impl == "jax":
                row.update(warp_vs_jax(row.pop("_m_c"), B, physics_steps))
            row.pop("_m_c", None)
            if cpu_peer:
                row.update(peer_ratios(row, cpu_peer))
            rows.append(row)
            print(markdown([row]).splitlines()[2], flush=True)  # the row of the main table
            if on_row is not None:
                on_row(rows)
            e2e = row["end_to_end_steps_per_s"]
            flat.append(e2e < 1.1 * best[impl])
            best[impl] = max(best[impl], e2e)
        if stop_when_flat and flat and all(flat):
            break
    return rows


def _row(B, impl, dev, params, ticks, physics_steps, quick, mujoco_cores, wcfg,
         progress_cost, ref) -> dict:  # fmt: skip
    """One bench row (see `run`); ``{"error": ...}`` when batch B does not fit."""
    try:
        progs = programs(B, ticks=ticks, physics_steps=physics_steps, wcfg=wcfg,
                         params=params, quiet=progress_cost)  # fmt: skip
        if ref is None:  # CPU work, while no GPU program runs
            steps = 5000 if quick else C_STEPS
            ref = mujoco_c_steps_per_s(progs.m_c, steps=steps, cores=mujoco_cores)
        compile_full, t_full = _timed(progs.full, *progs.full_args)
        mem = _peak_bytes()
        compile_phys, t_phys = _timed(progs.physics, *progs.physics_args)
        t_quiet = _timed(progs.quiet, *progs.full_args, repeats=2)[1] if progress_cost else None
        if progress_cost:  # the same number of repeats for both, interleaved
            t_full = min(t_full, _timed(progs.full, *progs.full_args, repeats=2)[1])
    except Exception as e:  # noqa: BLE001 - out of memory ends the doubling
        if errors.is_out_of_memory(e):
            return {"batch": B, "impl": impl, "device": dev, "error": "out of memory"}
        raise
    n_phys_full = B * ticks * rollout.RolloutConfig().physics_per_control
    e2e = n_phys_full / t_full
    phys_rate = B * physics_steps / t_phys
    t_phys_equiv = n_phys_full / phys_rate
    row = {
        "batch": B,
        "impl": impl,
        "device": dev,
        "physics_steps_per_s": phys_rate,
        "end_to_end_steps_per_s": e2e,
        "control_ticks_per_s": B * ticks / t_full,
        "sim_seconds_per_wall_second": e2e * float(progs.m_c.opt.timestep),
        "controller_share": max(0.0, 1.0 - t_phys_equiv / t_full),
        "compile_s": compile_full,
        "compile_physics_s": compile_phys,
        "memory_per_rollout_bytes": (mem // B) if mem else None,
        "mujoco_c_cores": ref["cores"],
        "mujoco_c_physics_steps_per_s": ref["steps_per_s"],
        "mujoco_c_steps_per_s_per_core": ref["per_core"],
        "physics_speedup_vs_mujoco_c": phys_rate / ref["steps_per_s"],
        "controller": controller_changes(wcfg),
        "physics": physics_changes(params),
        "_ref": ref,
        "_m_c": progs.m_c,
    }
    if t_quiet is not None:
        row["progress_cost"] = t_full / t_quiet - 1.0
    return row


def peer_ratios(row: dict, peer: dict) -> dict:
    """The row's closed-loop control ticks/s over each CPU peer's total on this host."""
    out = {}
    for k in ("jax", "proxqp", "bound"):
        total = peer.get(f"{k}_ticks_per_s")
        if total:
            out[f"speedup_vs_cpu_peer_{k}"] = row["control_ticks_per_s"] / total
    return out


def controller_changes(wcfg) -> dict:
    """The `wbc.WBCConfig` fields that differ from the defaults ({} for None)."""
    return {} if wcfg is None else wcfg.changed()


def physics_changes(params) -> dict:
    """The solver caps (`PHYSICS_FIELDS`) that differ from the defaults."""
    if params is None:
        return {}
    from mjx_landing.plant.params import PHYSICS_FIELDS, HumanoidParams

    default = HumanoidParams()
    return {
        k: getattr(params, k) for k in PHYSICS_FIELDS if getattr(params, k) != getattr(default, k)
    }


def markdown(rows: list[dict]) -> str:
    head = (
        "| batch | impl | physics steps/s | end-to-end steps/s | sim-s/s | controller share | "
        "compile [s] | memory/rollout [MB] | MuJoCo C steps/s (cores) |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        impl = r.get("impl", "jax")
        if "error" in r:
            lines.append(f"| {r['batch']} | {impl} | {r['error']} | | | | | | |")
            continue
        mem = r["memory_per_rollout_bytes"]
        lines.append(
            f"| {r['batch']} | {impl} | {r['physics_steps_per_s']:,.0f} | "
            f"{r['end_to_end_steps_per_s']:,.0f} | {r['sim_seconds_per_wall_second']:.1f} | "
            f"{r['controller_share']:.0%} | {r['compile_s']:.0f} | "
            f"{'' if mem is None else f'{mem / 1e6:.1f}'} | "
            f"{r.get('mujoco_c_physics_steps_per_s', float('nan')):,.0f} "
            f"({r.get('mujoco_c_cores', '')}) |"
        )
    out = head + "\n".join(lines) + "\n"
    peer = [r for r in rows if "speedup_vs_cpu_peer_jax" in r]
    if peer:
        out += (
            "\nThe closed loop against its CPU peer on this host (control ticks/s over the "
            "peer's total on all cores):\n\n| batch | impl | ticks/s | over JAX-on-CPU | "
            "over proxqp-on-CPU | over the compiled-CPU bound |\n|---|---|---|---|---|---|\n"
        )
        for r in peer:
            out += (
                f"| {r['batch']} | {r.get('impl', 'jax')} | {r['control_ticks_per_s']:,.0f} | "
                f"{r['speedup_vs_cpu_peer_jax']:.1f}x | "
                f"{r.get('speedup_vs_cpu_peer_proxqp', float('nan')):.1f}x | "
                f"{r.get('speedup_vs_cpu_peer_bound', float('nan')):.1f}x |\n"
            )
    cost = [r for r in rows if "progress_cost" in r]
    if cost:
        out += (
            "\nProgress callback: the loop's time with it over without, minus 1: "
            + ", ".join(f"{r['progress_cost']:+.2%} at {r['batch']}" for r in cost)
            + "\n"
        )
    warp_rows = [r for r in rows if "warp_physics_steps_per_s" in r]
    if warp_rows:
        out += (
            "\nMJX Warp vs MJX JAX, physics only, one terrain, same program:\n\n"
            "| batch | JAX steps/s | Warp steps/s | Warp / JAX | Warp compile [s] | "
            "max abs qpos diff Warp-JAX | JAX-C | Warp-C | like with like |\n"
            "|---|---|---|---|---|---|---|---|---|\n"
        )
        for r in warp_rows:
            out += (
                f"| {r['batch']} | {r['same_scene_jax_physics_steps_per_s']:,.0f} | "
                f"{r['warp_physics_steps_per_s']:,.0f} | {r['warp_speedup_vs_jax']:.2f} | "
                f"{r['warp_compile_s']:.0f} | {r['warp_vs_jax_max_abs_qpos_diff']:.1e} | "
                f"{r['jax_vs_c_max_abs_qpos_diff']:.1e} | {r['warp_vs_c_max_abs_qpos_diff']:.1e} | "
                f"{'yes' if r['warp_as_close_to_c_as_jax'] else 'NO'} |\n"
            )
    return out

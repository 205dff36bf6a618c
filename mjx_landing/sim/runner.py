"""Landing experiments on terrain: the simulator behind `table2` and `sweep`.

`ChunkRunner` is the `run_chunk` of `campaign.run_sweep`: a chunk of rollout jobs (one
terrain preset, many trials x variants) becomes one vmapped MJX rollout, with the
terrain (batched tile poses), the variant (FF/HS, heel angle, HAC and its gains) as
per-rollout arrays. One compiled program serves every chunk of a sweep: the chunk is
padded to the sweep's chunk size.

A job row names its terrain preset (``terrain``) and its experiment (``experiment``);
the terrain overrides of a sweep's experiments are not in the rows but in the spec, and
a runner built with ``experiments=spec.experiments`` applies them. A HAC row carries its
gains in `config.gains.GAIN_COLUMNS`.

With several devices (default: every local device of the process) the batch is sharded
over them (`sharding.shard_vmap`: a 1-D mesh over the batch axis, ``P('batch')`` on the
batched model fields ``geom_pos``/``geom_quat``, the initial data and the variant
parameters; the schedule and the other model fields replicated). The compiled batch is
then the chunk size rounded up to a multiple of the device count, the chunk padded to it.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from mujoco import mjx

from mjx_landing.config import gains as gains_lib
from mjx_landing.config.variants import VARIANTS, parse_variant
from mjx_landing.control import controller as ctl
from mjx_landing.errors import InvalidConfig
from mjx_landing.plant import terrain as terrain_lib
from mjx_landing.sim import perturb, physics, progress, rollout, sharding
from mjx_landing.sim.walk import WalkSetup


@dataclass
class ChunkProgram:
    """A chunk program and its inputs (`ChunkRunner.program`): the walk, the MJX model of
    the terrain scene, the tile layout, the jitted or compiled function and the inputs
    every chunk shares."""

    setup: WalkSetup
    mx: mjx.Model
    layout: terrain_lib.TileLayout
    tile_ids: np.ndarray
    preset: terrain_lib.TerrainPreset
    fn: object
    sched: ctl.Schedule
    d0: mjx.Data
    in_axes: object
    compile_s: float
    shardings: tuple | None = None
    """Per-argument input shardings (model, d0, schedule, variant); None on one device."""
    structure: str = ""
    """`terrain_structure` of the model the program was built on."""


def load_terrain(ref: str, overrides: dict | None) -> terrain_lib.TerrainPreset:
    """A preset by name or path, with field overrides (`plant.terrain.load_with_overrides`)."""
    return terrain_lib.load_with_overrides(ref, overrides)


def _ref_key(terrain_ref: str, overrides: dict, steps: int) -> tuple:
    """A hashable key of a preset reference with its overrides."""
    return (terrain_ref, json.dumps(overrides, sort_keys=True), int(steps))


def _structure_hash(m_c, layout, ids) -> str:
    import hashlib

    import mujoco

    buf = np.zeros(mujoco.mj_sizeModel(m_c), np.uint8)
    mujoco.mj_saveModel(m_c, None, buf)
    h = hashlib.sha256(buf.tobytes())
    for a in (*layout, ids):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def _terrain_model(preset: terrain_lib.TerrainPreset, steps: int, gait_overrides=None, params=None):
    base = WalkSetup.create("HS", steps, **(gait_overrides or {}))
    kw = {} if params is None else {"params": params}
    return terrain_lib.build_terrain_model(
        preset, base.plan.footstep_pos, base.plan.footstep_foot, **kw
    )


def terrain_structure(
    preset: terrain_lib.TerrainPreset, steps: int, gait_overrides=None, params=None
) -> str:
    """A hash of the MuJoCo model (and tile layout) a preset's chunk program is built on.

    Presets with equal hashes differ only in what each rollout draws (tile heights and
    tilts, passed per rollout as batched model fields), so one compiled program runs
    them all, and a chunk may mix their rollouts (``mix_experiments``): Experiment 1 and
    2 share one (same tiles, only the ranges differ). ``params``: the robot's
    `model.HumanoidParams` (default: the defaults), e.g. a sweep's solver caps.
    """
    return _structure_hash(*_terrain_model(preset, steps, gait_overrides, params))


def experiments_share_program(spec) -> bool:
    """Whether every experiment of a sweep spec runs in one chunk program (see
    `terrain_structure`), so that its chunks may mix experiments."""
    params = spec.physics_params()
    keys = {
        terrain_structure(load_terrain(e.terrain, e.overrides_dict), spec.steps, params=params)
        for e in spec.experiments
    }
    return len(keys) == 1


def variant_batch(jobs: pd.DataFrame) -> ctl.VariantParams:
    """VariantParams with a leading axis over the jobs (numpy float64); a HAC row's
    gains are its `GAIN_COLUMNS` (a `GainSet`, checked), the others run without HAC."""
    missing = [c for c in gains_lib.GAIN_COLUMNS if c not in jobs.columns]
    if missing and jobs["hac"].any():
        raise InvalidConfig(
            f"the jobs lack the gain columns {', '.join(missing)}; give HAC rows their "
            "gains as config.gains.GAIN_COLUMNS (GainSet.flat())."
        )
    off = gains_lib.GainSet.preset("proposed").arrays()  # unused: HAC is off
    vps = []
    for row in jobs.to_dict("records"):
        hac = bool(row["hac"])
        g = gains_lib.GainSet.from_row(str(row["gains"]), row).arrays() if hac else off
        b = float(row.get("swing_bandwidth", 1.0))
        name = row.get("variant")
        parts = parse_variant(name).parts if name in VARIANTS else None
        vps.append(ctl.variant_params(row["style"], float(row["heel_angle_deg"]), hac, g, b, parts))
    return jax.tree_util.tree_map(lambda *a: np.stack(a), *vps)


def _with_perturbed_fields(mx_b, in_axes, fields: dict):
    """The batched model and its vmap axes with `perturb.BATCHED_FIELDS` per rollout."""
    return mx_b.tree_replace(fields), in_axes.tree_replace(dict.fromkeys(fields, 0))


def experiment_terrains(experiments) -> dict[str, tuple[str, dict]]:
    """``{experiment name: (terrain ref, overrides)}`` from a sweep's experiments
    (objects with ``name``, ``terrain`` and ``overrides_dict``, as
    `campaign.spec.Experiment`) or from such a mapping itself."""
    if isinstance(experiments, Mapping):
        return {str(k): (str(ref), dict(ov or {})) for k, (ref, ov) in experiments.items()}
    return {e.name: (e.terrain, dict(e.overrides_dict)) for e in experiments}


# Device memory one rollout of the chunk program needs, with a 3x margin: `bench`
# measured 0.32 MB per rollout (peak bytes in use / batch) on an H100 at 8192 and 16384
# over 300 ticks, with a program that stacked a log sample per tick (0.15 MB of it). The
# chunk program stacks none: its memory does not grow with the horizon (test_walk), so
# a 19.5 s walk needs what 300 ticks do.
BYTES_PER_ROLLOUT = 1_000_000
# Largest automatic batch. On an H100 with engine version 3 the full loop ran 445.9
# simulated s per s at 16384, 454.5 at 32768 and 453.9 at 65536 (`bench`,
# reports/bench/bench_h100_engine3_*). 32768 would be 1.02x faster, but a chunk is what an
# interrupted sweep loses: a chunk of 32768 Table II walks (19.5 s each) runs for about
# 23 minutes, one of 16384 for about 12.
MAX_AUTO_BATCH = 16384


def auto_batch_size(device=None, *, cap: int = MAX_AUTO_BATCH) -> int:
    """The batch for an accelerator: the largest power of two up to ``cap`` whose
    rollouts fit in half of the device memory JAX may use (``cap`` if it does not say)."""
    device = device or jax.local_devices()[0]
    try:
        limit = (device.memory_stats() or {}).get("bytes_limit")
    except Exception:  # noqa: BLE001 - backends without memory statistics
        limit = None
    if not limit:
        return int(cap)
    n = max(1, int(0.5 * limit // BYTES_PER_ROLLOUT))
    return int(min(cap, 2 ** (n.bit_length() - 1)))


# Per-rollout impact columns (`rollout.landing_summary`): the worst landing's value,
# NaN where no landing made contact.
IMPACT_COLUMNS = (
    "impact_peak_force_n",
    "impact_impulse_ns",
    "impact_velocity_jump_mps",
    "first_contact_time_error_s",
    "zmp_excursion_after_landing_m",
)


def _nan_if_none(x) -> float:
    return np.nan if x is None else float(x)


class ChunkRunner:
    """Callable jobs -> results for `campaign.run_sweep`, caching compiled programs.

    ``batch_size``: the most jobs of a chunk. ``devices``: where the batch runs, sharded
    over them: None = every local device, an int k = the first k local devices, or a
    list of local devices; the compiled batch (:attr:`compiled_batch_size`) is
    ``batch_size`` rounded up to a multiple of their number. ``gait_overrides``: fields
    of `gait.GaitConfig` for every walk (e.g. shorter ``t_init``/``t_final`` in tests).
    ``wcfg``: the whole-body controller's gains and weights (`wbc.WBCConfig`; default
    its defaults), e.g. stiffer swing-foot gains in a sensitivity study. ``params``: the
    robot model's `model.HumanoidParams` (default its defaults), e.g. the constraint
    solver's caps of a sweep's ``[physics]``. ``experiments``: a sweep's experiments
    (``spec.experiments``, or a mapping name -> (terrain ref, overrides)); each job then
    walks its experiment's terrain with that experiment's overrides. Without them each
    job walks the preset its ``terrain`` column names, as shipped (jobs built by hand,
    or a sweep whose experiments override nothing).
    """

    def __init__(
        self,
        batch_size: int,
        *,
        log_every: int = 0,
        progress: bool = True,
        verbose: bool = True,
        devices=None,
        gait_overrides: dict | None = None,
        wcfg=None,
        params=None,
        experiments: Iterable | Mapping | None = None,
    ):
        self.batch_size = int(batch_size)
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size!r}")
        self.log_every = log_every
        # Progress from inside the loop is a host callback, and JAX does not keep programs
        # with host callbacks in its persistent compilation cache: off, a rerun or a
        # resumed sweep loads the program instead of compiling it.
        self.progress = bool(progress)
        self.verbose = verbose
        self.devices = sharding.resolve_devices(devices)
        self.compiled_batch_size = sharding.round_up(self.batch_size, len(self.devices))
        self.gait_overrides = dict(gait_overrides or {})
        self.wcfg = wcfg
        self.params = params
        # the MJX implementation that steps the physics (`sim.physics`): the robot model's
        self.impl = physics.check_impl(getattr(params, "impl", "jax"))
        self.experiments = None if experiments is None else experiment_terrains(experiments)
        self._cache: dict[tuple, ChunkProgram] = {}
        # (terrain ref, overrides, steps) -> cache key: a chunk that hits the cache does
        # not rebuild and hash its MuJoCo model again
        self._keys: dict[tuple, tuple] = {}
        self.last_logs = None
        # the program the last chunk ran on (its plan, tile layout, model)
        self.last_program: ChunkProgram | None = None

    @property
    def device_kind(self) -> str:
        """``platform:kind x count`` of the devices the batch runs on (shards record it)."""
        d = self.devices[0]
        n = len(self.devices)
        return f"{d.platform}:{d.device_kind}" + (f" x {n}" if n > 1 else "")

    def programs(self) -> list[ChunkProgram]:
        """The programs compiled so far (one per distinct terrain structure)."""
        return list(self._cache.values())

    def program(
        self, terrain_ref: str, overrides: dict | None = None, steps: int = 10, *,
        compile: bool = True, perturbed: bool = False,
    ) -> ChunkProgram:  # fmt: skip
        """The chunk program of a terrain preset (with field ``overrides``) and its inputs;
        with ``compile=False`` everything but the compile (``fn`` is then the jitted
        function, ``compile_s`` NaN, nothing cached): for callers that build their own
        program from the parts, like `bench`. ``perturbed``: the program of a perturbed
        sweep (`sim.perturb`: more batched model fields, `VariantParams.pert`)."""
        overrides = dict(overrides or {})
        ref_key = (*_ref_key(terrain_ref, overrides, steps), perturbed)
        if compile and self._keys.get(ref_key) in self._cache:
            return self._cache[self._keys[ref_key]]
        preset = load_terrain(terrain_ref, overrides)
        m_c, layout, ids = _terrain_model(preset, steps, self.gait_overrides, self.params)
        # Keyed by the model, not the preset's name: Experiment 1 and 2 (and any presets
        # that differ only in their draws) share one compiled program.
        key = (_structure_hash(m_c, layout, ids), steps, perturbed)
        self._keys[ref_key] = key
        if key in self._cache:
            return self._cache[key]
        rcfg = rollout.RolloutConfig(
            log_every=self.log_every, progress=self.progress, perturbed=perturbed
        )
        setup = WalkSetup.create(
            "HS", steps, m_c=m_c, rcfg=rcfg, wcfg=self.wcfg, **self.gait_overrides
        )
        # mjx puts on jax.devices()[0], which another process owns under jax.distributed
        dev = self.devices[0]
        impl = self.impl
        if impl == "warp" and (perturbed or len(self.devices) > 1):
            raise InvalidConfig(
                "physics impl = warp runs unperturbed sweeps on one device; use impl = jax "
                "for perturbations or several devices."
            )
        mx = mjx.put_model(m_c, device=dev, impl=impl)
        w = setup.walker(mx)
        sim = rollout.make_simulate(w)
        sched = rollout.pad_schedule(w, setup.schedule)
        B = self.compiled_batch_size
        d1 = physics.put_data(m_c, rollout.initial_data(m_c), impl, B, device=dev)
        d0 = physics.broadcast(d1, B)
        trials = np.zeros(B, int)
        mx_b, in_axes = terrain_lib.batch_model(
            mx, ids, terrain_lib.sample_batch(preset, layout, 0, trials)
        )
        variant = setup.variant
        if perturbed:
            variant = variant._replace(pert=perturb.nominal_params())
            mx_b, in_axes = _with_perturbed_fields(mx_b, in_axes, perturb.batch_fields(
                mx, setup.idx, None, B))  # fmt: skip
        vp = jax.tree_util.tree_map(
            lambda a: jnp.broadcast_to(jnp.asarray(a, jnp.float32), (B,) + np.shape(a)),
            variant,
        )
        axes = (in_axes, 0, None, 0)
        nd = len(self.devices)
        if nd == 1:
            shardings = None
            fn = jax.jit(physics.vmap_warp(sim) if impl == "warp" else jax.vmap(sim, in_axes=axes))
            d0, sched = jax.device_put((d0, sched), dev)
            mx_b, vp = jax.device_put((mx_b, vp), dev)
        else:
            mesh = sharding.batch_mesh(self.devices)
            shardings = sharding.batch_shardings(axes, mesh)
            fn = sharding.shard_vmap(sim, axes, mesh)
            mx_b, d0, sched, vp = jax.device_put((mx_b, d0, sched, vp), shardings)
        if not compile:
            return ChunkProgram(
                setup, mx, layout, ids, preset, fn, sched, d0, in_axes, float("nan"), shardings,
                key[0],
            )  # fmt: skip
        if self.verbose:
            on = f", sharded over {nd} devices" if nd > 1 else ""
            print(
                f"compiling the batched rollout ({B} rollouts, {preset.name}{on}) ...", flush=True
            )
        t0 = time.perf_counter()
        with progress.heartbeat("compiling", enabled=self.verbose):
            compiled = fn.lower(mx_b, d0, sched, vp).compile()
        c = ChunkProgram(
            setup, mx, layout, ids, preset, compiled, sched, d0, in_axes,
            time.perf_counter() - t0, shardings, key[0],
        )  # fmt: skip
        self._cache[key] = c
        if self.verbose:
            print(f"compiled in {c.compile_s:.0f} s", flush=True)
        return c

    def job_terrains(self, jobs: pd.DataFrame) -> list[tuple[str, dict]]:
        """Each job's (terrain ref, overrides): its experiment's (see ``experiments``),
        else its ``terrain`` column's preset as shipped."""
        if "overrides" in jobs.columns:
            raise InvalidConfig(
                "job tables carry no 'overrides' column; pass the experiments' terrain "
                "overrides as ChunkRunner(..., experiments=spec.experiments)."
            )
        if self.experiments is None:
            return [(str(t), {}) for t in jobs["terrain"]]
        out = []
        for name, terrain in zip(jobs["experiment"], jobs["terrain"], strict=True):
            if name not in self.experiments:
                raise InvalidConfig(
                    f"job of experiment {name!r} is not one of this runner's experiments "
                    f"({', '.join(self.experiments)}); build the runner with the "
                    "experiments of the sweep whose jobs it runs."
                )
            ref, ov = self.experiments[name]
            if ref != terrain:
                raise InvalidConfig(
                    f"job of experiment {name!r} names terrain {terrain!r}, but the "
                    f"runner's experiment {name!r} walks {ref!r}; build the runner with "
                    "the experiments of the sweep whose jobs it runs."
                )
            out.append((ref, ov))
        return out

    def chunk_presets(self, jobs: pd.DataFrame, c: ChunkProgram) -> list:
        """Each job's own terrain preset; a chunk may mix presets (``mix_experiments``)
        only where they share the compiled program (`terrain_structure`)."""
        by_key = {}
        out = []
        for (ref, ov), steps in zip(self.job_terrains(jobs), jobs["steps"], strict=True):
            ref_key = _ref_key(ref, ov, int(steps))
            if ref_key not in by_key:
                preset = load_terrain(ref, ov)
                if preset != c.preset:
                    if ref_key not in self._keys:
                        mine = terrain_structure(
                            preset, int(steps), self.gait_overrides, self.params
                        )
                        self._keys[ref_key] = (mine, int(steps))
                    if self._keys[ref_key][0] != c.structure:
                        raise InvalidConfig(
                            f"terrains {c.preset.name!r} and {preset.name!r} need different "
                            "simulation programs, so their rollouts cannot share a chunk; "
                            "set mix_experiments = false in the sweep file."
                        )
                by_key[ref_key] = preset
            out.append(by_key[ref_key])
        return out

    def __call__(self, jobs: pd.DataFrame) -> pd.DataFrame:
        ref, ov = self.job_terrains(jobs.iloc[:1])[0]
        perturbed = "perturbation" in jobs.columns
        c = self.program(ref, ov, int(jobs["steps"].iloc[0]), perturbed=perturbed)
        self.last_program = c
        n = len(jobs)
        B = self.compiled_batch_size
        if n > B:
            raise ValueError(f"a chunk of {n} jobs exceeds the compiled batch size {B}")
        padded = pd.concat([jobs] + [jobs.iloc[[0]]] * (B - n), ignore_index=True)
        seeds = padded.seed.to_numpy()
        presets = self.chunk_presets(padded, c)
        samples = [
            terrain_lib.sample_terrain(p, c.layout, int(s), int(t))
            for p, s, t in zip(presets, seeds, padded.trial.to_numpy(), strict=True)
        ]
        samples = terrain_lib.TerrainSample(*(np.stack(x) for x in zip(*samples, strict=True)))
        mx_b, in_axes = terrain_lib.batch_model(c.mx, c.tile_ids, samples)
        vp = variant_batch(padded)
        if perturbed:
            nominal = (c.setup.wcfg.friction, c.setup.rcfg.ft_threshold)
            vp = vp._replace(pert=perturb.perturb_params(padded, *nominal))
            fields = perturb.batch_fields(c.mx, c.setup.idx, padded, B)
            mx_b, _ = _with_perturbed_fields(mx_b, in_axes, fields)
        vp = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float32), vp)
        if c.shardings is None:
            mx_b, vp = jax.device_put((mx_b, vp), self.devices[0])
        else:
            mx_b, vp = jax.device_put((mx_b, vp), (c.shardings[0], c.shardings[3]))
        sim_s = float(np.shape(c.sched.com_pos)[0]) / 1000.0  # control ticks at 1 kHz
        label = f"{jobs['experiment'].iloc[0]} chunk {int(jobs['chunk'].iloc[0])}" if (
            "chunk" in jobs.columns) else "chunk"  # fmt: skip
        with progress.Progress(n, sim_s, label) if self.verbose else contextlib.nullcontext():
            met, log, _ = jax.block_until_ready(c.fn(mx_b, c.d0, c.sched, vp))
        met = jax.tree_util.tree_map(np.asarray, met)
        self.last_logs = log if self.log_every else None
        rows = []
        for i in range(n):
            mi = jax.tree_util.tree_map(lambda a, i=i: a[i], met)
            s = rollout.summarize(mi, c.setup.plan, c.setup.rcfg)
            window = s["window_peak_force_n"]
            # The first landing on raised ground: landing j (1-based) is entry j - 1 of the
            # per-landing lists (one per planned swing); NaN without one or a contact there.
            p, per = presets[i], s["landings"]
            slot = p.landings[0] - 1 if p.landings else -1
            first_tile = {
                f"first_tile_{m.removeprefix('first_')}": (
                    _nan_if_none(per[m][slot]) if 0 <= slot < len(per[m]) else np.nan
                )
                for m in (
                    "impact_peak_force_n",
                    "impact_velocity_jump_mps",
                    "impact_impulse_ns",
                    "first_contact_time_error_s",
                )
            }
            obstacle = p.kind == "obstacle"
            rows.append(
                {
                    "job": int(jobs.job.iloc[i]),
                    "success": bool(s["success"]),
                    "failure_mode": s["failure_mode"],
                    "failure_time_s": (
                        float(s["failure_time_s"]) if s["failure_time_s"] else np.nan
                    ),
                    "steps_completed": int(s["steps_completed"]),
                    "failed_landing": int(s["failed_landing"]),
                    **{k: _nan_if_none(s[k]) for k in IMPACT_COLUMNS},
                    "window_peak_force_n": float(max(window)) if window else np.nan,
                    "foot_placement_error_max_m": s["foot_placement_error_max_m"],
                    "foot_z_error_m": s["foot_z_error_m"],
                    "foot_z_vel_error_mps": s["foot_z_vel_error_mps"],
                    "com_error_rms_m": s["com_tracking_rms_m"],
                    "zmp_error_rms_m": s["zmp_tracking_rms_m"],
                    "slip_max_m": s["slip_max_m"],
                    "qp_failures": s["qp_failures"],
                    "severity": float(samples.max_height[i]),
                    "max_height_m": float(samples.max_height[i]),
                    "max_tilt_deg": float(np.rad2deg(samples.max_tilt[i])),
                    "max_trunk_tilt_deg": s["max_trunk_tilt_deg"],
                    **first_tile,
                    "obstacle_height_m": float(samples.height[i, 0]) if obstacle else np.nan,
                    "obstacle_offset_m": float(samples.offset[i, 0]) if obstacle else np.nan,
                }
            )
        return pd.DataFrame(rows)

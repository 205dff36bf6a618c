"""Command line interface: ``mjx-landing <command>``.

Heavy imports (jax, mujoco) happen inside the commands, so argument errors are
reported at once, before anything is imported or compiled.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _cmd_info(args: argparse.Namespace) -> int:
    from importlib import metadata

    import jax
    import mujoco

    from mjx_landing.plant import model as model_lib

    def version(dist: str) -> str:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return "not installed"

    print("mjx-landing", version("mjx-landing"))
    for dist in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "qpsolvers", "numpy"):
        print(f"{dist:12s} {version(dist)}")
    print("jax backend ", jax.default_backend())
    for dev in jax.devices():
        print(f"  device     {dev.id}: {dev.device_kind} ({dev.platform})")
    m = model_lib.load_model()
    mass = float(sum(m.body_mass))
    n_hinge = int((m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE).sum())
    print(f"model        {model_lib.DEFAULT_XML_PATH.name}: mass {mass:.2f} kg, ")
    print(f"             nq={m.nq} nv={m.nv} (free joint + {n_hinge} hinges), nu={m.nu}")
    print(f"             timestep {m.opt.timestep * 1e3:.2f} ms ({1 / m.opt.timestep:.0f} Hz)")
    return 0


def _fail(message: str) -> int:
    print(f"mjx-landing: error: {message}", file=sys.stderr)
    return 2


def _gains_arg(value: str):
    """A gain-set name, or a TOML file with m, b, k (or m1..k3) entries."""
    from pathlib import Path

    if value.endswith(".toml"):
        import tomllib

        from mjx_landing.errors import InvalidConfig

        path = Path(value)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise InvalidConfig(f"gain file {path} does not exist.") from None
        except tomllib.TOMLDecodeError as e:
            raise InvalidConfig(f"gain file {path} is not valid TOML: {e}.") from None
        return data.get("gains", data)
    return value


def _cmd_walk(args: argparse.Namespace) -> int:
    import json
    import time
    from pathlib import Path

    # Every argument is checked before JAX or MuJoCo are imported.
    if args.style not in ("FF", "HS"):
        return _fail(f"unknown --style {args.style!r}: use FF (flat foot) or HS (heel strike).")
    if args.steps < 0:
        return _fail(f"--steps must be >= 0, got {args.steps}.")
    if args.heel_angle is not None and not 0.0 <= args.heel_angle <= 18.0:
        return _fail(f"--heel-angle must be within 0..18 degrees, got {args.heel_angle}.")
    if args.backend not in ("mjx", "mujoco"):
        return _fail(f"unknown --backend {args.backend!r}: use mjx or mujoco.")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return _fail(f"--out {out} exists and is not a directory.")

    import numpy as np

    from mjx_landing.analysis import plots
    from mjx_landing.errors import MjxLandingError
    from mjx_landing.sim import rollout
    from mjx_landing.sim import walk as walk_lib

    t_start = time.perf_counter()
    try:
        setup = walk_lib.WalkSetup.create(
            args.style, args.steps, args.heel_angle, hac=args.hac, gains=_gains_arg(args.gains)
        )
    except (MjxLandingError, ValueError) as e:
        return _fail(str(e))
    out.mkdir(parents=True, exist_ok=True)
    sim_s = float(setup.plan.time[-1] + setup.gait.dt)
    print(
        f"walk: {args.style}, {args.steps} steps ({setup.plan.n_swings} swings), "
        f"{sim_s:.1f} s simulated on {args.backend}" + (" with exact QPs" if args.exact_qp else ""),
        flush=True,
    )
    if args.backend == "mjx":
        print("compiling the rollout (about a minute or two on a laptop CPU) ...", flush=True)
        met, log, timing = walk_lib.run_mjx(setup)
    else:
        from tqdm import tqdm

        bar = tqdm(total=setup.plan.time.size, unit="tick", desc="mujoco", leave=False)

        def progress(done, total):
            bar.update(done - bar.n)

        met, log, timing = walk_lib.run_mujoco(setup, exact_qp=args.exact_qp, progress=progress)
        bar.close()
    summary = rollout.summarize(met, setup.plan, setup.rcfg)
    summary.update(
        style=args.style,
        steps=args.steps,
        heel_angle_deg=setup.gait.heel_strike_angle_deg if args.style == "HS" else 0.0,
        backend=args.backend,
        exact_qp=bool(args.exact_qp),
        pelvis_travel_m=float(log.qpos[-1, 0] - log.qpos[0, 0]),
        sim_seconds=sim_s,
        compile_seconds=timing["compile_s"],
        run_seconds=timing["run_s"],
        wall_seconds=time.perf_counter() - t_start,
    )
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    traj = {k: np.asarray(v) for k, v in log._asdict().items()}
    np.savez_compressed(
        out / "trajectory.npz",
        **traj,
        footstep_pos=setup.plan.footstep_pos,
        footstep_foot=setup.plan.footstep_foot,
        footstep_time=setup.plan.footstep_time,
    )
    verdict = "walked" if summary["success"] else f"FAILED ({summary['failure_mode']})"
    title = f"{args.style} {args.steps} steps on {args.backend}: {verdict}"
    plots.walk_figure(traj, out / "walk.png", title)
    print(
        f"{verdict}: {summary['steps_completed']}/{summary['steps_planned']} swings, "
        f"pelvis travel {summary['pelvis_travel_m']:.3f} m, "
        f"foot placement error max {summary['foot_placement_error_max_m'] * 100:.2f} cm, "
        f"CoM RMS {summary['com_tracking_rms_m'] * 100:.2f} cm, "
        f"ZMP RMS {summary['zmp_tracking_rms_m'] * 100:.2f} cm, "
        f"wall {summary['wall_seconds']:.0f} s (compile {timing['compile_s']:.0f} s)"
    )
    print(f"wrote {out}/summary.json, trajectory.npz, walk.png")
    return 0 if summary["success"] else 1


def _device_kind() -> str:
    import jax

    d = jax.devices()[0]
    return f"{d.platform}:{d.device_kind}"


def _cluster(args: argparse.Namespace):
    """(Cluster, None) from the `table2`/`sweep` worker flags, or (None, error sentence)."""
    from mjx_landing.campaign import workers

    c = workers.Cluster(args.num_processes, args.process_id, args.coordinator)
    return (None, workers.cluster_error(c)) if workers.cluster_error(c) else (c, None)


def _start_cluster(cluster, args: argparse.Namespace) -> None:
    """jax.distributed for workers with a coordinator: before JAX touches a device."""
    if cluster.distributed and not args.dry_run:
        from mjx_landing.campaign import workers

        workers.init_distributed(cluster)


def _chunking(spec, out, chunk_size: int | None, on_gpu: bool, n_local: int):
    """The spec with the chunk size and experiment mixing this run uses: a resumed
    folder's own (the job order depends on them), else the accelerator's batch and one
    program across experiments on a GPU. ``chunk_size`` is --chunk-size (None: not
    given). A folder where nothing has been computed yet (after running out of device
    memory, say) binds nothing."""
    import dataclasses

    from mjx_landing.campaign import sweep
    from mjx_landing.sim import runner as experiment

    # What binds a resumed run is a folder with saved chunks (as in `sweep._resolve`).
    stored = sweep._read_sweep_json(out) if sweep.has_shards(out) else None
    if stored is not None and stored.get("fingerprint") == spec.fingerprint:
        # a resumed sweep keeps its chunks (the job order depends on them)
        spec = dataclasses.replace(spec, chunk_size=int(stored["chunk_size"]))
    elif on_gpu and chunk_size is None:
        # A preset's chunk size is sized for a CPU; an accelerator wants thousands.
        auto = experiment.auto_batch_size() * n_local
        if auto > spec.chunk_size:
            spec = dataclasses.replace(spec, chunk_size=auto)
            print(f"chunks of up to {auto} rollouts on this device (--chunk-size sets it)")
    if (
        on_gpu
        and stored is None
        and not spec.mix_experiments
        and len(spec.experiments) > 1
        and experiment.experiments_share_program(spec)
    ):
        # One batch across experiments (Table II's exp1 and exp2 run the same program):
        # 1,000 terrains per cell are one chunk of 8,000, not two half-size ones.
        spec = dataclasses.replace(spec, mix_experiments=True)
        print("chunks mix experiments (their terrains share one program)")
    return spec


def _run_sweep_cmd(spec, out, args, title: str, cluster) -> int:
    """Shared by `table2` and `sweep`: run or resume (this worker's chunks), then write
    the results and the report (process 0, or the last independent worker)."""
    import time

    from mjx_landing.campaign import sweep, workers

    n, pid = cluster.num_processes, cluster.process_id
    if args.dry_run:
        sweep.run_sweep(
            spec, out, lambda jobs: None, dry_run=True, seconds_per_rollout=args.estimate,
            process_id=pid, num_processes=n,
        )  # fmt: skip
        return 0
    _start_cluster(cluster, args)
    import jax

    from mjx_landing.sim import runner as experiment

    on_gpu = jax.default_backend() != "cpu"
    n_local = len(jax.local_devices())
    who = f", worker {pid} of {n}" if n > 1 else ""
    print(f"device: {_device_kind()} ({n_local} local device(s){who})", flush=True)
    spec = _chunking(spec, out, getattr(args, "chunk_size", None), on_gpu, n_local)
    # Compile for the largest chunk only: one terrain per experiment needs 4, not 64.
    biggest = sweep.largest_chunk(spec)
    runner = experiment.ChunkRunner(biggest, wcfg=spec.wbc_config(), params=spec.physics_params())
    # Non-default settings: printed now, and they head the report, so a table says what
    # produced it.
    settings = {
        label: ", ".join(f"{k}={v}" for k, v in fields)
        for label, fields in (("controller", spec.controller), ("physics", spec.physics))
        if fields
    }
    for label, text in settings.items():
        print(f"{label}: {text}", flush=True)
    if runner.compiled_batch_size != biggest:
        print(
            f"note: chunks of {biggest} are padded to {runner.compiled_batch_size} "
            f"rollouts (a multiple of the {n_local} devices); a chunk size that is a multiple "
            "avoids the waste.",
            flush=True,
        )
    t0 = time.perf_counter()
    meta = {
        "command": " ".join(sys.argv),
        "device": _device_kind(),
        "seed": spec.seed,
        "config": spec.to_dict(),
        "gpu": on_gpu,
        "local_devices": n_local,
        "num_processes": n,
    }

    def finish(df):
        from mjx_landing.analysis import report  # only where the results are written

        wall = time.perf_counter() - t0
        sweep.finalize(out, {**meta, "wall_time_s": wall})
        paths = report.write_table2(
            df,
            out,
            title=title,
            meta={
                "device": meta["device"],
                "seed": spec.seed,
                **settings,
                "wall time [s]": round(wall, 1),
            },
        )
        names = ", ".join(p.name for p in (paths.md, paths.csv, paths.png))
        print(f"wrote {out}/results.parquet, run.json, {names}")
        print(paths.md.read_text())

    try:
        df = workers.run_sweep_worker(spec, out, runner, cluster, meta=meta, finish=finish)
    except workers.ClusterError as e:
        print(f"mjx-landing: worker {pid} of {n}: {e}", file=sys.stderr)
        return 1
    if df is None:
        print(
            f"worker {pid} of {n}: done; "
            + (
                "process 0 wrote the results."
                if cluster.distributed
                else "the last worker to finish writes the results."
            )
        )
    return 0


def _gains_for_sweep(value: str):
    g = _gains_arg(value)
    if isinstance(g, str):
        return [g]
    from pathlib import Path

    from mjx_landing.config.gains import make_gains

    vals = make_gains(g)
    return [{"name": Path(value).stem, **{n: list(map(float, getattr(vals, n))) for n in "mbk"}}]


def _cmd_table2(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mjx_landing.campaign import settings, sweep
    from mjx_landing.errors import MjxLandingError

    if args.terrains is not None and args.terrains <= 0:
        return _fail(f"--terrains must be a positive integer, got {args.terrains}.")
    cluster, err = _cluster(args)
    if err:
        return _fail(err)
    try:
        overrides: dict = {"seed": args.seed}
        if args.terrains is None:
            _start_cluster(cluster, args)  # before JAX picks its backend
            import jax

            # The same command scales up where there is an accelerator. On a 2-core CPU
            # one terrain per experiment (8 rollouts) takes about 4.5 minutes, most of it
            # compiling; 16 take about an hour.
            args.terrains = 1 if jax.default_backend() == "cpu" else 1000
        overrides["terrains"] = args.terrains
        if args.gains is not None:
            overrides["gains"] = _gains_for_sweep(args.gains)
        if args.chunk_size is not None:
            overrides["chunk_size"] = args.chunk_size
        if args.controller is not None:
            overrides["controller"] = settings.parse_fields(args.controller)
        if args.physics is not None:
            overrides["physics"] = settings.parse_fields(args.physics)
        spec = sweep.load_sweep(args.config or "table2", overrides=overrides)
    except MjxLandingError as e:
        return _fail(str(e))
    return _run_sweep_cmd(
        spec, Path(args.out), args, "Table II: landing success on uneven terrain", cluster
    )


def _cmd_sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mjx_landing.campaign import sweep
    from mjx_landing.errors import MjxLandingError

    cluster, err = _cluster(args)
    if err:
        return _fail(err)
    try:
        spec = sweep.load_sweep(args.file)
    except MjxLandingError as e:
        return _fail(str(e))
    return _run_sweep_cmd(spec, Path(args.out), args, f"Sweep {spec.name}", cluster)


def _cmd_report(args: argparse.Namespace) -> int:
    from mjx_landing.analysis import report

    try:
        paths = report.rebuild_report(args.dir)
    except (FileNotFoundError, ValueError) as e:
        return _fail(str(e))
    print(f"wrote {paths.md}, {paths.csv}, {paths.png}")
    return 0


def _cmd_figures(args: argparse.Namespace) -> int:
    from pathlib import Path

    names = ("fig3", "fig5", "fig6", "fig7")
    which = args.only or list(names)
    bad = [w for w in which if w not in names]
    if bad:
        return _fail(f"unknown figure {bad[0]!r}: use any of {', '.join(names)}.")
    from mjx_landing.paper import figures

    for p in figures.write_all(Path(args.out), which):
        print(f"wrote {p} (and its CSV)")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.batch is not None and any(b <= 0 for b in args.batch):
        return _fail("--batch sizes must be positive integers.")
    wcfg = params = None
    from mjx_landing.campaign import settings
    from mjx_landing.errors import MjxLandingError

    try:
        if args.controller is not None:
            fields = settings.parse_fields(args.controller)
            wcfg = settings.controller_config(fields, "--controller")
        if args.physics is not None:
            params = settings.physics_params(settings.parse_fields(args.physics), "--physics")
    except MjxLandingError as e:
        return _fail(str(e))
    from mjx_landing.sim import bench

    if args.warp and not bench.warp_available():
        return _fail(
            "--warp needs MJX's Warp implementation: pip install warp-lang (a GPU build; "
            "it also runs, slowly, on the CPU), or leave --warp out."
        )
    return bench.main(
        args.quick, args.json, args.batch, args.ticks, warp=args.warp, wcfg=wcfg, params=params
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjx-landing",
        description=(
            "Batched MJX evaluation of humanoid landing on uneven ground: whole-body QP "
            "control, heel-strike walking and hybrid admittance control (Jo, Park, Oh)."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p_info = sub.add_parser("info", help="print versions, JAX devices and the model's mass and DoF")
    p_info.set_defaults(func=_cmd_info)

    p_walk = sub.add_parser("walk", help="walk on flat ground under the whole-body QP controller")
    p_walk.add_argument("--style", default="FF", help="FF (flat foot) or HS (heel strike)")
    p_walk.add_argument("--steps", type=int, default=10, help="number of 0.30 m steps")
    p_walk.add_argument(
        "--heel-angle", type=float, default=None, help="HS toe-up angle at touchdown, deg (5)"
    )
    p_walk.add_argument("--backend", default="mjx", help="mjx (default) or mujoco (C, float64)")
    p_walk.add_argument(
        "--exact-qp", action="store_true", help="mujoco backend: solve QPs exactly (qpsolvers)"
    )
    p_walk.add_argument("--hac", action="store_true", help="with hybrid admittance control")
    p_walk.add_argument(
        "--gains", default="proposed", help="HAC gain set (small|proposed|large) or FILE.toml"
    )
    p_walk.add_argument("--out", default="out/walk", help="output directory")
    p_walk.set_defaults(func=_cmd_walk)

    def sweep_flags(p):
        p.add_argument("--out", required=True, help="output directory (resumable)")
        p.add_argument("--dry-run", action="store_true", help="print the plan, run nothing")
        p.add_argument(
            "--estimate", type=float, default=None, help="seconds per rollout for --dry-run"
        )

    def cluster_flags(p):
        g = p.add_argument_group(
            "several workers", "split the sweep's chunks over processes/hosts (docs/cluster.md)"
        )
        g.add_argument(
            "--num-processes", type=int, default=1, metavar="N", help="workers in all (1)"
        )
        g.add_argument(
            "--process-id", type=int, default=0, metavar="I", help="this worker: 0..N-1 (0)"
        )
        g.add_argument(
            "--coordinator",
            default=None,
            metavar="HOST:PORT",
            help="process 0's address for jax.distributed (same on every worker); without "
            "it the workers run independently",
        )

    p_t2 = sub.add_parser("table2", help="the paper's Table II on N random terrains per experiment")
    p_t2.add_argument(
        "--terrains", type=int, default=None, help="terrains per experiment (CPU 1, GPU 1000)"
    )
    p_t2.add_argument("--seed", type=int, default=0, help="master seed of the terrains")
    p_t2.add_argument(
        "--gains", default=None, help="HAC gain set (small|proposed|large) or FILE.toml"
    )
    p_t2.add_argument(
        "--config", default=None, help="sweep TOML to start from (sweeps/table2.toml)"
    )
    p_t2.add_argument("--chunk-size", type=int, default=None, help="rollouts per batch/chunk")
    p_t2.add_argument(
        "--controller",
        default=None,
        metavar="K=V,...",
        help="whole-body controller settings (wbc.WBCConfig fields), e.g. "
        "qp_iterations=5,qp_split=false; recorded with the sweep",
    )
    p_t2.add_argument(
        "--physics",
        default=None,
        metavar="K=V,...",
        help="MJX constraint-solver caps (model.HumanoidParams solver_iterations, "
        "ls_iterations), default 4 and 4, e.g. solver_iterations=8,ls_iterations=8; recorded",
    )
    sweep_flags(p_t2)
    cluster_flags(p_t2)
    p_t2.set_defaults(func=_cmd_table2)

    p_sw = sub.add_parser("sweep", help="run a sweep defined in a TOML file (see sweeps/)")
    p_sw.add_argument("file", help="sweeps/FILE.toml or a sweep name")
    sweep_flags(p_sw)
    cluster_flags(p_sw)
    p_sw.set_defaults(func=_cmd_sweep)

    p_f = sub.add_parser("figures", help="the paper's Fig. 3, 5, 6, 7 from our own rollouts")
    p_f.add_argument("--out", required=True, help="output directory")
    p_f.add_argument("--only", nargs="+", default=None, help="a subset: fig3 fig5 fig6 fig7")
    p_f.set_defaults(func=_cmd_figures)

    p_b = sub.add_parser("bench", help="throughput: MJX physics, full loop, MuJoCo C")
    p_b.add_argument("--quick", action="store_true", help="a short run for the CPU")
    p_b.add_argument("--json", default=None, help="write the rows as JSON here")
    p_b.add_argument("--batch", type=int, nargs="+", default=None, help="batch sizes")
    p_b.add_argument("--ticks", type=int, default=None, help="control ticks per timed run")
    p_b.add_argument(
        "--warp", action="store_true",
        help="also time MJX's Warp implementation against its JAX one (physics only)",
    )  # fmt: skip
    p_b.add_argument(
        "--controller", default=None, metavar="K=V,...", help="wbc.WBCConfig fields, as table2's"
    )
    p_b.add_argument("--physics", default=None, metavar="K=V,...", help="solver caps, as table2's")
    p_b.set_defaults(func=_cmd_bench)

    p_rep = sub.add_parser("report", help="rebuild table2.md/csv/png from a sweep's results")
    p_rep.add_argument("dir", help="a sweep output directory")
    p_rep.set_defaults(func=_cmd_report)

    from mjx_landing.tuning import doe  # JAX-free at import; JAX only inside their commands
    from mjx_landing.tuning import grad as tune

    doe.add_parser(sub)
    tune.add_parser(sub)
    return parser


def compile_cache_dir() -> str | None:
    """Where compiled programs are kept between runs: ``$MJX_LANDING_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/mjx-landing/xla`` (``~/.cache/...``); an empty variable turns it off."""
    import os
    from pathlib import Path

    env = os.environ.get("MJX_LANDING_CACHE_DIR")
    if env is not None:
        return env or None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "mjx-landing" / "xla")


def _enable_compile_cache() -> None:
    """JAX's persistent compilation cache, keyed by the program: a rerun, a resumed sweep,
    or a second experiment whose terrain has the same structure (exp1 after exp2, a
    severity ladder) loads the executable instead of compiling it again (1-2 min each on
    a GPU). Only programs that took a second or more to compile are stored."""
    import os

    path = compile_cache_dir()
    if not path:
        return
    if "jax" in sys.modules:  # already imported (a caller's process): set it live
        import jax

        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    else:  # read by JAX when it is imported; commands that never need it stay fast
        os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", path)
        os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    from mjx_landing.errors import MjxLandingError

    if not getattr(args, "dry_run", False):
        _enable_compile_cache()

    try:
        return int(args.func(args))
    except MjxLandingError as e:
        return _fail(str(e))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

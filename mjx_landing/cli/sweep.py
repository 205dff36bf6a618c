"""``mjx-landing table2``, ``sweep`` and ``report``: run or resume a Monte Carlo sweep on
the MJX batch runner, and rebuild a sweep's report from its results."""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

from mjx_landing.cli import common

__all__ = [
    "add_parser",
    "add_report_parser",
    "check_presets",
    "chunking",
    "cmd_report",
    "cmd_sweep",
    "cmd_table2",
    "plan_line",
    "run_flags",
    "run_sweep_command",
    "spec_for_device",
    "statistic_command",
    "write_table2_report",
]


def add_parser(subparsers) -> None:
    """Add the ``table2`` and ``sweep`` subcommands to ``subparsers`` (``report``:
    `add_report_parser`, so that the help lists it after ``bench``)."""
    p = subparsers.add_parser(
        "table2", help="the paper's Table II on N random terrains per experiment"
    )
    p.add_argument(
        "--terrains", type=int, default=None,
        help="terrains per experiment (default: the --config file's; without --config 1 on "
        "a CPU, 1000 on an accelerator)",
    )  # fmt: skip
    p.add_argument(
        "--seed", type=int, default=None,
        help="master seed of the terrains (default: the --config file's, else 0)",
    )  # fmt: skip
    p.add_argument("--gains", default=None, help=f"{common.GAINS_HELP} (default: the sweep file's)")
    p.add_argument(
        "--config", default=None,
        help="sweep TOML to start from (default: sweeps/table2.toml)",
    )  # fmt: skip
    p.add_argument(
        "--chunk-size", type=int, default=None,
        help="rollouts per batch/chunk (default: the sweep file's; on an accelerator as "
        "many as half its memory holds, up to 16384 a device, if that is more)",
    )  # fmt: skip
    p.add_argument(
        "--controller",
        default=None,
        metavar="K=V,...",
        help="whole-body controller settings (wbc.WBCConfig fields), e.g. "
        "qp_iterations=5,qp_split=false; recorded with the sweep (default: WBCConfig's)",
    )
    p.add_argument(
        "--margin", default=None, metavar="DIR",
        help="a finished `margin` run: its s50 per variant stands beside the cells",
    )  # fmt: skip
    run_flags(p)
    common.add_cluster_flags(p)
    p.set_defaults(func=cmd_table2)

    p = subparsers.add_parser("sweep", help="run a sweep defined in a TOML file (see sweeps/)")
    p.add_argument("file", help="sweeps/FILE.toml or a sweep name")
    run_flags(p)
    common.add_cluster_flags(p)
    p.set_defaults(func=cmd_sweep)


def add_report_parser(subparsers) -> None:
    """Add the ``report`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "report", help="rebuild table2.md/csv/png and report.html from a sweep's results"
    )
    p.add_argument("dir", help="a sweep output directory")
    p.add_argument(
        "--partial", action="store_true",
        help="report a sweep that is not complete yet (its first line says so); default: "
        "refuse it",
    )  # fmt: skip
    p.set_defaults(func=cmd_report)


def run_flags(p: argparse.ArgumentParser) -> None:
    """--setup, --layout, --out, --no-progress, --dry-run and --estimate."""
    common.add_setup_flags(p)
    p.add_argument("--out", required=True, help="output directory (resumable)")
    p.add_argument(
        "--no-progress", action="store_true",
        help="no progress from inside the compiled loop: the program then goes into the "
        "persistent compile cache, so a rerun or resume loads it instead of compiling "
        "(JAX keeps no program with a host callback); default: progress on",
    )  # fmt: skip
    p.add_argument("--dry-run", action="store_true", help="print the plan, run nothing")
    p.add_argument(
        "--estimate", type=float, default=None,
        help="seconds per rollout for --dry-run's time estimate (default: none, unknown)",
    )  # fmt: skip


def chunking(spec, out: Path, chunk_size: int | None, on_gpu: bool, n_local: int):
    """The spec with the chunk size and experiment mixing this run uses: a resumed
    folder's own (the job order depends on them), else the accelerator's batch and one
    program across experiments on a GPU. ``chunk_size`` is --chunk-size (None: not
    given). A folder where nothing has been computed yet (after running out of device
    memory, say) binds nothing."""
    import dataclasses

    from mjx_landing.campaign import store
    from mjx_landing.sim import runner as experiment

    # What binds a resumed run is a folder with saved chunks (as in `store.resolve`).
    stored = store.read_sweep_json(out) if store.has_shards(out) else None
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


def plan_line(s, origins: dict[str, str]) -> str:
    """The plan's values with where each came from (an option, the sweep file, a default)."""
    from mjx_landing.campaign import spec as spec_lib

    return "plan: " + "; ".join(
        f"{k} {v} ({origins[k]})" for k, v in spec_lib.plan_values(s).items()
    )


def statistic_command(args: argparse.Namespace, build, title: str, kind: str, write, describe):
    """Run a command that is one sweep and a statistic of its results (``impacts``,
    ``tracking``): check ``--terrains``, ``--seed`` and ``--chunk-size`` and the spec
    ``build(n)`` makes before JAX, print the plan (``describe(spec)`` names what runs),
    run or resume it, and write the statistic with ``write(out, results, meta) ->
    [md, ...]``; run.json keeps ``kind`` so that `report DIR` writes it again."""
    from mjx_landing.campaign import workers
    from mjx_landing.errors import MjxLandingError

    for flag, v in (("--terrains", args.terrains), ("--chunk-size", args.chunk_size)):
        if v is not None and v <= 0:
            return common.fail(f"{flag} must be a positive integer, got {v}.")
    if args.seed < 0:
        return common.fail(f"--seed must be an integer >= 0, got {args.seed}.")
    cluster = workers.Cluster(1, 0, None)
    try:
        s, _ = spec_for_device(build, args.terrains, args, cluster, 4, 200)
    except MjxLandingError as e:
        return common.fail(str(e))
    print(f"plan: {describe(s)} on {s.experiments[0].terrain}, seed {s.seed}, "
          f"{s.terrains} terrains ({s.n_rollouts} rollouts)")  # fmt: skip

    def writer(df, out: Path, spec, title: str, head: dict, finalize) -> str:
        meta = {**head, "terrain": spec.experiments[0].terrain, "title": title}
        # What `report DIR` needs to write the same files again.
        finalize({"kind": kind, "title": title, "meta": meta})
        paths = write(out, df, meta)
        return f"wrote {', '.join(str(p) for p in paths)}\n" + paths[0].read_text()

    return run_sweep_command(s, Path(args.out), args, title, cluster, writer)


def spec_for_device(build, terrains, args, cluster, on_cpu: int, on_accelerator: int):
    """``(build(n), origin)`` with n = ``terrains``, or, where it is None, the device's
    default: ``build(1)`` is checked first (the presets too, and that --out can be
    written), so that no bad input waits for JAX to start. ``origin`` says where n came
    from (None: given)."""
    s = build(terrains or 1)
    check_presets(s)
    if terrains is not None:
        return s, None
    if not args.dry_run:  # a folder that cannot be written is said before JAX
        from mjx_landing.campaign import lock

        with lock.hold(Path(args.out), cluster.process_id, cluster.num_processes):
            pass
    common.start_cluster(cluster, args)  # before JAX picks its backend
    import jax

    cpu = jax.default_backend() == "cpu"
    n = on_cpu if cpu else on_accelerator
    return build(n), f"default on {'a CPU' if cpu else 'an accelerator'}"


def check_presets(spec) -> None:
    """Every terrain preset of the sweep with its overrides, as the run will build them:
    `InvalidConfig` naming the experiment (no JAX, no MuJoCo)."""
    from mjx_landing.errors import InvalidConfig
    from mjx_landing.plant.terrain import preset

    for e in spec.experiments:
        try:
            preset.load_with_overrides(e.terrain, e.overrides_dict)
        except InvalidConfig as err:
            raise InvalidConfig(f"experiment {e.name!r}: {err}") from None


def _dry_run_spec(spec, out: Path, args: argparse.Namespace):
    """The chunking the run would use on the device found here (imports JAX, after every
    file has been checked)."""
    import jax

    on_gpu = jax.default_backend() != "cpu"
    n_local = len(jax.local_devices())
    print(f"device found: {common.device_kind()} ({n_local} local device(s))")
    return chunking(spec, out, getattr(args, "chunk_size", None), on_gpu, n_local)


def _settings_lines(spec) -> dict[str, str]:
    """The sweep's setup and non-default controller and physics settings, as printed and
    as they head the report (so a table says what produced it)."""
    out = {"setup": spec.setup} if spec.setup != "default" else {}
    out.update(
        (label, ", ".join(f"{k}={v}" for k, v in fields))
        for label, fields in (("controller", spec.controller), ("physics", spec.physics))
        if fields
    )
    return out


def write_table2_report(
    df, out: Path, spec, title: str, head: dict, finalize, margin: str | None = None
) -> str:
    """The Table II report of a finished sweep (after ``finalize(record)`` has written
    run.json with the record `report DIR` rebuilds it from); returns what to print."""
    from mjx_landing.analysis import report  # only where the results are written

    rep = _report_record(spec, title, head)
    if margin is not None:
        rep["margin"] = str(margin)
    finalize(rep)
    paths = report.write_table2(df, out, **rep)
    names = ", ".join(p.name for p in (paths.md, paths.csv, paths.png, paths.html))
    text = f"wrote {out}/results.parquet, run.json, {names}\n" + paths.md.read_text()
    for p in _sensitivity(df, out, rep.get("meta")):
        text += f"wrote {p}\n" + (p.read_text() if p.suffix == ".md" else "")
    return text


def _sensitivity(df, out: Path, meta) -> list:
    """A perturbed sweep's sensitivity table (`analysis.sensitivity`); none otherwise."""
    if "perturbation" not in df.columns:
        return []
    from mjx_landing.analysis import sensitivity

    return sensitivity.write_sensitivity(out, df, meta)


def run_sweep_command(
    spec, out: Path, args: argparse.Namespace, title: str, cluster, writer=None
) -> int:
    """Run or resume a sweep for a command (this worker's chunks), then write the results
    and, with ``writer`` (default `write_table2_report`), the report: process 0, or the
    last independent worker."""
    return _run(spec, out, args, title, cluster, writer)


def _run(spec, out: Path, args: argparse.Namespace, title: str, cluster, writer=None) -> int:
    """Shared by `table2` and `sweep`: run or resume (this worker's chunks), then write
    the results and the report (process 0, or the last independent worker)."""
    from mjx_landing.campaign import engine
    from mjx_landing.campaign import spec as spec_lib

    n, pid = cluster.num_processes, cluster.process_id
    if spec.n_rollouts > spec_lib.MAX_ROLLOUTS:
        return common.fail(
            f"the sweep has {spec.n_rollouts:,} rollouts, more than {spec_lib.MAX_ROLLOUTS:,}; "
            "lower its terrains or split it into several sweeps."
        )
    check_presets(spec)  # before sweep.json is written or JAX starts
    if args.dry_run:
        spec = _dry_run_spec(spec, out, args)
        engine.run_sweep(
            spec, out, lambda chunk: None, dry_run=True, seconds_per_rollout=args.estimate,
            process_id=pid, num_processes=n,
        )  # fmt: skip
        return 0
    from mjx_landing.campaign import lock

    # Held for the whole run (the engine's own hold re-enters it): a second run, a
    # read-only folder or an --out under a file stop here, before JAX starts.
    with lock.hold(out, pid, n):
        return _run_locked(spec, out, args, title, cluster, writer or write_table2_report)


def _run_locked(spec, out: Path, args: argparse.Namespace, title: str, cluster, writer) -> int:
    """`_run` once the folder's lock is held."""
    import time

    from mjx_landing.campaign import engine, jobs, workers

    n, pid = cluster.num_processes, cluster.process_id
    common.start_cluster(cluster, args)
    import jax

    from mjx_landing.sim import runner as experiment

    on_gpu = jax.default_backend() != "cpu"
    n_local = len(jax.local_devices())
    who = f", worker {pid} of {n}" if n > 1 else ""
    print(f"device: {common.device_kind()} ({n_local} local device(s){who})", flush=True)
    spec = chunking(spec, out, getattr(args, "chunk_size", None), on_gpu, n_local)
    # Compile for the largest chunk only: one terrain per experiment needs 4, not 64.
    biggest = jobs.largest_chunk(spec)
    runner = experiment.ChunkRunner(
        biggest,
        wcfg=spec.wbc_config(),
        params=spec.physics_params(),
        experiments=spec.experiments,
        progress=not getattr(args, "no_progress", False),
    )
    settings = _settings_lines(spec)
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
        "device": common.device_kind(),
        "seed": spec.seed,
        "config": spec.to_dict(),
        "gpu": on_gpu,
        "local_devices": n_local,
        "num_processes": n,
    }

    def finish(df):
        wall = time.perf_counter() - t0
        head = {"device": meta["device"], "seed": spec.seed, **settings}
        head["wall time [s]"] = round(wall, 1)

        def finalize(record):
            engine.finalize(out, {**meta, "wall_time_s": wall, "report": record})

        print(writer(df, out, spec, title, head, finalize))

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


def _report_record(spec, title: str, meta: dict) -> dict:
    """Everything the report says (title, metadata, settings), kept in run.json so that
    `report DIR` rebuilds the same files."""
    from mjx_landing.campaign import provenance
    from mjx_landing.campaign import spec as spec_lib
    from mjx_landing.sim import criteria, rollout

    rcfg = rollout.RolloutConfig()  # the runner's: no logs, default criteria
    env = provenance.environment_meta()
    return {
        "title": title,
        "meta": meta,
        "settings": {
            "success_criteria": criteria.success_criteria(rcfg),
            "success_criteria_tilt_deg": rcfg.max_tilt_deg,
            "engine_version": spec_lib.ENGINE_VERSION,
            "controller": dict(spec.controller),
            "physics": dict(spec.physics),
            "packages": {k: v for k, v in env.items() if k != "platform"},
        },
    }


def _estimate_error(args: argparse.Namespace) -> str | None:
    est = getattr(args, "estimate", None)
    if est is not None and not 0 < est < 1e9:
        return f"--estimate must be a positive number of seconds per rollout, got {est!r}."
    return None


def _one_bandwidth(s) -> str | None:
    if len(s.swing_bandwidths) > 1:
        return (
            "a Table II compares variants at one swing-foot bandwidth; give one factor in "
            "swing_bandwidths (`mjx-landing calibrate` runs several)."
        )
    return None


def cmd_table2(args: argparse.Namespace) -> int:
    from mjx_landing.campaign import settings, spec
    from mjx_landing.config.gains import gain_set_arg
    from mjx_landing.errors import MjxLandingError

    if err := _estimate_error(args):
        return common.fail(err)
    if args.terrains is not None and args.terrains <= 0:
        return common.fail(f"--terrains must be a positive integer, got {args.terrains}.")
    if args.seed is not None and args.seed < 0:
        return common.fail(f"--seed must be an integer >= 0, got {args.seed}.")
    cluster, err = common.cluster(args)
    if err:
        return common.fail(err)
    try:
        # A --config file is taken as written: an option overrides it only when given.
        overrides: dict = {}
        flags = {}  # field -> the option that set it
        if args.seed is not None:
            overrides["seed"], flags["seed"] = args.seed, "--seed"
        elif args.config is None:
            overrides["seed"], flags["seed"] = 0, "default"
        if args.terrains is not None:
            overrides["terrains"], flags["terrains"] = args.terrains, "--terrains"
        if args.gains is not None:
            # a preset stays a name; a file's set is inline, named after the file's stem
            overrides["gains"] = [gain_set_arg(args.gains).to_spec()]
            flags["gains"] = "--gains"
        if args.chunk_size is not None:
            overrides["chunk_size"], flags["chunk_size"] = args.chunk_size, "--chunk-size"
        if args.controller is not None:
            overrides["controller"] = settings.parse_fields(args.controller)
            flags["controller"] = "--controller"
        if args.physics is not None:
            overrides["physics"] = settings.parse_fields(args.physics)
            flags["physics"] = "--physics"
        config = args.config or "table2"
        common.setup_overrides(args, config, overrides, flags)

        def build(n):
            return spec.load_sweep(config, overrides={**overrides, "terrains": n})

        if args.terrains is None and args.config is None:
            # The same command scales up where there is an accelerator. On a 2-core CPU
            # one terrain per experiment (8 rollouts) takes about 4.5 minutes, most of it
            # compiling; 16 take about an hour.
            s, flags["terrains"] = spec_for_device(build, None, args, cluster, 1, 1000)
        else:
            s = spec.load_sweep(config, overrides=overrides)
            check_presets(s)
    except MjxLandingError as e:
        return common.fail(str(e))
    print(plan_line(s, spec.field_origins(config, flags)))
    if err := _one_bandwidth(s):
        return common.fail(err)
    if args.margin is not None and not Path(args.margin, "margin.csv").is_file():
        return common.fail(
            f"--margin {args.margin}: there is no margin.csv there; give the folder of a "
            "finished `mjx-landing margin` run."
        )
    title = "Table II: landing success on uneven terrain"
    writer = functools.partial(write_table2_report, margin=args.margin)
    return _run(s, Path(args.out), args, title, cluster, writer)


def cmd_sweep(args: argparse.Namespace) -> int:
    from mjx_landing.campaign import spec
    from mjx_landing.errors import MjxLandingError

    cluster, err = common.cluster(args)
    if err or (err := _estimate_error(args)):
        return common.fail(err)
    try:
        overrides, flags = {}, {}
        common.setup_overrides(args, args.file, overrides, flags)
        s = spec.load_sweep(args.file, overrides=overrides or None)
        check_presets(s)
    except MjxLandingError as e:
        return common.fail(str(e))
    print(plan_line(s, spec.field_origins(args.file, flags)))
    if err := _one_bandwidth(s):
        return common.fail(err)
    return _run(s, Path(args.out), args, f"Sweep {s.name}", cluster)


def cmd_report(args: argparse.Namespace) -> int:
    from mjx_landing.analysis import report
    from mjx_landing.campaign import store

    out = Path(args.dir)
    try:
        a = store.audit(out)
        if a.foreign:
            return common.fail(
                f"{out / 'shards'} holds {len(a.foreign)} file(s) that are not shards of this "
                f"sweep ({', '.join(a.foreign[:3])}{' ...' if len(a.foreign) > 3 else ''}): "
                "another sweep's, damaged, or stray; move them out and run report again."
            )
        if a.missing and not args.partial:
            return common.fail(
                f"{out} is not complete: {len(a.missing)} of {a.n_chunks} chunk(s) have no "
                "shard; run the sweep command again to finish it, or report it as it is "
                "with --partial."
            )
        if a.missing:
            if a.table is None:
                return common.fail(f"{out} has no finished chunk yet; nothing to report.")
            title = (
                f"PARTIAL ({a.n_chunks - len(a.missing)} of {a.n_chunks} chunks): "
                f"{a.stored.get('name', 'sweep')}"
            )
            paths = report.write_table2(a.table.to_pandas(), out, title=title)
        elif (written := _rebuild_other(out, a.table.to_pandas())) is not None:
            print(f"wrote {', '.join(map(str, written))}")
            return 0
        else:
            paths = report.rebuild_report(out, results=a.table.to_pandas())
            for p in _sensitivity(a.table.to_pandas(), out, None):
                print(f"wrote {p}")
    except (FileNotFoundError, ValueError) as e:
        return common.fail(str(e))
    print(f"wrote {paths.md}, {paths.csv}, {paths.png}, {paths.html}")
    return 0


def _rebuild_other(out: Path, df) -> list | None:
    """The report of a margin, impacts, tracking or calibration run, from the record its
    run kept in run.json (None for a Table II)."""
    import json

    try:
        rec = json.loads((out / "run.json").read_text(encoding="utf-8")).get("report") or {}
    except (OSError, ValueError):
        return None
    if rec.get("kind") == "margin":
        from mjx_landing.analysis import sensitivity

        return sensitivity.write_margin_run(out, df, rec["severities"], rec.get("meta"))
    if rec.get("kind") == "impacts":
        from mjx_landing.analysis import impacts

        return impacts.write_impacts(out, df, rec.get("meta"))
    if rec.get("kind") == "tracking":
        from mjx_landing.analysis import tracking

        return tracking.write_tracking(out, df, rec.get("meta"))
    if rec.get("kind") == "calibration":
        from mjx_landing.analysis import calibration

        rates = calibration.rates_from_results(df)
        threshold = rec.get("threshold", calibration.DEFAULT_THRESHOLD)
        choice = calibration.choose_factor(rates, threshold=threshold)
        return calibration.write_calibration(out, choice, rec.get("meta"))
    return None

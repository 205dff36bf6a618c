"""What the commands share: the error sentence, the device, the worker options of a
sweep and JAX's persistent compilation cache.

Nothing here imports JAX at module level: argument errors are reported before anything
heavy is imported or compiled.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = [
    "GAINS_HELP",
    "add_cluster_flags",
    "cluster",
    "compile_cache_dir",
    "device_kind",
    "enable_compile_cache",
    "fail",
    "private_dir_error",
    "start_cluster",
]

#: The ``--gains`` value every command takes (`config.gains.gain_set_arg`).
GAINS_HELP = "HAC gain set: small, proposed, large or FILE.toml"


def fail(message: str) -> int:
    """Print ``mjx-landing: error: MESSAGE`` to stderr; returns the exit code 2."""
    print(f"mjx-landing: error: {message}", file=sys.stderr)
    return 2


def add_setup_flags(p) -> None:
    """``--setup`` and ``--layout``, shared by the commands that run sweeps."""
    p.add_argument(
        "--setup", default=None,
        help="named setup of what the paper leaves open (sweeps/setups/: default = a "
        "compliant swing foot, paper = the calibrated swing-foot bandwidth) or a setup "
        "FILE.toml (default: the sweep file's, else default)",
    )  # fmt: skip
    p.add_argument(
        "--layout", choices=("footstep", "grid"), default=None,
        help="tile layout: footstep = one tile under each planned landing, grid = a field "
        "of small tiles across the path (each experiment's terrain NAME becomes "
        "NAME_grid); default: the sweep file's terrains",
    )  # fmt: skip
    p.add_argument(
        "--physics", default=None, metavar="K=V,...",
        help="MJX constraint-solver caps (model.HumanoidParams solver_iterations, "
        "ls_iterations), default 4 and 4, e.g. solver_iterations=8,ls_iterations=8, and the "
        "implementation, impl=jax (default) or impl=warp (MuJoCo Warp, the warp extra); "
        "recorded",
    )  # fmt: skip


def physics_into(args, d: dict) -> None:
    """``--physics K=V,...`` into a sweep's ``physics`` table (merged into the file's)."""
    if getattr(args, "physics", None) is not None and "physics" not in d:
        from mjx_landing.campaign import settings

        d["physics"] = settings.parse_fields(args.physics)


def setup_overrides(args, config, overrides: dict, flags: dict) -> None:
    """Fold --setup and --layout into a sweep's ``overrides`` (and ``flags``, the plan's
    origins); `InvalidConfig` for a layout a terrain has no preset of."""
    from mjx_landing.campaign import spec as spec_lib
    from mjx_landing.config import paths
    from mjx_landing.errors import InvalidConfig

    if getattr(args, "setup", None) is not None:
        overrides["setup"], flags["setup"] = args.setup, "--setup"
    if getattr(args, "physics", None) is not None and "physics" not in overrides:
        physics_into(args, overrides)
        flags["physics"] = "--physics"
    layout = getattr(args, "layout", None)
    if layout is None:
        return
    raw = overrides.get("experiments")
    if raw is None:
        raw = [e.to_dict() for e in spec_lib.load_sweep(config).experiments]
    exps = []
    for e in raw:
        base = str(e.get("terrain", e["name"]))
        if paths.is_path_ref(base):
            raise InvalidConfig(
                f"--layout needs shipped terrain names, but experiment {e['name']!r} reads "
                f"{base}; set layout in that preset file instead."
            )
        stem = base.removesuffix("_grid")
        name = stem if layout == "footstep" else f"{stem}_grid"
        if not paths.preset_file(name).is_file():
            raise InvalidConfig(
                f"--layout {layout}: there is no terrain preset {name!r} for experiment "
                f"{e['name']!r}; add terrains/{name}.toml or leave --layout out."
            )
        exps.append({**e, "terrain": name})
    overrides["experiments"], flags["experiments"] = exps, "--layout"


def os_error_sentence(e: OSError) -> str:
    """One sentence for a file-system error met while a command ran: what failed, and
    what to do (a sweep keeps its finished chunks, so after a full disk it resumes)."""
    import errno

    where = f" {e.filename}" if e.filename else ""
    what = e.strerror or type(e).__name__
    if e.errno == errno.ENOSPC or e.errno == errno.EDQUOT:
        hint = (
            "free some space (or give --out on another disk), then run the same command "
            "again: a sweep resumes from its saved chunks"
        )
    elif e.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
        hint = "make the folder writable or give another --out"
    else:
        hint = "check the path and the disk, then run the command again"
    return f"could not read or write{where} ({what}); {hint}."


def device_kind() -> str:
    """``platform:device kind`` of JAX's first device (imports JAX)."""
    import jax

    d = jax.devices()[0]
    return f"{d.platform}:{d.device_kind}"


def add_cluster_flags(p: argparse.ArgumentParser) -> None:
    """The worker options of `table2` and `sweep` (`campaign.workers.Cluster`)."""
    g = p.add_argument_group(
        "several workers", "split the sweep's chunks over processes/hosts (docs/cluster.md)"
    )
    g.add_argument(
        "--num-processes", type=int, default=1, metavar="N",
        help="workers in all (default: %(default)s)",
    )  # fmt: skip
    g.add_argument(
        "--process-id", type=int, default=0, metavar="I",
        help="this worker: 0..N-1 (default: %(default)s)",
    )  # fmt: skip
    g.add_argument(
        "--coordinator",
        default=None,
        metavar="HOST:PORT",
        help="process 0's address for jax.distributed (same on every worker); without "
        "it (the default) the workers run independently",
    )


def cluster(args: argparse.Namespace):
    """(Cluster, None) from the worker flags, or (None, error sentence); no JAX import."""
    from mjx_landing.campaign import workers

    c = workers.Cluster(args.num_processes, args.process_id, args.coordinator)
    err = workers.cluster_error(c)
    return (None, err) if err else (c, None)


def start_cluster(c, args: argparse.Namespace) -> None:
    """jax.distributed for workers with a coordinator: before JAX touches a device."""
    if c.distributed and not args.dry_run:
        from mjx_landing.campaign import workers

        workers.init_distributed(c)


def compile_cache_dir() -> str | None:
    """Where compiled programs are kept between runs: ``$MJX_LANDING_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/mjx-landing/xla`` (``~/.cache/...``); an empty variable turns it off."""
    env = os.environ.get("MJX_LANDING_CACHE_DIR")
    if env is not None:
        return env or None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "mjx-landing" / "xla")


def private_dir_error(path: Path) -> str | None:
    """Why ``path`` may not hold compiled programs, or None after making sure it exists
    and only its owner can write it. The cache holds executables that later runs load and
    run: a folder others can write to would let them plant code in those runs."""
    try:
        path.mkdir(parents=True, exist_ok=True, mode=0o700)
        st = path.stat()
    except OSError as e:
        return f"{path} cannot be created ({e.strerror})."
    if st.st_uid != os.getuid():
        return f"{path} belongs to another user; set MJX_LANDING_CACHE_DIR to a folder of yours."
    if st.st_mode & 0o022:
        return (
            f"{path} is writable by other users (mode {st.st_mode & 0o777:o}); "
            f"run `chmod go-w {path}` or set MJX_LANDING_CACHE_DIR to a private folder."
        )
    return None


def enable_compile_cache() -> None:
    """JAX's persistent compilation cache, keyed by the program: a rerun, a resumed sweep,
    or a second experiment whose terrain has the same structure (exp1 after exp2, a
    severity ladder) loads the executable instead of compiling it again (1-2 min each on
    a GPU). Only programs that took a second or more to compile are stored."""
    path = compile_cache_dir()
    if not path:
        return
    why = private_dir_error(Path(path))
    if why:
        print(f"mjx-landing: note: compile cache off: {why}", file=sys.stderr)
        return
    if "jax" in sys.modules:  # already imported (a caller's process): set it live
        import jax

        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    else:  # read by JAX when it is imported; commands that never need it stay fast
        os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", path)
        os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")

"""One rollout of a finished sweep, simulated again from what its folder stores.

The folder's ``sweep.json`` holds the validated sweep (terrains, variants, gains,
controller and physics settings), and the results table holds each rollout's job and
verdict. `replay` rebuilds that one job, runs it through the same batch runner with
logging on, checks that the verdict and the metrics are those stored (see
`MAX_WHOLE_CHUNK` for how exactly), and writes what a person wants to look at: the
trajectory (npz), a plot of foot, CoM and ZMP against their references, and a video.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from mjx_landing import campaign
from mjx_landing.analysis import plots
from mjx_landing.analysis.report import load_results
from mjx_landing.config import files
from mjx_landing.errors import InvalidConfig

__all__ = [
    "ALONE_RTOL",
    "EXACT_RTOL",
    "MAX_WHOLE_CHUNK",
    "Replay",
    "find_rows",
    "load_sweep_folder",
    "log_every_for",
    "make_runner",
    "replay",
    "replay_batch",
    "trajectory_arrays",
]

#: Largest chunk replayed whole. Replaying the job's whole chunk, in a batch of the
#: sweep's size, reruns exactly the sweep's computation, and the metrics must then be
#: equal to float32 round-off (`EXACT_RTOL`). A larger chunk (a GPU sweep) is replayed
#: alone, in a batch of one: XLA then orders float32 sums differently, and the closed
#: loop carries those last-bit differences forward; the metrics are compared with
#: `ALONE_RTOL` (0.13 % was measured on a falling robot of a CPU Table II).
MAX_WHOLE_CHUNK = 256
EXACT_RTOL = 1e-6
ALONE_RTOL = 1e-2
#: Metrics compared with the stored row (besides the verdict and failure mode).
COMPARED = (
    "steps_completed",
    "impact_peak_force_n",
    "foot_placement_error_max_m",
    "com_error_rms_m",
    "zmp_error_rms_m",
)
#: Log fields written to ``trajectory.npz`` (arrays of the rollout's `Log`).
LOG_FIELDS = ("time", "qpos", "qvel", "com", "com_ref", "zmp", "zmp_ref", "sole_pos",
              "sole_vel", "foot_ref", "force", "contact", "tau")  # fmt: skip


@dataclass
class Replay:
    """A replayed rollout: its stored and replayed rows and where its files went."""

    stored: pd.Series
    replayed: pd.Series
    agrees: bool
    differences: list[str] = field(default_factory=list)
    files: dict[str, Path] = field(default_factory=dict)
    trajectory: dict[str, np.ndarray] = field(default_factory=dict)
    scene: object = None
    """The `mujoco.MjModel` of the rollout's scene (robot and its posed tiles)."""


def load_sweep_folder(folder: str | Path) -> tuple[campaign.SweepSpec, pd.DataFrame]:
    """The sweep of a finished folder and its results table."""
    folder = Path(folder)
    rec = campaign.read_sweep_json(folder)
    if rec is None:
        raise InvalidConfig(f"{folder} holds no sweep.json; give the folder of a finished sweep.")
    spec = campaign.SweepSpec.from_dict(rec["spec"], source=str(folder / "sweep.json"))
    try:
        results = load_results(folder)
    except FileNotFoundError:
        raise InvalidConfig(f"{folder} holds no results yet; run or resume the sweep.") from None
    return spec, results


def find_rows(
    results: pd.DataFrame,
    experiment: str,
    variant: str,
    *,
    trial: int | None = None,
    gains: str | None = None,
    heel_angle_deg: float | None = None,
    failures_only: bool = False,
) -> pd.DataFrame:
    """The rows of one cell (experiment, variant, and gains / heel angle where the sweep
    has several), optionally one trial or only the failures, sorted by trial."""
    for col, want, name in (("experiment", experiment, "--experiment"),
                            ("variant", variant, "--variant")):  # fmt: skip
        have = sorted(results[col].astype(str).unique())
        if want not in have:
            raise InvalidConfig(f"{name} {want!r} is not in the results; use one of {have}.")
    d = results[(results["experiment"] == experiment) & (results["variant"] == variant)]
    if gains is not None:
        d = d[d["gains"] == gains]
    if heel_angle_deg is not None:
        d = d[np.isclose(d["heel_angle_deg"], heel_angle_deg)]
    for col, flag in (("gains", "--gains"), ("heel_angle_deg", "--heel-angle")):
        vals = sorted(d[col].unique())
        if len(vals) > 1:
            raise InvalidConfig(
                f"the cell has several {col} values {vals}; choose one with {flag}."
            )
    if failures_only:
        d = d[~d["success"].astype(bool)]
    if trial is not None:
        d = d[d["trial"] == trial]
        if d.empty:
            raise InvalidConfig(
                f"no rollout of {experiment} {variant} has trial {trial}; trials are "
                f"{sorted(results['trial'].unique().tolist())[:10]} ..."
            )
    return d.sort_values("trial")


def _close(a, b, rtol: float) -> bool:
    a, b = float(a), float(b)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return math.isclose(a, b, rel_tol=rtol, abs_tol=1e-9)


def _compare(stored: pd.Series, new: pd.Series, rtol: float) -> list[str]:
    diffs = []
    if bool(stored["success"]) != bool(new["success"]):
        diffs.append(f"success {bool(stored['success'])} -> {bool(new['success'])}")
    fm_a, fm_b = stored.get("failure_mode"), new.get("failure_mode")
    norm = [None if (x is None or (isinstance(x, float) and math.isnan(x))) else x
            for x in (fm_a, fm_b)]  # fmt: skip
    if norm[0] != norm[1]:
        diffs.append(f"failure_mode {norm[0]} -> {norm[1]}")
    for col in COMPARED:
        if col in stored.index and col in new.index and not _close(stored[col], new[col], rtol):
            diffs.append(f"{col} {float(stored[col]):.6g} -> {float(new[col]):.6g}")
    return diffs


def trajectory_arrays(log, i: int = 0) -> dict[str, np.ndarray]:
    """Rollout ``i``'s log arrays (`LOG_FIELDS`) from a batched `Log`."""
    return {k: np.asarray(getattr(log, k))[i] for k in LOG_FIELDS if hasattr(log, k)}


def _scene(runner, job: pd.DataFrame):
    """The MuJoCo model of the job's scene: the program's model with the tiles posed as
    the job's terrain draws them."""
    from mjx_landing.plant import terrain as terrain_lib
    from mjx_landing.sim.runner import load_terrain

    c = runner.last_program
    m = c.setup.m_c
    ids = np.asarray(c.tile_ids, int)
    if ids.size:
        ref, overrides = runner.job_terrains(job)[0]
        preset = load_terrain(ref, overrides)
        row = job.iloc[0]
        sample = terrain_lib.sample_terrain(preset, c.layout, int(row["seed"]), int(row["trial"]))
        half = np.asarray(m.geom_size)[ids, 2]
        pos, quat = terrain_lib.tile_poses(c.layout.center, half, sample)
        m.geom_pos[ids] = pos
        m.geom_quat[ids] = quat
    return m


def log_every_for(fps: float) -> int:
    """Control ticks (1 kHz) per logged sample for ``fps`` video frames per second."""
    return max(1, round(1000.0 / fps))


def make_runner(spec: campaign.SweepSpec, batch: int, fps: float, verbose: bool = False):
    """A batch runner for replays of ``spec``: one device, logging at ``fps``. One runner
    serves every replay of a sweep (its compiled program is reused)."""
    from mjx_landing.sim.runner import ChunkRunner

    return ChunkRunner(
        batch, log_every=log_every_for(fps), verbose=verbose, devices=1,
        wcfg=spec.wbc_config(), params=spec.physics_params(), experiments=spec.experiments,
    )  # fmt: skip


def replay_batch(spec: campaign.SweepSpec, folder: str | Path, job_id: int) -> tuple:
    """(jobs to run, whether that is the job's whole chunk, the runner batch it needs)."""
    rec = campaign.read_sweep_json(Path(folder)) or {}
    jobs = campaign.expand(spec, rec.get("chunk_size"))
    job = jobs[jobs["job"] == int(job_id)]
    if job.empty:
        raise InvalidConfig(f"job {int(job_id)} is not a job of the sweep in {folder}.")
    chunk = jobs[jobs["chunk"] == int(job["chunk"].iloc[0])]
    whole = len(chunk) <= MAX_WHOLE_CHUNK
    batch = max(b - a for a, b in campaign.chunk_bounds(jobs)) if whole else 1
    return (chunk if whole else job), whole, batch


def replay(
    folder: str | Path,
    row: pd.Series,
    out_dir: str | Path,
    *,
    spec: campaign.SweepSpec | None = None,
    fps: float = 25.0,
    video: str | Path | None = None,
    verbose: bool = False,
    runner=None,
) -> Replay:
    """Simulate the rollout of results row ``row`` of sweep ``folder`` again.

    Writes ``trajectory.npz``, ``replay.png`` (foot, CoM, ZMP against references) and
    ``replay.json`` (stored and replayed rows, agreement) into ``out_dir``, and the video
    ``video`` (an .mp4 path) if given, ``fps`` frames per simulated second. ``runner``:
    one of `make_runner` to reuse (default: a new one).
    """
    if spec is None:
        spec, _ = load_sweep_folder(folder)
    run_jobs, whole, batch = replay_batch(spec, folder, int(row["job"]))
    if runner is None:
        runner = make_runner(spec, batch, fps, verbose)
    elif runner.batch_size < len(run_jobs) or runner.log_every != log_every_for(fps):
        raise ValueError(
            f"the runner has batch {runner.batch_size} and logs every {runner.log_every} "
            f"ticks; this replay needs {len(run_jobs)} and {log_every_for(fps)}"
        )
    log_every = runner.log_every
    at = int(np.flatnonzero(run_jobs["job"].to_numpy() == int(row["job"]))[0])
    new = runner(run_jobs).iloc[at]
    stored = row
    rtol = EXACT_RTOL if whole else ALONE_RTOL
    diffs = _compare(stored, new, rtol)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    traj = trajectory_arrays(runner.last_logs, at)
    res = Replay(stored=stored, replayed=new, agrees=not diffs, differences=diffs,
                 trajectory=traj)  # fmt: skip
    label = f"{row['experiment']} {row['variant']} trial {int(row['trial'])}"
    np.savez_compressed(out / "trajectory.npz", **traj)
    res.files["trajectory"] = out / "trajectory.npz"
    verdict = "succeeded" if bool(new["success"]) else f"failed ({new['failure_mode']})"
    plots.walk_figure(traj, out / "replay.png", title=f"{label}: {verdict}")
    res.files["plot"] = out / "replay.png"
    res.scene = _scene(runner, run_jobs.iloc[[at]])
    if video is not None:
        from mjx_landing.replay import video as video_lib

        ft = float(new["failure_time_s"]) if not bool(new["success"]) else None
        frames = video_lib.render_frames(
            res.scene, traj["qpos"], traj["time"], forces=traj.get("force"),
            force_points=traj.get("sole_pos"), failure_time_s=ft, caption=label,
        )  # fmt: skip
        path, n = video_lib.write_video(video, frames, fps=1000.0 / log_every)
        res.files["video"] = path
    record = {
        "folder": str(folder),
        "job": int(row["job"]),
        "agrees": res.agrees,
        "differences": diffs,
        "replayed_with": f"its whole chunk ({len(run_jobs)} rollouts)" if whole else "alone",
        "metric_rtol": rtol,
        "stored": dict(stored.items()),
        "replayed": dict(new.items()),
        "files": {k: str(v) for k, v in res.files.items()},
    }
    res.files["record"] = files.write_json(out / "replay.json", record, strict=True)
    return res

"""Tests of mjx_landing.campaign: spec validation, job expansion, chunked run and resume.

No simulation: ``run_chunk`` is a fake that computes deterministic metrics from each job.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mjx_landing import campaign
from mjx_landing.analysis import stats
from mjx_landing.campaign import settings
from mjx_landing.campaign import spec as spec_lib
from mjx_landing.config import paths
from mjx_landing.config.gains import GAIN_COLUMNS, GainSet
from mjx_landing.config.variants import TABLE2_VARIANTS
from mjx_landing.errors import InvalidConfig

VARIANT_INDEX = {"FF": 0, "HS": 1, "FF+HAC": 2, "HS+HAC": 3}


def base_dict(**kw) -> dict:
    d = {
        "name": "t",
        "seed": 3,
        "terrains": 5,
        "experiments": [{"name": "exp1", "terrain": "exp1"}, {"name": "exp2"}],
        "variants": ["FF", "HS", "FF+HAC", "HS+HAC"],
        "gains": [
            "proposed",
            {"name": "soft", "m": [6, 0.1, 0.1], "b": [50, 1, 1], "k": [900, 2, 2]},
        ],
        "heel_angles_deg": [2.5, 5.0],
        "chunk_size": 8,
    }
    d.update(kw)
    return d


def fake_metrics(jobs: pd.DataFrame) -> pd.DataFrame:
    """Deterministic fake results of a chunk, a function of (trial, variant, angle, gains)."""
    v = jobs["variant"].map(VARIANT_INDEX).to_numpy()
    t = jobs["trial"].to_numpy()
    a = jobs["heel_angle_deg"].to_numpy()
    g = (jobs["gains"] == "soft").to_numpy().astype(int)
    success = (t * 7 + v * 3 + np.round(a).astype(int) + g) % 4 != 0
    return pd.DataFrame(
        {
            "job": jobs["job"].to_numpy(),
            "success": success,
            "failure_mode": np.where(success, None, "fell").astype(object),
            "failure_time_s": np.where(success, np.nan, 1.0 + 0.25 * t),
            "failed_landing": np.where(success, 0, 1 + t % 3),
            "impact_peak_force_n": 400.0 + 10.0 * v + t,
            "impact_impulse_ns": 2.0 + 0.1 * t,
            "impact_velocity_jump_mps": 0.01 * (v + 1),
            "first_contact_time_error_s": 0.001 * (t - 2),
            "zmp_excursion_after_landing_m": 0.001 * v,
            "window_peak_force_n": 600.0 + t,
            "foot_placement_error_max_m": 0.001 * (t + 1),
            "foot_z_error_m": 0.002 * (v + 1),
            "foot_z_vel_error_mps": 0.01 * a,
            "com_error_rms_m": 0.003 + 0.0001 * t,
            "zmp_error_rms_m": 0.004 + 0.0001 * v,
            "slip_max_m": 0.0005 * g,
            "severity": 0.001 * t,
        }
    )


class Counter:
    """A fake run_chunk that records the job ids of every call; may fail on call k."""

    def __init__(self, fail_on: int | None = None, exc: type[BaseException] = RuntimeError):
        self.calls: list[list[int]] = []
        self.fail_on = fail_on
        self.exc = exc

    def __call__(self, jobs: pd.DataFrame) -> pd.DataFrame:
        if self.fail_on is not None and len(self.calls) == self.fail_on:
            raise self.exc("simulated crash")
        self.calls.append(jobs["job"].tolist())
        return fake_metrics(jobs)


@pytest.fixture(scope="module")
def spec() -> campaign.SweepSpec:
    return campaign.SweepSpec.from_dict(base_dict(), source="test")


@pytest.fixture(scope="module")
def reference(spec, tmp_path_factory) -> pd.DataFrame:
    """An uninterrupted run of ``spec``."""
    out = tmp_path_factory.mktemp("ref")
    return campaign.run_sweep(spec, out, Counter(), progress=False)


# --------------------------------------------------------------------------- module


def test_module_does_not_import_jax_or_mujoco():
    code = (
        "import sys\n"
        "import mjx_landing.campaign\n"
        "from mjx_landing.campaign import engine, jobs, provenance, spec, store\n"
        "bad = sorted(m for m in ('jax', 'jaxlib', 'mujoco') if m in sys.modules)\n"
        "assert not bad, bad\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr


# --------------------------------------------------------------------------- expand


def test_expand_counts_and_columns(spec):
    jobs = campaign.expand(spec)
    assert list(jobs.columns) == list(campaign.JOB_COLUMNS)
    n_exp, n, n_ang, n_g = 2, 5, 2, 2
    per_trial = 1 + n_ang + n_g + n_g * n_ang  # FF + HS + FF+HAC + HS+HAC
    assert len(jobs) == n_exp * n * per_trial == spec.n_rollouts
    assert jobs["job"].tolist() == list(range(len(jobs)))
    counts = jobs.groupby("variant").size().to_dict()
    assert counts == {
        "FF": n_exp * n,
        "HS": n_exp * n * n_ang,
        "FF+HAC": n_exp * n * n_g,
        "HS+HAC": n_exp * n * n_g * n_ang,
    }
    ff = jobs[jobs.variant == "FF"]
    assert not ff.duplicated(["experiment", "trial"]).any()
    assert (ff.heel_angle_deg == 0.0).all() and (ff.gains == "none").all()
    # the nine gains as float columns, NaN without HAC
    assert all(jobs[c].dtype == np.float64 for c in GAIN_COLUMNS)
    assert ff[list(GAIN_COLUMNS)].isna().all().all()
    hac = jobs[jobs.hac]
    assert set(hac.gains) == {"proposed", "soft"}
    assert hac[list(GAIN_COLUMNS)].notna().all().all()
    soft = hac[hac.gains == "soft"].iloc[0]
    assert [soft.gains_b1, soft.gains_b2, soft.gains_b3] == [50.0, 1.0, 1.0]
    proposed = GainSet.from_row("proposed", hac[hac.gains == "proposed"].iloc[0])
    assert proposed.k == (1340.0, 11.0, 5.4) and proposed == GainSet.preset("proposed")
    assert set(jobs[jobs["style"] == "HS"].heel_angle_deg) == {2.5, 5.0}
    assert (jobs["style"] == jobs.variant.str[:2]).all()
    assert (
        jobs.terrain_id == [f"3:{e}:{t}" for e, t in zip(jobs.experiment, jobs.trial, strict=True)]
    ).all()
    assert (jobs[jobs.experiment == "exp2"].terrain == "exp2").all()
    # terrain overrides stay in the spec's experiments (none here), not in the rows
    assert "overrides" not in jobs.columns and all(e.overrides == () for e in spec.experiments)
    assert (jobs.steps == 10).all()


def test_expand_order_chunks_and_pairing(spec):
    jobs = campaign.expand(spec)
    # each trial: every variant row shares the terrain_id, exactly per_trial rows
    per_tid = jobs.groupby("terrain_id").size()
    assert (per_tid == len(spec.configs())).all()
    assert jobs.groupby("terrain_id")["variant"].nunique().eq(4).all()
    # chunks: consecutive, at most chunk_size rows, never spanning experiments
    assert jobs["chunk"].is_monotonic_increasing
    sizes = jobs.groupby("chunk").size()
    assert (sizes <= spec.chunk_size).all()
    assert jobs.groupby("chunk")["experiment"].nunique().eq(1).all()
    # order: experiment, trial block (max(1, 8 // 9) = 1 trial), variant, gains, angle, trial
    e1 = jobs[jobs.experiment == "exp1"]
    assert (e1.trial.to_numpy()[:9] == 0).all()
    assert e1.variant.tolist()[:9] == ["FF", "HS", "HS"] + ["FF+HAC"] * 2 + ["HS+HAC"] * 4
    assert e1.gains.tolist()[3:9] == ["proposed", "soft"] + ["proposed"] * 2 + ["soft"] * 2
    # deterministic, and variant order in the file does not matter
    pd.testing.assert_frame_equal(jobs, campaign.expand(spec))
    shuffled = base_dict(variants=["HS+HAC", "FF", "FF+HAC", "HS"])
    pd.testing.assert_frame_equal(jobs, campaign.expand(campaign.SweepSpec.from_dict(shuffled)))
    assert campaign.SweepSpec.from_dict(shuffled).fingerprint == spec.fingerprint


def test_expand_trial_blocks_follow_chunk_size():
    s = campaign.SweepSpec.from_dict(base_dict(variants=["FF", "HS"], heel_angles_deg=[5.0]))
    jobs = campaign.expand(s, chunk_size=4)  # 2 rollouts per trial -> blocks of 2 trials
    e1 = jobs[jobs.experiment == "exp1"]
    assert list(zip(e1.variant, e1.trial, strict=True))[:6] == [
        ("FF", 0),
        ("FF", 1),
        ("HS", 0),
        ("HS", 1),
        ("FF", 2),
        ("FF", 3),
    ]
    assert jobs.groupby("chunk").size().tolist() == [4, 4, 2] * 2


def test_largest_chunk_is_what_a_runner_compiles():
    """One terrain per experiment: the runner needs a batch of the 4 variants, not 64."""
    one = campaign.load_sweep("table2", overrides={"terrains": 1})
    assert one.chunk_size == 64 and campaign.largest_chunk(one) == 4
    many = campaign.load_sweep("table2", overrides={"terrains": 100})
    assert campaign.largest_chunk(many) == 64


# --------------------------------------------------------------------------- run + resume


def test_run_writes_files_and_results(spec, reference, tmp_path):
    counter = Counter()
    meta = {"device": "fake", "seed": 3}
    df = campaign.run_sweep(spec, tmp_path, counter, progress=False, meta=meta)
    n_chunks = campaign.expand(spec)["chunk"].nunique()
    assert len(counter.calls) == n_chunks
    assert len(list((tmp_path / "shards").glob("chunk_*.parquet"))) == n_chunks
    assert df["job"].tolist() == list(range(spec.n_rollouts))
    stats.validate_results(df)
    pd.testing.assert_frame_equal(df, pd.read_parquet(tmp_path / "results.parquet"))
    pd.testing.assert_frame_equal(df, reference)
    rec = json.loads((tmp_path / "sweep.json").read_text())
    assert rec["fingerprint"] == spec.fingerprint and rec["n_chunks"] == n_chunks
    assert campaign.SweepSpec.from_dict(rec["spec"]) == spec
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["device"] == "fake" and run["n_rollouts"] == spec.n_rollouts
    assert run["computed_chunks"] == n_chunks and run["resumed_chunks"] == 0
    assert "numpy" in run["environment"] and "git_commit" in run
    # a finished folder resumes without computing anything
    again = Counter()
    pd.testing.assert_frame_equal(campaign.run_sweep(spec, tmp_path, again, progress=False), df)
    assert again.calls == []
    assert not list((tmp_path / "shards").glob(".*tmp"))


def test_crash_then_resume_matches_uninterrupted_run(spec, reference, tmp_path):
    k = 3
    crash = Counter(fail_on=k)
    with pytest.raises(RuntimeError, match="simulated crash"):
        campaign.run_sweep(spec, tmp_path, crash, progress=False)
    shards = sorted((tmp_path / "shards").glob("chunk_*.parquet"))
    assert len(shards) == k and not (tmp_path / "results.parquet").exists()
    mtimes = {p.name: p.stat().st_mtime_ns for p in shards}

    resume = Counter()
    df = campaign.run_sweep(spec, tmp_path, resume, progress=False)
    n_chunks = campaign.expand(spec)["chunk"].nunique()
    assert len(resume.calls) == n_chunks - k
    done_before = {j for c in crash.calls for j in c}
    assert not done_before & {j for c in resume.calls for j in c}
    assert {p.name: p.stat().st_mtime_ns for p in shards} == mtimes  # not rewritten
    assert not df["job"].duplicated().any()
    pd.testing.assert_frame_equal(df, reference)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["resumed_chunks"] == k and run["computed_chunks"] == n_chunks - k


def test_keyboard_interrupt_keeps_shards_and_says_how_to_resume(spec, reference, tmp_path, capsys):
    with pytest.raises(KeyboardInterrupt):
        campaign.run_sweep(
            spec,
            tmp_path,
            Counter(fail_on=2, exc=KeyboardInterrupt),
            progress=False,
            command="mjx-landing sweep t.toml --out X",
        )
    err = capsys.readouterr().err
    assert "interrupted" in err and "resume" in err and "mjx-landing sweep t.toml --out X" in err
    assert len(list((tmp_path / "shards").glob("chunk_*.parquet"))) == 2
    resume = Counter()
    pd.testing.assert_frame_equal(
        campaign.run_sweep(spec, tmp_path, resume, progress=False), reference
    )
    assert len(resume.calls) == campaign.expand(spec)["chunk"].nunique() - 2


def test_corrupt_shard_is_recomputed(spec, reference, tmp_path):
    campaign.run_sweep(spec, tmp_path, Counter(), progress=False)
    shard = tmp_path / "shards" / "chunk_00001.parquet"
    data = shard.read_bytes()
    shard.write_bytes(data[: len(data) // 2])  # truncated, as by a crash mid-copy
    (tmp_path / "shards" / "chunk_00004.parquet").unlink()  # and one missing
    with pytest.raises(InvalidConfig, match="incomplete"):
        campaign.finalize(tmp_path)
    redo = Counter()
    df = campaign.run_sweep(spec, tmp_path, redo, progress=False)
    jobs = campaign.expand(spec)
    assert redo.calls == [
        jobs.loc[jobs.chunk == 1, "job"].tolist(),
        jobs.loc[jobs.chunk == 4, "job"].tolist(),
    ]
    pd.testing.assert_frame_equal(df, reference)


def test_different_sweep_in_same_folder_is_refused(spec, tmp_path):
    campaign.run_sweep(spec, tmp_path, Counter(), progress=False)
    other = campaign.SweepSpec.from_dict(base_dict(seed=4), source="test")
    counter = Counter()
    with pytest.raises(InvalidConfig, match="different sweep") as e:
        campaign.run_sweep(other, tmp_path, counter, progress=False)
    assert "another --out or delete it" in str(e.value) and "'t'" in str(e.value)
    assert counter.calls == []
    # same spec with another description or chunk size is the same sweep
    same = campaign.SweepSpec.from_dict(base_dict(description="notes"))
    assert same.fingerprint == spec.fingerprint
    assert campaign.SweepSpec.from_dict(base_dict(chunk_size=5)).fingerprint == spec.fingerprint


def test_resume_keeps_the_stored_chunk_size(spec, reference, tmp_path, capsys):
    with pytest.raises(RuntimeError):
        campaign.run_sweep(spec, tmp_path, Counter(fail_on=2), progress=False)
    resume = Counter()
    df = campaign.run_sweep(spec, tmp_path, resume, chunk_size=5, progress=False)
    assert "chunk size 8" in capsys.readouterr().err
    assert max(len(c) for c in resume.calls) == 8
    pd.testing.assert_frame_equal(df, reference)


def test_mixed_chunks_cut_across_experiments(spec):
    import dataclasses

    mixed = dataclasses.replace(spec, mix_experiments=True)
    a, b = campaign.expand(spec), campaign.expand(mixed)
    # the same jobs in the same order; only the cut into chunks differs
    pd.testing.assert_frame_equal(a.drop(columns="chunk"), b.drop(columns="chunk"))
    sizes = b.groupby("chunk").size().to_numpy()
    assert (sizes[:-1] == 8).all() and 0 < sizes[-1] <= 8
    assert (b["chunk"].to_numpy() == np.arange(len(b)) // 8).all()
    assert (b.groupby("chunk")["experiment"].nunique() > 1).any()
    assert (a.groupby("chunk")["experiment"].nunique() == 1).all()
    assert a["chunk"].nunique() >= b["chunk"].nunique()
    # a layout choice, like the chunk size: not part of what the results are
    assert mixed.fingerprint == spec.fingerprint
    assert "mix_experiments" not in spec.to_dict()
    assert campaign.SweepSpec.from_dict(mixed.to_dict()) == mixed


def test_resume_keeps_the_stored_experiment_mixing(spec, reference, tmp_path, capsys):
    import dataclasses

    mixed = dataclasses.replace(spec, mix_experiments=True)
    first = Counter(fail_on=2)
    with pytest.raises(RuntimeError):
        campaign.run_sweep(mixed, tmp_path, first, progress=False)
    resume = Counter()
    df = campaign.run_sweep(spec, tmp_path, resume, progress=False)
    assert "mix_experiments = true" in capsys.readouterr().err
    n_mixed = campaign.expand(mixed)["chunk"].nunique()
    assert len(first.calls) + len(resume.calls) == n_mixed  # nothing ran twice
    assert (df["chunk"].to_numpy() == campaign.expand(mixed)["chunk"].to_numpy()).all()
    pd.testing.assert_frame_equal(df.drop(columns="chunk"), reference.drop(columns="chunk"))


def test_shards_of_another_fingerprint_are_recomputed(spec, reference, tmp_path):
    other = campaign.SweepSpec.from_dict(base_dict(seed=4))
    campaign.run_sweep(other, tmp_path, Counter(), progress=False)
    (tmp_path / "sweep.json").unlink()  # a user deletes the record but not the shards
    redo = Counter()
    df = campaign.run_sweep(spec, tmp_path, redo, progress=False)
    assert len(redo.calls) == campaign.expand(spec)["chunk"].nunique()
    pd.testing.assert_frame_equal(df, reference)


def test_bad_chunk_results_are_rejected_before_writing(spec, tmp_path):
    def drops_a_row(jobs):
        return fake_metrics(jobs).iloc[1:]

    with pytest.raises(campaign.ChunkResultError, match="one row per job"):
        campaign.run_sweep(spec, tmp_path / "a", drops_a_row, progress=False)

    def misses_metric(jobs):
        return fake_metrics(jobs).drop(columns=["slip_max_m"])

    with pytest.raises(campaign.ChunkResultError, match="slip_max_m"):
        campaign.run_sweep(spec, tmp_path / "b", misses_metric, progress=False)
    for d in ("a", "b"):
        assert not list((tmp_path / d / "shards").glob("*.parquet"))


def test_shards_with_differing_column_types_concatenate(spec, tmp_path):
    def mixed(jobs):
        r = fake_metrics(jobs)
        if jobs["chunk"].iloc[0] == 0:  # a chunk without failures: failure_mode all None
            r["success"] = True
            r["failure_mode"] = None
            r["failure_time_s"] = np.nan
            r["impact_peak_force_n"] = r["impact_peak_force_n"].round().astype(np.int64)
        return r

    df = campaign.run_sweep(spec, tmp_path, mixed, progress=False)
    assert df["failure_mode"][df["chunk"] == 0].isna().all()
    assert set(df["failure_mode"].dropna()) == {"fell"}
    assert df["impact_peak_force_n"].dtype == np.float64
    stats.validate_results(df)


def test_dry_run_writes_nothing_and_reports_counts(spec, tmp_path, capsys):
    out = tmp_path / "dry"
    counter = Counter()
    jobs = campaign.run_sweep(
        spec, out, counter, dry_run=True, progress=False, seconds_per_rollout=2.0
    )
    assert not out.exists() and counter.calls == []
    pd.testing.assert_frame_equal(jobs, campaign.expand(spec))
    text = capsys.readouterr().out
    n_chunks = jobs["chunk"].nunique()
    assert f"{spec.n_rollouts} rollouts in {n_chunks} chunk(s)" in text
    assert "2 experiment(s) (exp1, exp2) x 5 terrain(s) x 9 rollout(s)" in text
    assert "HS+HAC 2 gain set(s) x 2 heel angle(s)" in text
    assert "estimated time: 3 min 00 s" in text  # 90 rollouts x 2 s
    campaign.run_sweep(spec, out, counter, dry_run=True, progress=False)
    assert "estimated time: unknown" in capsys.readouterr().out


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "change, words",
    [
        ({"terrains": 0}, ["'terrains'", "integer within 1..10000000", "got 0"]),
        ({"terrains": 10**9}, ["'terrains'", "integer within 1..10000000", "got 1000000000"]),
        ({"seed": 10**20}, ["'seed'", "within 0..4294967295"]),
        ({"steps": 10**6}, ["'steps'", "within 1..200"]),
        ({"terrains": -3}, ["'terrains'", "got -3"]),
        ({"terrains": 2.5}, ["'terrains'", "integer"]),
        ({"seed": -1}, ["'seed'", "within 0..4294967295"]),
        ({"steps": 0}, ["'steps'"]),
        ({"chunk_size": 0}, ["'chunk_size'"]),
        ({"mix_experiments": "yes"}, ["'mix_experiments'", "true or false"]),
        ({"variants": ["FF", "XX"]}, ["unknown variant 'XX'", "FF, HS, FF+HAC, HS+HAC"]),
        ({"variants": []}, ["'variants'", "empty list"]),
        ({"variants": ["FF", "FF"]}, ["'variants'", "twice"]),
        ({"gains": ["medium"]}, ["unknown gain set 'medium'", "small, proposed, large"]),
        ({"gains": []}, ["'gains'", "empty list"]),
        (
            {"gains": [{"name": "neg", "m": [6, 0.1, 0.1], "b": [-1, 1, 1], "k": [1, 1, 1]}]},
            ["'gains[0]'", "'neg'", "b1", "non-negative"],
        ),
        (
            {"gains": [{"name": "zk", "m": [6, 0.1, 0.1], "b": [1, 1, 1], "k": [0, 1, 1]}]},
            ["k1", "positive"],
        ),
        ({"gains": [{"name": "proposed", "b": [1, 1, 1], "k": [1, 1, 1]}]}, ["reserved"]),
        ({"gains": [{"m": [6, 0.1, 0.1], "b": [1, 1, 1], "k": [1, 1, 1]}]}, ["'gains[0].name'"]),
        ({"heel_angles_deg": [5.0, 20.0]}, ["'heel_angles_deg'", "20.0", "0..18"]),
        ({"heel_angles_deg": [-1]}, ["'heel_angles_deg'", "0..18"]),
        ({"heel_angles_deg": []}, ["'heel_angles_deg'", "empty list"]),
        ({"experiments": []}, ["'experiments'", "empty list"]),
        ({"experiments": [{"name": "x", "terrain": "exp9"}]}, ["'exp9'", "terrain preset"]),
        ({"experiments": [{"name": "x", "terrain": "nowhere/x.toml"}]}, ["nowhere/x.toml"]),
        ({"experiments": [{"name": "exp1"}, {"name": "exp1"}]}, ["repeats", "'exp1'"]),
        ({"experiments": [{"name": "a:b", "terrain": "exp1"}]}, ["experiments[0].name"]),
        ({"experiments": [{"name": "a", "terrain": "exp1", "tilt": 1}]}, ["unknown key", "tilt"]),
        (
            {"experiments": [{"name": "a", "terrain": "exp1", "overrides": {"h": [[1]]}}]},
            ["overrides.h"],
        ),
        ({"controller": 3}, ["'controller'", "table of WBCConfig fields"]),
        ({"controller": {"speed": 2}}, ["'controller'", "unknown key", "speed", "qp_iterations"]),
        ({"controller": {"qp_iterations": -1}}, ["'controller'", "qp_iterations", "within 1..100"]),
        ({"controller": {"qp_split": 1}}, ["'controller'", "qp_split", "True or False"]),
        ({"physics": 4}, ["'physics'", "solver_iterations, ls_iterations"]),
        ({"physics": {"timestep": 0.001}}, ["'physics'", "unknown key", "timestep"]),
        ({"physics": {"ls_iterations": 0}}, ["'physics.ls_iterations'", "within 1..1000"]),
        ({"physics": {"solver_iterations": 2.5}}, ["'physics.solver_iterations'", "1..1000"]),
        ({"physics": {"solver_iterations": 10**9}}, ["'physics.solver_iterations'", "1..1000"]),
        ({"physics": {"solver_iterations": True}}, ["'physics.solver_iterations'"]),
        ({"colour": "red"}, ["unknown field", "'colour'", "allowed fields are name"]),
        ({"name": ""}, ["'name'"]),
    ],
)
def test_validation_errors(change, words):
    with pytest.raises(InvalidConfig) as e:
        campaign.SweepSpec.from_dict(base_dict(**change), source="my.toml")
    msg = str(e.value)
    assert msg.startswith("my.toml: ")
    for w in words:
        assert w in msg, (w, msg)
    assert msg.rstrip().endswith(".")


def test_controller_table_is_recorded_and_only_what_differs_from_the_defaults_counts(
    monkeypatch,
):
    plain = campaign.SweepSpec.from_dict(base_dict())
    same = campaign.SweepSpec.from_dict(base_dict(controller={"qp_iterations": 4}))  # default
    # Engine version 1's defaults, now a [controller] table of their own.
    exact = campaign.SweepSpec.from_dict(
        base_dict(controller={"qp_split": False, "qp_iterations": 5})
    )
    assert "controller" not in plain.to_dict() and same.fingerprint == plain.fingerprint
    assert exact.controller == (("qp_iterations", 5), ("qp_split", False))
    assert exact.fingerprint != plain.fingerprint
    assert campaign.SweepSpec.from_dict(exact.to_dict()) == exact
    cfg = exact.wbc_config()
    assert (cfg.qp_iterations, cfg.qp_split, cfg.com_kp) == (5, False, 60.0)
    # The defaults belong to the engine version, which the fingerprint holds: a folder
    # made under other defaults is not resumed with these.
    fp = plain.fingerprint
    monkeypatch.setattr(spec_lib, "ENGINE_VERSION", spec_lib.ENGINE_VERSION - 1)
    assert campaign.SweepSpec.from_dict(base_dict()).fingerprint != fp


def test_physics_table_is_recorded_and_builds_the_model_with_its_solver_caps():
    """[physics] changes MJX's constraint-solver caps of the chunk program's model, and
    only they: the same model otherwise, the same compiled program for every terrain."""
    from mjx_landing.plant.model import HumanoidParams
    from mjx_landing.sim import runner as experiment

    plain = campaign.SweepSpec.from_dict(base_dict())
    same = campaign.SweepSpec.from_dict(base_dict(physics={"solver_iterations": 4}))  # default
    caps = campaign.SweepSpec.from_dict(
        base_dict(physics={"solver_iterations": 8, "ls_iterations": 3})
    )
    assert "physics" not in plain.to_dict() and same.fingerprint == plain.fingerprint
    assert caps.physics == (("ls_iterations", 3), ("solver_iterations", 8))
    assert caps.fingerprint != plain.fingerprint
    assert campaign.SweepSpec.from_dict(caps.to_dict()) == caps
    params = caps.physics_params()
    assert (params.solver_iterations, params.ls_iterations) == (8, 3)
    assert params.timestep == HumanoidParams().timestep
    assert plain.physics_params() == HumanoidParams()

    runner = experiment.ChunkRunner(2, verbose=False, params=params)
    c = runner.program("exp2", {}, 10, compile=False)
    assert (c.setup.m_c.opt.iterations, c.setup.m_c.opt.ls_iterations) == (8, 3)
    assert (c.mx.opt.iterations, c.mx.opt.ls_iterations) == (8, 3)
    # Both experiments still share one program under the caps (their chunks may mix).
    mixed = campaign.SweepSpec.from_dict({**caps.to_dict(), "experiments": [
        {"name": "a", "terrain": "exp1"}, {"name": "b", "terrain": "exp2"}]})  # fmt: skip
    assert experiment.experiments_share_program(mixed)
    preset = experiment.load_terrain("exp2", {})
    assert experiment.terrain_structure(preset, 10, params=params) != (
        experiment.terrain_structure(preset, 10)
    )


def test_parse_fields():
    got = settings.parse_fields("qp_iterations=4, qp_split=true,w_com=2.5,w_foot=1e2,qp_factor=xla")
    assert got == {
        "qp_iterations": 4,
        "qp_split": True,
        "w_com": 2.5,
        "w_foot": 100.0,
        "qp_factor": "xla",
    }
    for bad, words in (("qp_iterations", "name=value"), ("w_com=2 cm", "number, true, false")):
        with pytest.raises(InvalidConfig, match=words):
            settings.parse_fields(bad)
    # A word where a number belongs is the controller's to refuse, with a sentence.
    with pytest.raises(InvalidConfig, match="w_com must be a number within 0..1e"):
        settings.controller_config(settings.parse_fields("w_com=fast"))


def test_missing_required_field():
    d = base_dict()
    del d["terrains"]
    with pytest.raises(InvalidConfig, match="required field.*'terrains'"):
        campaign.SweepSpec.from_dict(d)


def test_load_sweep_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nterrains = [\n')
    with pytest.raises(InvalidConfig, match=r"bad\.toml is not valid TOML.*fix its syntax"):
        campaign.load_sweep(bad)
    with pytest.raises(InvalidConfig, match="does not exist"):
        campaign.load_sweep(tmp_path / "missing.toml")
    unk = tmp_path / "unk.toml"
    unk.write_text('seed = 0\nterrains = 2\nvariants = ["FF"]\nterain = 3\n')
    with pytest.raises(InvalidConfig, match=r"unk\.toml: unknown field\(s\) 'terain'.*allowed"):
        campaign.load_sweep(unk)
    nopreset = tmp_path / "np.toml"
    nopreset.write_text(
        'seed = 0\nterrains = 2\nvariants = ["FF"]\n[[experiments]]\nname = "e"\nterrain = "moon"\n'
    )
    with pytest.raises(InvalidConfig, match=r"np\.toml: field 'experiments\[0\]\.terrain'"):
        campaign.load_sweep(nopreset)


def test_load_sweep_with_overrides_and_default_name(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text('seed = 1\nterrains = 2\nvariants = ["FF"]\n[[experiments]]\nname = "flat"\n')
    s = campaign.load_sweep(p, overrides={"terrains": 4, "seed": 9})
    assert (s.name, s.terrains, s.seed, s.heel_angles_deg) == ("mine", 4, 9, (5.0,))
    with pytest.raises(InvalidConfig, match=r"with overrides of terrains.*'terrains'"):
        campaign.load_sweep(p, overrides={"terrains": 0})


# --------------------------------------------------------------------------- committed files


def test_committed_table2_sweep():
    s = campaign.load_sweep("table2")
    assert s == campaign.load_sweep(Path(paths.sweeps_dir()) / "table2.toml")
    assert [e.name for e in s.experiments] == ["exp1", "exp2"]
    assert s.variants == TABLE2_VARIANTS and [g.name for g in s.gains] == ["proposed"]
    assert (s.terrains, s.seed, s.steps, s.heel_angles_deg) == (16, 0, 10, (5.0,))
    jobs = campaign.expand(s)
    assert len(jobs) == 2 * 16 * 4
    assert jobs.groupby(["experiment", "variant"]).size().eq(16).all()
    # the table2 command builds the same spec from a dict with flags overriding fields
    d = s.to_dict()
    d.update(terrains=32, seed=1)
    assert campaign.SweepSpec.from_dict(d).n_rollouts == 2 * 32 * 4


def test_committed_heel_angle_vs_height_sweep():
    s = campaign.load_sweep("heel_angle_vs_height")
    assert [e.name for e in s.experiments] == [f"h{i}" for i in range(6)]
    assert all(e.terrain == "exp2" for e in s.experiments)
    heights = [e.overrides_dict["height_range"] for e in s.experiments]
    assert heights == [[0.0, i / 100] for i in range(6)]
    assert s.variants == ("HS", "HS+HAC") and s.heel_angles_deg == (0.0, 2.5, 5.0, 7.5, 10.0)
    jobs = campaign.expand(s)
    assert len(jobs) == 6 * 16 * (5 + 5)
    assert jobs.groupby("chunk")["experiment"].nunique().eq(1).all()


def test_the_runner_takes_terrain_overrides_from_the_spec_experiments():
    """Job rows carry no overrides: a runner built with the sweep's experiments walks each
    job on its experiment's preset with that experiment's overrides; without them a job
    walks the preset its ``terrain`` column names, as shipped (jobs built by hand)."""
    import types

    from mjx_landing.sim import runner as experiment

    s = campaign.load_sweep("heel_angle_vs_height", {"terrains": 1})
    jobs = campaign.expand(s)
    height = {f"h{i}": [0.0, i / 100] for i in range(6)}
    by_exp = experiment.ChunkRunner(2, verbose=False, experiments=s.experiments)
    got = by_exp.job_terrains(jobs)
    assert got == [("exp2", {"height_range": height[e]}) for e in jobs.experiment]
    mapping = {e.name: (e.terrain, e.overrides_dict) for e in s.experiments}
    assert experiment.ChunkRunner(2, verbose=False, experiments=mapping).job_terrains(jobs) == got
    plain = experiment.ChunkRunner(2, verbose=False)
    assert plain.job_terrains(jobs) == [("exp2", {})] * len(jobs)
    # the presets a chunk of h0 and h5 jobs draws from (one program: only ranges differ)
    pair = jobs[jobs.experiment.isin(["h0", "h5"])].iloc[[0, -1]]
    p0, p5 = (experiment.load_terrain("exp2", {"height_range": height[e]}) for e in ("h0", "h5"))
    compiled = types.SimpleNamespace(preset=p0, structure=experiment.terrain_structure(p0, 10))
    assert by_exp.chunk_presets(pair, compiled) == [p0, p5]
    assert p5.height_range == (0.0, 0.05)
    with pytest.raises(InvalidConfig, match="not one of this runner's experiments"):
        by_exp.job_terrains(campaign.expand(campaign.load_sweep("table2", {"terrains": 1})))
    with pytest.raises(InvalidConfig, match="walks 'exp2'"):
        by_exp.job_terrains(jobs.assign(terrain="exp1"))
    with pytest.raises(InvalidConfig, match="no 'overrides' column"):
        plain.job_terrains(jobs.assign(overrides="{}"))


def test_the_runner_reads_each_rollouts_gains_from_the_gain_columns():
    from mjx_landing.sim import runner as experiment

    s = campaign.SweepSpec.from_dict(base_dict(terrains=1))
    jobs = campaign.expand(s)
    vp = experiment.variant_batch(jobs)
    sets = {g.name: g for g in s.gains}
    for i, row in enumerate(jobs.itertuples()):
        assert vp.hac[i] == float(row.hac)
        if row.hac:
            g = sets[row.gains]
            for n in "mbk":
                np.testing.assert_array_equal(getattr(vp.gains, n)[i], getattr(g, n))
    with pytest.raises(InvalidConfig, match="gains_k3"):
        experiment.variant_batch(jobs.drop(columns=["gains_k3"]))
    # rows without HAC need no gain columns (jobs built by hand)
    ff = jobs[~jobs.hac].drop(columns=list(GAIN_COLUMNS))
    assert experiment.variant_batch(ff).hac.sum() == 0


def test_provenance_helpers():
    h = campaign.git_commit()
    assert isinstance(h, str) and h
    env = campaign.environment_meta()
    assert {"python", "numpy", "pandas", "jax", "mujoco"} <= set(env)


def test_out_of_memory_says_to_use_a_smaller_chunk_and_it_can(spec, tmp_path, capsys):
    """The first chunk does not fit on the device: resuming as is would fail again, so
    the message names a smaller chunk size, and a folder with nothing saved takes it."""

    def oom(jobs):
        raise RuntimeError("RESOURCE_EXHAUSTED: Out of memory while trying to allocate 68.89GiB")

    with pytest.raises(RuntimeError, match="RESOURCE_EXHAUSTED"):
        campaign.run_sweep(spec, tmp_path, oom, progress=False, command="mjx-landing table2")
    err = capsys.readouterr().err
    assert "0 chunk(s)" in err and "did not fit in device memory" in err
    assert "--chunk-size 4" in err and "another --out" not in err  # chunks of 8
    assert json.loads((tmp_path / "sweep.json").read_text())["chunk_size"] == 8
    resume = Counter()
    df = campaign.run_sweep(spec, tmp_path, resume, chunk_size=4, progress=False)
    assert max(len(c) for c in resume.calls) == 4
    assert json.loads((tmp_path / "sweep.json").read_text())["chunk_size"] == 4
    # the job order follows the chunk size: compare with a fresh run in chunks of 4
    fresh = campaign.run_sweep(spec, tmp_path / "fresh", Counter(), chunk_size=4, progress=False)
    pd.testing.assert_frame_equal(df, fresh)


def test_out_of_memory_after_saved_chunks_says_to_use_another_folder(spec, tmp_path, capsys):
    calls = []

    def oom_on_third(jobs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("RESOURCE_EXHAUSTED: out of memory")
        return fake_metrics(jobs)

    with pytest.raises(RuntimeError):
        campaign.run_sweep(spec, tmp_path, oom_on_third, progress=False)
    err = capsys.readouterr().err
    assert "2 chunk(s)" in err and "use another --out" in err

"""Tests of mjx_landing.tuning.doe: designs, coding, analysis, outputs, resume and errors.

No simulation: ``run_chunk`` is a fake whose success and errors are a known smooth
function of the coded gains (optimum at ``X_STAR``) plus seeded noise.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tomllib

import numpy as np
import pandas as pd
import pytest

from mjx_landing import campaign, cli
from mjx_landing.cli import doe as doe_cli
from mjx_landing.config.gains import GAIN_COLUMNS, GAIN_KEYS, GAIN_SETS, make_gains, read_gain_file
from mjx_landing.errors import InvalidConfig
from mjx_landing.tuning import doe

#: The fake's optimum in coded units (b1, b3, k1 of the small test config).
X_STAR = np.array([0.5, 0.3, -0.5])


def small_config(**kw) -> dict:
    d = {
        "name": "t",
        "factors": {"b1": [54.0, 300.0], "b3": [0.9, 4.6], "k1": [1340.0, 3730.0]},
    }
    d.update(kw)
    return d


@pytest.fixture(scope="module")
def cfg() -> doe.DoeConfig:
    return doe.config_from_dict(small_config(), source="test")


def job_gains(jobs: pd.DataFrame) -> pd.DataFrame:
    """Gains m1..k3 of the jobs: the float columns GAIN_COLUMNS, or the JSON-list columns
    gains_m, gains_b, gains_k of job tables without them."""
    if all(c in jobs.columns for c in GAIN_COLUMNS):
        pairs = zip(GAIN_KEYS, GAIN_COLUMNS, strict=True)
        return pd.DataFrame({k: jobs[c].to_numpy(float) for k, c in pairs})
    cols = {}
    for n in "mbk":
        vals = np.array([json.loads(s) for s in jobs[f"gains_{n}"]], float)
        for i in range(3):
            cols[f"{n}{i + 1}"] = vals[:, i]
    return pd.DataFrame(cols)


class Fake:
    """A fake run_chunk: records job ids per call, raises on call ``fail_on``."""

    def __init__(self, cfg: doe.DoeConfig, fail_on: int | None = None):
        self.cfg = cfg
        self.fail_on = fail_on
        self.calls: list[list[int]] = []

    def __call__(self, jobs: pd.DataFrame) -> pd.DataFrame:
        if self.fail_on is not None and len(self.calls) == self.fail_on:
            raise RuntimeError("simulated crash")
        self.calls.append(jobs["job"].tolist())
        g = job_gains(jobs)
        x = doe.gains_to_coded(self.cfg, g)
        d2 = ((x - X_STAR) ** 2).sum(axis=1)
        rows = []
        for r, (seed, trial) in enumerate(zip(jobs["seed"], jobs["trial"], strict=True)):
            u = np.random.default_rng([int(seed), int(trial)]).uniform()  # terrain difficulty
            key = [int(seed), int(trial), *(int(round(v * 1e4)) for v in g.iloc[r])]
            z = np.random.default_rng(key).normal(0.0, 0.05, size=5)  # noise
            ok = bool(u < 1.0 / (1.0 + np.exp(-(2.5 - 3.0 * d2[r]))))
            a, t = 0.6 * d2[r], 0.25 * x[r, 0]
            rows.append(
                {
                    "job": int(jobs["job"].iloc[r]),
                    "success": ok,
                    "failure_mode": None if ok else "fell",
                    "failure_time_s": np.nan if ok else 5.0,
                    "impact_peak_force_n": 600.0 * np.exp(0.3 * d2[r] + z[4]),
                    "impact_impulse_ns": 2.0,
                    "impact_velocity_jump_mps": 0.01,
                    "first_contact_time_error_s": 0.0,
                    "zmp_excursion_after_landing_m": 0.0,
                    "window_peak_force_n": 620.0,
                    "failed_landing": 0 if ok else 3,
                    "foot_placement_error_max_m": 0.01,
                    "foot_z_error_m": 0.004 * np.exp(a + t + z[0]),
                    "foot_z_vel_error_mps": 0.05 * np.exp(a + t + z[1]),
                    "com_error_rms_m": 0.01 * np.exp(a - t + z[2]),
                    "zmp_error_rms_m": 0.015 * np.exp(a - t + z[3]),
                    "slip_max_m": 0.001,
                    "severity": u * 0.03,
                }
            )
        return pd.DataFrame(rows)


RUN = {"design": "lhs", "points": 24, "terrains": 6, "seed": 1, "batch": 48}


@pytest.fixture(scope="module")
def resumed(cfg, tmp_path_factory):
    """A run interrupted on its 2nd chunk, then rerun to completion."""
    out = tmp_path_factory.mktemp("doe")
    first = Fake(cfg, fail_on=1)
    with pytest.raises(RuntimeError, match="simulated crash"):
        doe.run_doe(cfg, out=out, run_chunk=first, progress=False, **RUN)
    second = Fake(cfg)
    res = doe.run_doe(cfg, out=out, run_chunk=second, progress=False, **RUN)
    return out, res, first, second


# --------------------------------------------------------------------------- module


def test_no_jax_import_and_dry_run(tmp_path):
    code = (
        "import argparse, sys\n"
        "from mjx_landing.cli import doe\n"
        "p = argparse.ArgumentParser(); sub = p.add_subparsers(dest='command')\n"
        "doe.add_parser(sub)\n"
        f"a = p.parse_args(['doe', '--design', 'ccd', '--terrains', '3', '--out', "
        f"{str(tmp_path / 'o')!r}, '--dry-run'])\n"
        "assert a.func(a) == 0\n"
        "bad = sorted(m for m in ('jax', 'jaxlib', 'mujoco') if m in sys.modules)\n"
        "assert not bad, bad\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=90)
    assert res.returncode == 0, res.stderr
    assert "77 points" in res.stdout and "231 rollouts" in res.stdout
    assert not (tmp_path / "o").exists()


def test_default_config_spans_table1():
    c = doe.load_config()
    assert c.factor_names == ("b1", "b2", "b3", "k1", "k2", "k3")
    for f in c.factors:
        vals = [s[f.name[0]][int(f.name[1]) - 1] for s in GAIN_SETS.values()]
        assert (f.lo, f.hi) == (min(vals), max(vals))
    assert dict(c.fixed) == {f"m{i + 1}": GAIN_SETS["proposed"]["m"][i] for i in range(3)}
    assert (c.terrain, c.variant) == ("exp2", "HS+HAC")
    assert doe.default_config().is_file() and doe.load_config(doe.default_config()) == c


# --------------------------------------------------------------------------- designs


@pytest.mark.parametrize("design", ["lhs", "sobol"])
def test_space_filling_designs_reproducible_and_in_range(cfg, design):
    a = doe.make_design(cfg, design, 16, seed=3)
    b = doe.make_design(cfg, design, 16, seed=3)
    c = doe.make_design(cfg, design, 16, seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert a.shape == (16, 3) and np.all(np.abs(a) <= 1.0)
    g = doe.coded_to_gains(cfg, a)
    for f in cfg.factors:
        assert g[f.name].between(f.lo, f.hi).all()
    if design == "lhs":  # one point per stratum in each factor
        for j in range(3):
            strata = np.floor((a[:, j] + 1.0) / 2.0 * 16).astype(int)
            assert sorted(strata) == list(range(16))


def test_design_sizes():
    c6 = doe.load_config()
    assert len(doe.make_design(c6, "lhs", 40)) == 40
    assert len(doe.make_design(c6, "sobol", 32)) == 32
    assert len(doe.make_design(c6, "factorial")) == 2**6 + 1
    assert len(doe.make_design(c6, "fracfact")) == 2 ** (6 - 1) + 1  # resolution V
    assert len(doe.make_design(c6, "ccd")) == 2**6 + 2 * 6 + 1
    c3 = doe.config_from_dict(small_config(design={"levels": 3, "resolution": 3}), "t")
    assert len(doe.make_design(c3, "factorial")) == 3**3  # the centre is a level already
    with pytest.raises(InvalidConfig, match="resolution 3"):
        doe.make_design(c3, "fracfact")  # pyDOE3 has no 2^(3-1) design
    f4 = {**small_config()["factors"], "k3": [1.9, 12.0]}
    c4 = doe.config_from_dict(small_config(factors=f4, design={"resolution": 3}))
    X = doe.make_design(c4, "fracfact")
    assert len(X) == 2 ** (4 - 1) + 1 and abs(np.corrcoef(X[:-1].T)).max() <= 1.0
    X = doe.make_design(c3, "ccd")
    assert len(X) == 2**3 + 2 * 3 + 1 and set(np.unique(X)) == {-1.0, 0.0, 1.0}
    c0 = doe.config_from_dict(small_config(design={"center_points": 0, "ccd_face": "inscribed"}))
    X = doe.make_design(c0, "ccd")
    assert len(X) == 2**3 + 2 * 3 and np.abs(X).max() == pytest.approx(1.0)
    assert len(doe.make_design(c0, "factorial")) == 8
    np.testing.assert_array_equal(doe.make_design(c6, "ccd"), doe.make_design(c6, "ccd", seed=9))


def test_coded_gain_roundtrip(cfg):
    X = np.random.default_rng(0).uniform(-1, 1, size=(50, 3))
    g = doe.coded_to_gains(cfg, X)
    assert list(g.columns) == list(doe.GAIN_KEYS)
    np.testing.assert_allclose(doe.gains_to_coded(cfg, g), X, atol=1e-12)
    ends = doe.coded_to_gains(cfg, [[-1, -1, -1], [1, 1, 1], [0, 0, 0]])
    np.testing.assert_allclose(ends.loc[0, ["b1", "b3", "k1"]], [54.0, 0.9, 1340.0])
    np.testing.assert_allclose(ends.loc[1, ["b1", "b3", "k1"]], [300.0, 4.6, 3730.0])
    assert ends.loc[2, "b1"] == pytest.approx(np.sqrt(54.0 * 300.0))
    assert ends.loc[0, "b2"] == GAIN_SETS["proposed"]["b"][1]  # not a factor: proposed


def test_chunk_size_fills_the_batch_with_whole_terrains():
    assert doe.chunk_size_for(64, 33) == 33
    assert doe.chunk_size_for(64, 20) == 60
    assert doe.chunk_size_for(64, 100) == 64
    assert doe.chunk_size_for(48, 24) == 48


def test_design_spec_pairs_terrains(cfg):
    spec = doe.design_spec(cfg, doe.make_design(cfg, "lhs", 5), terrains=3, seed=2, batch=8)
    jobs = campaign.expand(spec)
    assert len(jobs) == 15 and set(jobs["gains"]) == {f"p00{i}" for i in range(5)}
    assert (jobs["variant"] == "HS+HAC").all() and (jobs["terrain"] == "exp2").all()
    per_terrain = jobs.groupby("terrain_id")["gains"].nunique()
    assert (per_terrain == 5).all()  # every point walks every terrain


# --------------------------------------------------------------------------- run + analysis


def test_resume_completes_without_duplicates(resumed):
    out, res, first, second = resumed
    assert len(first.calls) == 1  # crashed on the 2nd chunk
    n_design_chunks = 3  # 24 points x 6 terrains in chunks of 48
    assert len(second.calls) == (n_design_chunks - 1) + 1  # the rest + 1 confirmation chunk
    done = set(first.calls[0])
    assert not done & {j for c in second.calls[:2] for j in c}
    df = pd.read_parquet(out / "doe.parquet")
    assert len(df) == 24 * 6
    assert not df.duplicated(["point", "trial"]).any()
    assert sorted(df.loc[df["point"] == 0, "trial"]) == list(range(6))


def test_doe_parquet_columns(resumed, cfg):
    out, res, *_ = resumed
    df = pd.read_parquet(out / "doe.parquet")
    for c in ("point", *doe.GAIN_KEYS, "x_b1", "x_b3", "x_k1", "terrain_id", "success"):
        assert c in df.columns, c
    for c in doe.RESPONSES:
        assert c in df.columns
    assert df["point"].between(0, 23).all()
    np.testing.assert_allclose(
        df[["x_b1", "x_b3", "x_k1"]].to_numpy(), doe.gains_to_coded(cfg, df), atol=1e-9
    )
    np.testing.assert_allclose(df["m1"], 6.0)
    np.testing.assert_allclose(df["b2"], GAIN_SETS["proposed"]["b"][1])


def test_design_results_reads_either_gain_format(resumed, cfg):
    """Gains as nine float columns (GAIN_COLUMNS) or as the JSON lists gains_m/b/k."""
    out, res, *_ = resumed
    raw = pd.read_parquet(out / "design" / "results.parquet")
    g = job_gains(raw)
    floats = raw.drop(columns=[c for c in ("gains_m", "gains_b", "gains_k") if c in raw])
    pairs = zip(GAIN_KEYS, GAIN_COLUMNS, strict=True)
    floats = floats.assign(**{c: g[k].to_numpy() for k, c in pairs})
    lists = raw.drop(columns=[c for c in GAIN_COLUMNS if c in raw])
    for n in "mbk":
        triples = g[[f"{n}{i}" for i in (1, 2, 3)]].to_numpy().tolist()
        lists[f"gains_{n}"] = [json.dumps(t) for t in triples]
    a = doe.design_results(floats, cfg, res.coded)
    b = doe.design_results(lists, cfg, res.coded)
    cols = ["point", "trial", *GAIN_KEYS, "x_b1", "x_b3", "x_k1"]
    pd.testing.assert_frame_equal(a[cols], b[cols])
    pd.testing.assert_frame_equal(a[cols], res.results[cols])


def test_recommendation_moves_toward_known_optimum(resumed):
    _, res, *_ = resumed
    rec = res.recommendation
    x = np.array([rec.coded[n] for n in ("b1", "b3", "k1")])
    assert np.linalg.norm(x - X_STAR) < 0.5 * np.linalg.norm(X_STAR)
    assert np.all(np.sign(x) == np.sign(X_STAR))
    assert res.surface.success.method.startswith("binomial GLM")
    assert rec.predicted["success"] > res.points["p"].mean()
    # J is 1 at a typical design point (errors normalized by their medians)
    assert rec.predicted["objective"] < min(0.8, rec.proposed_predicted["objective"])


def test_best_gains_toml_loads_like_table2_gains(resumed, tmp_path, capsys):
    out, res, *_ = resumed
    path = out / "best_gains.toml"
    data = tomllib.loads(path.read_text())
    assert set(data) == {"gains"} and set(data["gains"]) == {"m", "b", "k"}
    gain_set = read_gain_file(path)  # what `table2 --gains FILE.toml` reads
    g = make_gains(gain_set)
    rec = res.recommendation.gains
    np.testing.assert_allclose(g.b, [rec["b1"], rec["b2"], rec["b3"]])
    np.testing.assert_allclose(g.k, [rec["k1"], rec["k2"], rec["k3"]])
    gains = [gain_set.to_spec()]
    spec = campaign.load_sweep("table2", overrides={"gains": gains, "terrains": 2})
    assert spec.gains[0].name == "best_gains" and spec.gains[0].b == tuple(g.b)
    rc = cli.main(
        ["table2", "--gains", str(path), "--terrains", "2", "--out", str(tmp_path / "t2"),
         "--dry-run"]
    )  # fmt: skip
    assert rc == 0
    assert "best_gains" in capsys.readouterr().out


def test_outputs_report_and_confirmation(resumed):
    out, res, *_ = resumed
    for name in ("doe.md", "doe.json", "design.csv", "responses.csv", "confirm.csv",
                 "doe_main_effects.png", "doe_interactions_objective.png",
                 "doe_interactions_success.png", "doe_pareto.png"):  # fmt: skip
        assert (out / name).is_file(), name
    md = (out / "doe.md").read_text()
    for s in ("doe_pareto.png", "Wilson", "McNemar", "Wilcoxon", "Rule:"):
        assert s in md
    conf = res.confirm
    assert conf is not None and conf.mcnemar.n_pairs == 6 and conf.seed == 1 + 1000
    assert set(conf.success["gains"]) == {"best", "proposed"}
    c = pd.read_parquet(out / "confirm" / "results.parquet")
    assert set(c["seed"]) == {1001} and len(c) == 12
    summary = json.loads((out / "doe.json").read_text())
    assert summary["recommended"]["gains"] == res.recommendation.gains
    front = pd.read_csv(out / "responses.csv")
    assert front["pareto"].any() and len(front) == 24
    assert {"k", "n", "p", "lo", "hi"} <= set(front.columns)
    assert (front["lo"] <= front["p"]).all() and (front["p"] <= front["hi"]).all()


def test_all_success_and_separation_are_handled(cfg):
    X = doe.make_design(cfg, "lhs", 20, seed=5)
    g = doe.coded_to_gains(cfg, X)
    P = pd.concat([g, pd.DataFrame(X, columns=["x_b1", "x_b3", "x_k1"])], axis=1)
    P["n"] = 10
    for r in doe.RESPONSES:
        P[r] = 0.01 * np.exp(0.3 * X[:, 0] + X[:, 1] ** 2)
    P["k"] = 10
    s = doe.fit_surface(P, cfg)
    assert s.success.flat and "flat" in " ".join(s.notes)
    rec = doe.recommend(s, cfg, X)
    assert rec.coded["b1"] < -0.5 and abs(rec.coded["b3"]) < 0.3  # errors only
    P["k"] = np.where(X[:, 0] > 0, 10, 0)  # perfectly separated by b1
    s = doe.fit_surface(P, cfg)
    assert "ridge" in s.success.method and "separation" in " ".join(s.notes)
    p = s.success.predict(X)
    assert np.all(np.isfinite(p)) and p[X[:, 0] > 0].min() > p[X[:, 0] < 0].max()
    assert doe.recommend(s, cfg, X).coded["b1"] > 0


def test_too_few_points_recommend_best_observed_point(cfg):
    X = doe.make_design(cfg, "lhs", 4, seed=2)
    P = pd.concat([doe.coded_to_gains(cfg, X), pd.DataFrame(X, columns=["x_b1", "x_b3", "x_k1"])],
                  axis=1)  # fmt: skip
    P["name"] = doe.point_names(4)
    P["n"], P["k"] = 10, [3, 9, 9, 5]
    P["p"] = P["k"] / P["n"]
    for r in doe.RESPONSES:
        P[r] = [1.0, 2.0, 1.5, 1.0]
    s = doe.fit_surface(P, cfg)
    assert s.success.kind == "constant" and all(m.flat for m in s.errors.values())
    rec = doe.recommend(s, cfg, X, points=P)
    np.testing.assert_allclose([rec.coded[n] for n in cfg.factor_names], X[2], atol=2e-3)
    assert "best observed design point, p002" in " ".join(rec.notes)


# --------------------------------------------------------------------------- errors


def one_sentence(e: pytest.ExceptionInfo) -> str:
    msg = str(e.value)
    assert "\n" not in msg and msg.endswith("."), msg
    return msg


@pytest.mark.parametrize(
    "patch, match",
    [
        ({"factors": {"b1": [300.0, 54.0]}}, "lo > hi"),
        ({"factors": {"b1": [0.0, 54.0]}}, "must be positive"),
        ({"factors": {"k2": [-1.0, 5.0]}}, "must be positive"),
        ({"factors": {"b1": [5.0, 5.0]}}, "empty range"),
        ({"factors": {"x1": [1.0, 2.0]}}, "unknown key"),
        ({"factors": {"b1": [1.0]}}, "range"),
        ({"factors": {}}, "empty"),
        ({"fixed": {"b1": 3.0}}, "both a factor and fixed"),
        ({"variant": "FF"}, "FF\\+HAC or HS\\+HAC"),
        ({"terrain": "nowhere"}, "terrain preset"),
        ({"design": {"center_points": 2}}, "0 or 1"),
        ({"analysis": {"weights": {"bogus": 1.0}}}, "unknown response"),
        ({"seeds": 3}, "unknown key"),
    ],
)
def test_config_errors(patch, match):
    with pytest.raises(InvalidConfig, match=match) as e:
        doe.config_from_dict(small_config(**patch), source="t.toml")
    one_sentence(e)


def test_design_errors(cfg):
    for args, match in (
        (("nope", 10), "unknown --design"),
        (("lhs", 0), "--points must be a positive integer"),
        (("lhs", -3), "--points must be a positive integer"),
        (("sobol", None), "needs --points"),
        (("ccd", 10), "has 15 points, not 10"),
    ):
        with pytest.raises(InvalidConfig, match=match) as e:
            doe.make_design(cfg, *args)
        one_sentence(e)
    c2 = doe.config_from_dict(small_config(factors={"b1": [54.0, 300.0], "k1": [1e3, 4e3]}))
    with pytest.raises(InvalidConfig, match="at least 3 factors") as e:
        doe.make_design(c2, "fracfact")
    one_sentence(e)


def parse(argv):
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    doe_cli.add_parser(sub)
    return p.parse_args(["doe", *argv])


def test_cli_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[factors\nb1 = 1\n")
    base = ["--out", str(tmp_path / "o")]
    for argv, match in (
        (["--design", "taguchi", "--points", "8"], "unknown --design 'taguchi'"),
        (["--points", "0"], "--points must be a positive integer"),
        (["--points", "8", "--terrains", "0"], "--terrains must be a positive integer"),
        (["--points", "8", "--batch", "-1"], "--batch must be a positive integer"),
        (["--points", "8", "--config", str(bad)], "is not valid TOML"),
        (["--points", "8", "--config", str(tmp_path / "no.toml")], "does not exist"),
        (["--points", "8", "--variant", "HS"], "not a variant with HAC gains"),
        (["--points", "8", "--confirm-terrains", "-1"], "--confirm-terrains"),
    ):
        with pytest.raises(InvalidConfig, match=match) as e:
            doe_cli.cmd_doe(parse([*base, *argv]))
        one_sentence(e)
    assert not (tmp_path / "o").exists()
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(InvalidConfig, match="not a directory"):
        doe_cli.cmd_doe(parse(["--points", "8", "--out", str(f)]))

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


# --------------------------------------------------------------------------- s50 response

#: The ladder of the synthetic s50 tests: 0 .. 3.5 in steps of 0.5.
S50_LEVELS = np.round(np.arange(8) * 0.5, 4)
S50_SEV = {f"s{s:g}": float(s) for s in S50_LEVELS}


def s50_config(**analysis) -> doe.DoeConfig:
    return doe.config_from_dict(
        small_config(analysis={"response": "s50", **analysis}), source="test"
    )


def test_s50_config_fields_and_overrides(tmp_path):
    c = doe.load_config()
    assert (c.response, c.severity_levels, c.max_severity) == ("errors", 6, 3.5)
    assert not c.is_s50 and "response" not in c.to_dict()["analysis"]  # meta as before
    s = s50_config(levels=4, max_severity=2.0)
    assert (s.response, s.severity_levels, s.max_severity) == ("s50", 4, 2.0)
    a = s.to_dict()["analysis"]
    assert (a["response"], a["levels"], a["max_severity"]) == ("s50", 4, 2.0)
    f = tmp_path / "d.toml"
    f.write_text(
        'name = "d"\n[factors]\nb1 = [54.0, 300.0]\n'
        '[analysis]\nresponse = "s50"\nlevels = 5\nmax_severity = 3.0\n'
    )
    assert doe.load_config(f).severity_levels == 5
    o = doe.load_config(f, levels=3, max_severity=1.5)  # the flags override the file
    assert (o.response, o.severity_levels, o.max_severity) == ("s50", 3, 1.5)
    assert doe.load_config(f, response="errors").response == "errors"
    assert doe.load_config(response="s50").severity_levels == 6


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"analysis": {"response": "margin"}}, "response must be one of errors, s50"),
        ({"analysis": {"response": "s50", "levels": 1}}, "levels .* within 2..64"),
        ({"analysis": {"response": "s50", "levels": 65}}, "levels .* within 2..64"),
        ({"analysis": {"response": "s50", "levels": 2.5}}, "levels .* within 2..64"),
        ({"analysis": {"response": "s50", "max_severity": 0.0}}, "max_severity .* \\(0, 10\\]"),
        ({"analysis": {"response": "s50", "max_severity": 11}}, "max_severity .* \\(0, 10\\]"),
        ({"analysis": {"response": "s50", "max_severity": "x"}}, "max_severity"),
    ],
)
def test_s50_config_errors(kw, match):
    with pytest.raises(InvalidConfig, match=match) as e:
        doe.config_from_dict(small_config(**kw), source="t.toml")
    assert "t.toml: [analysis]" in one_sentence(e)


def test_s50_flag_errors():
    for kw, match in (
        ({"response": "bogus"}, "--response must be one of"),
        ({"response": "s50", "levels": 0}, "--levels .* within 2..64"),
        ({"response": "s50", "max_severity": -1.0}, "--max-severity must be"),
        ({"levels": 4}, "--levels set\\(s\\) the severity ladder .* add --response s50"),
        ({"max_severity": 2.0}, "--max-severity set"),
    ):
        with pytest.raises(InvalidConfig, match=match) as e:
            doe.config_from_dict(small_config(), source="t", **kw)
        one_sentence(e)


def test_s50_design_spec_is_the_margin_ladder_on_the_same_terrains():
    from mjx_landing.cli import margin as margin_cli

    c = s50_config(levels=4, max_severity=3.0)
    X = doe.make_design(c, "lhs", 5)
    spec = doe.design_spec(c, X, terrains=3, seed=2, batch=10)
    assert [e.name for e in spec.experiments] == ["s0", "s1", "s2", "s3"]
    assert [e.overrides_dict["severity"] for e in spec.experiments] == [0.0, 1.0, 2.0, 3.0]
    assert {e.terrain for e in spec.experiments} == {"exp2"}  # same preset: same draws
    assert len({e.overrides_dict["tile_thickness"] for e in spec.experiments}) == 1
    assert spec.mix_experiments  # one program for all levels: chunks may mix them
    args = argparse.Namespace(
        variants=["HS+HAC"], levels=4, max_severity=3.0, seed=2, terrain="exp2", gains=None,
        chunk_size=None, setup=None, layout=None,
    )  # fmt: skip
    m = margin_cli.margin_spec(args, 3)
    assert [(e.name, e.overrides_dict) for e in m.experiments] == [
        (e.name, e.overrides_dict) for e in spec.experiments
    ]
    jobs = campaign.expand(spec)
    assert len(jobs) == 5 * 3 * 4
    cells = jobs.groupby(["experiment", "trial"])["gains"].nunique()
    assert len(cells) == 4 * 3 and (cells == 5).all()  # every point, terrain and level
    assert set(jobs["seed"]) == {2}
    cs = doe.confirm_spec(c, dict(zip(GAIN_KEYS, [1.0] * 9, strict=True)), 2, seed=2)
    assert [e.name for e in cs.experiments] == [e.name for e in spec.experiments]
    assert cs.seed == 2 + c.confirm_seed_offset
    plain = doe.design_spec(doe.config_from_dict(small_config()), X, 3, 2, 10)
    assert [e.name for e in plain.experiments] == ["exp2"] and not plain.mix_experiments


def synthetic_design(cfg: doe.DoeConfig, X: np.ndarray, s50_of, terrains: int = 4):
    """design_results-like rows: every point, terrain and level of S50_SEV, success =
    level < s50_of(point index, x) on every terrain."""
    g = doe.coded_to_gains(cfg, X)
    names = doe.point_names(len(X))
    rows = []
    for i, name in enumerate(names):
        s50 = s50_of(i, X[i])
        for exp, s in S50_SEV.items():
            for t in range(terrains):
                row = {"point": i, "gains": name, "variant": "HS+HAC", "experiment": exp}
                row.update(trial=t, success=bool(s < s50), **g.iloc[i].to_dict())
                row.update({f"x_{f}": X[i, j] for j, f in enumerate(cfg.factor_names)})
                rows.append(row)
    return pd.DataFrame(rows)


def test_point_s50_recovers_known_margins():
    c = s50_config(levels=8)
    X = doe.make_design(c, "lhs", 5, seed=3)
    true = [0.7, 1.7, 2.2, 9.0, -1.0]  # 9: never below 50 %; -1: never succeeds
    df = synthetic_design(c, X, lambda i, x: true[i])
    P = doe.point_s50(df, c, S50_SEV, n_boot=100)
    assert list(P["name"]) == doe.point_names(5) and len(P) == 5
    for i, s in enumerate(true[:3]):
        lo, hi = S50_LEVELS[S50_LEVELS < s].max(), S50_LEVELS[S50_LEVELS > s].min()
        assert lo < P["s50"].iloc[i] < hi, (i, P["s50"].iloc[i])
        assert pd.isna(P["censored"].iloc[i])
        assert P["s50_lo"].iloc[i] <= P["s50"].iloc[i] <= P["s50_hi"].iloc[i]
    assert P["censored"].iloc[3] == "above" and P["s50"].iloc[3] == 3.5
    assert P["censored"].iloc[4] == "below" and P["s50"].iloc[4] == 0.0
    assert (P["n"] == 8 * 4).all() and P["k"].iloc[3] == 32 and P["k"].iloc[4] == 0
    np.testing.assert_allclose(P[["x_b1", "x_b3", "x_k1"]].to_numpy(), X)


def s50_points(cfg, X, s50, censored=None) -> pd.DataFrame:
    P = pd.concat(
        [doe.coded_to_gains(cfg, X), pd.DataFrame(X, columns=[f"x_{f}" for f in cfg.factor_names])],
        axis=1,
    )
    P["name"] = doe.point_names(len(X))
    P["s50"] = s50
    P["s50_lo"], P["s50_hi"] = P["s50"] - 0.1, P["s50"] + 0.1
    P["censored"] = censored if censored is not None else [None] * len(X)
    return P


def test_recommend_s50_maximizes_the_predicted_margin():
    c = s50_config()
    X = doe.make_design(c, "lhs", 24, seed=4)
    s50 = 2.0 - 1.5 * (X[:, 0] - 0.4) ** 2  # a known function of b1 only, peak at 0.4
    surface = doe.fit_s50_surface(s50_points(c, X, s50), c)
    assert surface.model.method.startswith("OLS of s50") and surface.model.r2 > 0.999
    np.testing.assert_allclose(surface.model.predict(X), s50, atol=1e-6)
    rec = doe.recommend_s50(surface, c, X, seed=4)
    assert rec.coded["b1"] == pytest.approx(0.4, abs=0.05)
    assert rec.predicted["s50"] == pytest.approx(2.0, abs=0.01)
    assert rec.predicted["s50"] >= rec.proposed_predicted["s50"]
    assert "MAXIMIZES the predicted s50" in doe.S50_RULE
    cens = ["above" if v > 1.9 else None for v in s50]
    capped = doe.fit_s50_surface(s50_points(c, X, np.minimum(s50, 1.9), cens), c)
    assert capped.n_above == sum(v > 1.9 for v in s50) > 0
    assert "kept at the bound" in " ".join(capped.notes)
    # Too few points for a model: the design point with the largest s50.
    X3 = X[:3]
    few = s50_points(c, X3, [1.0, 2.5, 2.0])
    s3 = doe.fit_s50_surface(few, c)
    assert s3.model.flat
    r3 = doe.recommend_s50(s3, c, X3, points=few)
    np.testing.assert_allclose([r3.coded[f] for f in c.factor_names], X3[1], atol=2e-3)
    assert "largest s50, p001" in " ".join(r3.notes)


def test_confirmation_s50_paired_difference():
    rows = []
    rng = np.random.default_rng(0)
    for t in range(12):
        shift = rng.uniform(-0.2, 0.2)  # a terrain's difficulty, shared by both gain sets
        for gains, s50 in (("best", 2.3 + shift), ("proposed", 1.3 + shift)):
            for exp, s in S50_SEV.items():
                rows.append(
                    {"experiment": exp, "variant": "HS+HAC", "gains": gains, "trial": t,
                     "success": bool(s < s50)}
                )  # fmt: skip
    conf = doe.compare_confirmation_s50(pd.DataFrame(rows), S50_SEV, seed=1001, n_boot=200)
    pr = conf.paired
    assert (pr["a"], pr["b"], pr["n_common"]) == ("best", "proposed", 12)
    assert pr["diff"] == pytest.approx(1.0, abs=0.3)
    assert pr["lo"] > 0 and pr["excludes_0"] and pr["p_value"] < 0.05
    assert set(conf.per_gain["variant"]) == {"best", "proposed"}
    assert conf.n_terrains == 12 and conf.seed == 1001
    assert set(conf.levels["severity"]) == set(S50_SEV.values())


class FakeS50(Fake):
    """The fake with success = level < s50(x) (s50 peaks in b1), a terrain shift of +-0.3."""

    def __call__(self, jobs: pd.DataFrame) -> pd.DataFrame:
        out = super().__call__(jobs)
        x = doe.gains_to_coded(self.cfg, job_gains(jobs))
        level = jobs["experiment"].str[1:].astype(float).to_numpy()
        u = [np.random.default_rng([int(s), int(t)]).uniform(-0.3, 0.3)
             for s, t in zip(jobs["seed"], jobs["trial"], strict=True)]  # fmt: skip
        out["success"] = level < 1.8 + 0.8 * x[:, 0] - 0.6 * x[:, 1] ** 2 + np.asarray(u)
        out["failure_mode"] = np.where(out["success"], None, "fell")
        return out


def test_s50_run_writes_the_margin_report(tmp_path, capsys):
    c = s50_config(levels=5, max_severity=3.2)
    run = {"design": "lhs", "points": 12, "terrains": 3, "seed": 1, "batch": 24}
    doe.run_doe(c, out=tmp_path / "d", run_chunk=FakeS50(c), dry_run=True, **run)
    assert "at 5 severity levels: 30 rollouts" in capsys.readouterr().out
    res = doe.run_doe(c, out=tmp_path / "o", run_chunk=FakeS50(c), progress=False, **run)
    out = tmp_path / "o"
    df = pd.read_parquet(out / "doe.parquet")
    assert len(df) == 12 * 3 * 5 and sorted(df["level"].unique()) == [0.0, 0.8, 1.6, 2.4, 3.2]
    assert {"s50", "s50_lo", "s50_hi", "censored"} <= set(pd.read_csv(out / "responses.csv"))
    assert res.recommendation.coded["b1"] > 0.5  # s50 grows with b1
    assert isinstance(res.confirm, doe.S50Confirm) and res.confirm.n_terrains == 3
    for name in ("doe_s50.png", "doe_interactions_s50.png", "confirm.csv", "best_gains.toml"):
        assert (out / name).is_file(), name
    md = (out / "doe.md").read_text()
    for s in ("response: **s50**", "## s50 per design point", "MAXIMIZES the predicted s50",
              "s50(best) - s50(proposed)", "doe_s50.png"):  # fmt: skip
        assert s in md, s
    summary = json.loads((out / "doe.json").read_text())
    assert summary["response"] == "s50" and summary["severity_levels"] == [0, 0.8, 1.6, 2.4, 3.2]
    d = summary["confirm"]["diff_best_minus_proposed"]
    assert d["lo"] <= d["diff"] <= d["hi"]
    assert "maximize the predicted s50" in (out / "best_gains.toml").read_text()


def test_s50_cli_flags(tmp_path, capsys):
    argv = ["--response", "s50", "--levels", "3", "--max-severity", "2", "--points", "4",
            "--terrains", "2", "--out", str(tmp_path / "o"), "--dry-run"]  # fmt: skip
    assert doe_cli.cmd_doe(parse(argv)) == 0
    text = capsys.readouterr().out
    assert "3 experiment(s) (s0, s1, s2)" in text and "at 3 severity levels" in text
    with pytest.raises(InvalidConfig, match="add --response s50") as e:
        doe_cli.cmd_doe(parse(["--levels", "3", "--points", "4", "--out", str(tmp_path / "p")]))
    one_sentence(e)
    assert not (tmp_path / "o").exists() and not (tmp_path / "p").exists()

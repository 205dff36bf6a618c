"""Tests of mjx_landing.analysis.report: files written, Markdown content, loading, no JAX import."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest
from test_stats import make_fake_results

from mjx_landing.analysis import report, stats


def test_stats_and_report_do_not_import_jax():
    code = (
        "import sys\n"
        "import mjx_landing.analysis.stats, mjx_landing.analysis.report\n"
        "bad = sorted(m for m in ('jax', 'jaxlib', 'mujoco') if m in sys.modules)\n"
        "assert not bad, bad\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr


def test_write_table2_files_and_markdown(tmp_path):
    df = make_fake_results(10, seed=2)
    meta = {"seed": 2, "model": "humanoid.xml"}
    paths = report.write_table2(df, tmp_path / "rep", title="Fake sweep", meta=meta)
    assert isinstance(paths, report.ReportPaths)
    for p in paths:
        assert p.is_file() and p.stat().st_size > 0
    assert paths.png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    md = paths.md.read_text(encoding="utf-8")
    assert md.startswith("# Fake sweep")
    assert "- seed: 2" in md and "How to read" in md
    wide = stats.table2(df)
    for label, row in wide.iterrows():
        line = next(ln for ln in md.splitlines() if ln.startswith(f"| {label} |"))
        for cell in row:
            assert cell in line
    comp = stats.comparisons(df)
    assert "McNemar" in md
    assert f"{comp.p_value.iloc[0]:.3g}" in md
    # paper's reference values
    assert "1/10 (10 %)" in md and "8/10 (80 %)" in md
    assert "success_vs_severity.png" in md
    assert "impact peak [N]" in md

    csv = pd.read_csv(paths.csv)
    cells = stats.cell_table(df)
    assert csv[["k", "n"]].to_numpy().tolist() == cells[["k", "n"]].to_numpy().tolist()
    assert csv["cell"].tolist() == cells["cell"].tolist()
    for col in ("experiment", "variant", "gains", "label", "p", "lo", "hi"):
        assert col in csv.columns
    assert "median_com_error_rms_m" in csv.columns


def test_write_table2_clopper_pearson_and_no_severity(tmp_path):
    df = make_fake_results(5, seed=3).drop(columns=["severity"])
    paths = report.write_table2(df, tmp_path, method="clopper-pearson")
    assert paths.png.is_file()
    assert "Clopper-Pearson" in paths.md.read_text(encoding="utf-8")
    csv = pd.read_csv(paths.csv)
    lo, hi = stats.proportion_ci(int(csv.k[0]), int(csv.n[0]), method="clopper-pearson")
    assert csv.lo[0] == pytest.approx(lo) and csv.hi[0] == pytest.approx(hi)


def test_write_table2_missing_columns(tmp_path):
    df = make_fake_results(3, seed=0).drop(columns=["variant"])
    with pytest.raises(stats.ResultsTableError, match="'variant'"):
        report.write_table2(df, tmp_path)


def test_load_results_file_dir_and_shards(tmp_path):
    df = make_fake_results(4, seed=1)
    (tmp_path / "a").mkdir()
    df.to_parquet(tmp_path / "a" / "results.parquet")
    pd.testing.assert_frame_equal(report.load_results(tmp_path / "a"), df)
    pd.testing.assert_frame_equal(report.load_results(tmp_path / "a" / "results.parquet"), df)

    shards = tmp_path / "b" / "shards"
    shards.mkdir(parents=True)
    half = len(df) // 2
    df.iloc[:half].to_parquet(shards / "part-000.parquet")
    df.iloc[half:].to_parquet(shards / "part-001.parquet")
    pd.testing.assert_frame_equal(report.load_results(tmp_path / "b"), df.reset_index(drop=True))

    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="results.parquet"):
        report.load_results(tmp_path / "empty")
    with pytest.raises(FileNotFoundError):
        report.load_results(tmp_path / "nowhere")


def test_rebuild_report(tmp_path):
    df = make_fake_results(6, seed=8)
    df.to_parquet(tmp_path / "results.parquet")
    (tmp_path / "meta.json").write_text(json.dumps({"title": "Saved sweep", "seed": 8}))
    paths = report.rebuild_report(tmp_path)
    md = paths.md.read_text(encoding="utf-8")
    assert md.startswith("# Saved sweep") and "- seed: 8" in md
    assert paths.csv.parent == tmp_path and paths.png.is_file()
    for cell in stats.table2(df).to_numpy().ravel():
        assert cell in md


def test_rebuilding_a_finished_folder_gives_the_same_files(tmp_path):
    """`report DIR` reads the title, metadata and settings the run kept in run.json."""
    df = make_fake_results(8, seed=5)
    out = tmp_path / "run"
    out.mkdir()
    df.to_parquet(out / "results.parquet")
    rep = {
        "title": "Table II: a stored title",
        "meta": {"device": "gpu:H100", "seed": 5, "wall time [s]": 421.2},
        "settings": {
            "success_criteria": {"tilt": "the trunk tilts more than 30 deg"},
            "success_criteria_tilt_deg": 30.0,
            "engine_version": 4,
            "packages": {"jax": "0.10.2"},
        },
    }
    (out / "run.json").write_text(json.dumps({"report": rep}), encoding="utf-8")
    first = report.write_table2(df, out, **rep)
    before = {p.name: p.read_bytes() for p in first}
    again = report.rebuild_report(out)
    after = {p.name: p.read_bytes() for p in again}
    assert before == after
    md = again.md.read_text(encoding="utf-8")
    assert md.startswith("# Table II: a stored title")
    assert "- device: gpu:H100" in md and "wall time [s]: 421.2" in md
    assert "`tilt`: the trunk tilts more than 30 deg" in md and "engine version: 4" in md


def test_table2_shows_the_s50_of_a_margin_run_beside_the_cells(tmp_path):
    """A margin run's s50 per variant (margin.csv) becomes a column of Table II, matched
    by variant (and gain set where the margin ran several), censoring shown as a bound."""
    from mjx_landing.analysis import margin

    rng = pd.Series(range(60))
    frames = []
    for v, s50 in (("FF", 0.6), ("HS", 0.9), ("FF+HAC", 1.4), ("HS+HAC", 9.0)):
        for s in (0.0, 0.5, 1.0, 1.5, 2.0):
            ok = (rng % 20) / 20 < (s50 - s + 0.5)
            frames.append(pd.DataFrame({"variant": v, "trial": rng, "severity": s, "success": ok}))
    mdir = tmp_path / "margin"
    margin.write_margin(mdir, pd.concat(frames, ignore_index=True), {"seed": 3}, n_boot=200)
    per = pd.read_csv(mdir / "margin.csv").set_index("variant")
    paths = report.write_table2(make_fake_results(10, seed=2), tmp_path / "t2", margin=mdir)
    md = paths.md.read_text()
    assert "s50 (margin)" in md
    row = next(ln for ln in md.splitlines() if ln.startswith("| FF+HAC"))
    assert f"{per.loc['FF+HAC', 's50']:.2f} [" in row
    hs_hac = next(ln for ln in md.splitlines() if ln.startswith("| HS+HAC"))
    assert ">= 2.00" in hs_hac  # never below 50 %: censored at the highest level
